"""A run's output folder: one whole run, never a user's file lost, interruptions harmless."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from active_damping.diagrams.running import plots
from active_damping.diagrams.commands.cli import main
from active_damping.diagrams.running.run_folder import MANIFEST, RunFolder

SHORT = ["--quiet", "--set", "simulation.duration=0.2"]


def snapshot(folder: Path):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def test_a_users_file_stops_the_run_before_it_simulates(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "vision.png").write_bytes(b"my own picture")
    (out / "notes.txt").write_text("mine")
    started = time.perf_counter()
    assert main(["run", "paper", "--out", str(out), "--quiet"]) == 2
    assert time.perf_counter() - started < 2.0   # refused before the 6 s paper run was built
    err = capsys.readouterr().err
    assert "vision.png" in err and "no earlier run wrote" in err and err.count("\n") == 1
    assert (out / "vision.png").read_bytes() == b"my own picture"
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "vision.png"]


def test_a_rerun_replaces_only_its_own_files(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "ideal", "--out", str(out), *SHORT]) == 0
    (out / "notes.txt").write_text("mine")
    assert main(["run", "ideal", "--out", str(out), *SHORT, "--set", "controller.type=hover"]) == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert not (out / "lyapunov.png").exists()    # the earlier run's, not written again
    manifest = json.loads((out / MANIFEST).read_text())["files"]
    assert "lyapunov.png" not in manifest and "scenario.yaml" in manifest
    assert all((out / name).exists() for name in manifest)


def test_an_interrupted_run_leaves_the_earlier_run_whole(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    assert main(["run", "ideal", "--out", str(out), *SHORT]) == 0
    before = snapshot(out)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt   # as SIGINT or SIGTERM would, while the outputs are written

    monkeypatch.setattr(plots, "plot_force", interrupted)
    assert main(["run", "ideal", "--out", str(out), "--quiet", "--set",
                 "simulation.duration=0.3"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert snapshot(out) == before
    assert [p.name for p in out.iterdir() if p.is_dir()] == []   # no staging folder left


def test_sigterm_ends_a_run_with_one_line_and_the_earlier_outputs_intact(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "ideal", "--out", str(out), *SHORT]) == 0
    before = snapshot(out)
    process = subprocess.Popen(
        [sys.executable, "-m", "active_damping.diagrams.commands.cli", "run", "ideal", "--out", str(out), "--quiet",
         "--set", "simulation.duration=900"], cwd=Path(__file__).resolve().parents[1],
        stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)   # the 900 s run is simulating
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143
    assert err.strip() == "active-damping: terminated"
    assert snapshot(out) == before


def test_an_output_folder_that_cannot_be_written_is_found_first(tmp_path, capsys):
    blocked = tmp_path / "blocked"
    blocked.write_text("a file where the folder would go")
    started = time.perf_counter()
    assert main(["run", "paper", "--out", str(blocked / "run"), "--quiet"]) == 2
    assert time.perf_counter() - started < 2.0
    err = capsys.readouterr().err
    assert "cannot create the folder" in err and err.count("\n") == 1


def test_commit_is_whole_under_a_signal(tmp_path):
    """A SIGTERM that arrives while the files are moved in waits until they all are."""
    out = tmp_path / "run"
    folder = RunFolder(out, ["a.txt", "b.txt"])
    staging = folder.prepare()
    (staging / "a.txt").write_text("new a")
    (staging / "b.txt").write_text("new b")
    received = []
    previous = signal.signal(signal.SIGTERM, lambda *args: received.append(
        sorted(p.name for p in out.iterdir() if not p.name.startswith("."))))
    try:
        original = os.replace

        def replace_and_signal(source, target):
            original(source, target)
            if not received and Path(target).name == "a.txt":
                os.kill(os.getpid(), signal.SIGTERM)

        os.replace = replace_and_signal
        try:
            folder.commit()
        finally:
            os.replace = original
    finally:
        signal.signal(signal.SIGTERM, previous)
    # The handler ran only after both files were in place.
    assert received == [["a.txt", "b.txt"]]


@pytest.mark.parametrize("name", ["ideal", "paper_synthetic"])
def test_the_written_scenario_repeats_the_run(tmp_path, name):
    first, second = tmp_path / "first", tmp_path / "second"
    overrides = ["--set", "simulation.duration=2.3", "--set", "environment.masses=[11.0]",
                 "--set", "seed=5"]
    assert main(["run", name, "--out", str(first), "--quiet", *overrides]) == 0
    assert main(["run", str(first / "scenario.yaml"), "--out", str(second), "--quiet"]) == 0
    metrics = [json.loads((folder / "metrics.json").read_text()) for folder in (first, second)]
    for m in metrics:
        for key in ("wall_clock_time", "real_time_factor"):
            m.pop(key)
    assert metrics[0] == metrics[1]
    assert (first / "log.csv").read_bytes() == (second / "log.csv").read_bytes()
