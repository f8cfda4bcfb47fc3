"""The distribution: one top-level package, ``active_damping``, that carries what the code opens
(the scenarios, the arm and the texture) and works installed, away from the checkout."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPOSITORY = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    # Built from a copy, so that setuptools' build/ folder lands there, not in the checkout.
    source = tmp_path_factory.mktemp("source") / "active-damping"
    shutil.copytree(REPOSITORY, source, ignore=shutil.ignore_patterns(
        ".venv", ".git", "out", "build", "*.egg-info", "__pycache__", ".pytest_cache"))
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "-q",
                    "-w", str(out)], check=True, capture_output=True, timeout=300)
    (path,) = out.glob("active_damping-*.whl")
    return path


def test_the_wheel_installs_one_top_level_package(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {name.split("/")[0] for name in names if not name.split("/")[0].endswith(".dist-info")}
    assert top == {"active_damping"}
    for data in ("active_damping/models/arm.sdf", "active_damping/models/workpiece_texture.png",
                 "active_damping/diagrams/scenarios/paper.yaml"):
        assert data in names, data
    shipped = {p.name for p in (REPOSITORY / "diagrams" / "scenarios").glob("*.yaml")}
    packaged = {Path(n).name for n in names if n.startswith("active_damping/diagrams/scenarios/")
                and n.endswith(".yaml")}
    assert packaged == shipped


_INSTALLED = """
import importlib.util, sys
from pathlib import Path
import active_damping
assert Path(active_damping.__file__).is_relative_to(sys.argv[1]), active_damping.__file__
scenario = active_damping.load_scenario("paper_synthetic")
from active_damping.diagrams.scenario.arm import ArmConfig
from active_damping.systems.plant.workpiece import DEFAULT_TEXTURE_PATH
for path in (ArmConfig().resolved_model()[0], Path(DEFAULT_TEXTURE_PATH)):
    assert path.is_file() and path.is_relative_to(sys.argv[1]), path
for name in ("systems", "diagrams", "models"):
    assert importlib.util.find_spec(name) is None, name
print("ok", scenario.name)
"""


def test_the_installed_package_works_away_from_the_checkout(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                    str(target), str(wheel)], check=True, capture_output=True, timeout=300)
    environment = dict(os.environ, PYTHONPATH=str(target))
    done = subprocess.run([sys.executable, "-c", _INSTALLED, str(target)], cwd=tmp_path,
                          env=environment, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok paper_synthetic"


def test_importing_the_package_or_a_system_changes_nothing_in_the_process():
    # The dependencies first (OpenCV's cv2 sets LD_LIBRARY_PATH for its own libraries when
    # imported): what is measured is what the project's own modules add.
    code = ("import os, json, numpy, scipy.linalg, cv2, matplotlib, pydrake.all; "
            "before = dict(os.environ); import active_damping; "
            "import active_damping.systems.control.controllers; "
            "import active_damping.diagrams.builder; "
            "print(json.dumps(sorted(set(os.environ.items()) ^ set(before.items()))))")
    environment = {k: v for k, v in os.environ.items()
                   if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", code], cwd=REPOSITORY.parent, env=environment,
                          capture_output=True, text=True, timeout=300, check=True)
    assert done.stdout.strip() == "[]"
