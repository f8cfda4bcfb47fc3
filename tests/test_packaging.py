"""The distribution carries what the code opens: the scenarios, the arm and the texture."""

import fnmatch
import tomllib
from pathlib import Path

from diagrams.arm import ArmConfig
from diagrams.scenario import SCENARIO_DIRECTORY
from systems.workpiece import DEFAULT_TEXTURE_PATH

REPOSITORY = Path(__file__).resolve().parents[1]


def _packaged(path):
    """True if pyproject.toml's packages and package data put ``path`` in the distribution."""
    setuptools = tomllib.loads((REPOSITORY / "pyproject.toml").read_text())["tool"]["setuptools"]
    relative = Path(path).resolve().relative_to(REPOSITORY)
    package = ".".join(relative.parent.parts)
    if package not in setuptools["packages"]:
        return False
    if relative.suffix == ".py":
        return True
    patterns = setuptools.get("package-data", {}).get(package, [])
    return any(fnmatch.fnmatch(relative.name, pattern) for pattern in patterns)


def test_the_files_the_code_opens_are_in_the_distribution():
    opened = [ArmConfig().model_path(), Path(DEFAULT_TEXTURE_PATH),
              *sorted(SCENARIO_DIRECTORY.glob("*.yaml"))]
    for path in opened:
        assert Path(path).is_file(), path
        assert _packaged(path), f"{path} is not installed by pyproject.toml"


def test_a_file_outside_the_packages_is_reported():
    assert not _packaged(REPOSITORY / "README.md")
    assert not _packaged(REPOSITORY / "benchmarks" / "paper_benchmark.py")
