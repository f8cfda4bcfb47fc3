"""``active-damping bench``: the stage split, the render floor from the run's own frames, the CPU
floor (checked on the structure :func:`bench` returns), and the command's refusals."""

import pytest

from active_damping.diagrams.commands.bench import DRAKE_STAGE, BenchReport, bench
from active_damping.diagrams.commands.cli import main
from active_damping.diagrams.scenario.schema import load_scenario

SHORT_PAPER = {"simulation.duration": 0.3, "simulation.approach_only": True}


def test_bench_splits_a_run_without_a_camera_by_stage():
    report = bench(load_scenario("ideal"), repeat=1)
    assert isinstance(report, BenchReport) and report.scenario == "ideal"
    assert report.walls == [report.wall] and report.duration == 4.0
    assert report.real_time_factor == pytest.approx(4.0 / report.wall)
    # The full-state law and the contact run in C++ (no Python stage of theirs); no camera, so
    # no frames to wait for.
    stages = report.stages
    assert "controller" not in stages and "contact and sensors" not in stages
    assert stages[DRAKE_STAGE] > 0.0 and stages["run monitor"] > 0.0
    assert "waiting for frames" not in stages and "image noise" not in stages
    assert sum(stages.values()) == pytest.approx(report.wall, rel=1e-9)
    assert report.floor is None
    assert 0.0 < report.main_cpu <= report.cpu + 1e-3 and report.outputs > 0.0


def test_bench_keeps_the_fastest_of_several_runs():
    report = bench(load_scenario("ideal"), repeat=3)
    assert len(report.walls) == 3 and report.wall == min(report.walls)


def test_bench_renders_the_runs_own_frames_for_the_floor():
    report = bench(load_scenario("paper", SHORT_PAPER), repeat=1)
    assert report.stages["tracking"] > 0.0 and report.stages["image noise"] > 0.0
    floor = report.floor
    # Captures at the camera phase, every 40 ms, in 0.3 s: the floor renders that many frames.
    assert floor is not None and 7 <= floor.frames <= 8
    assert 0.0 < floor.empty_cpu and 0.0 < floor.empty_wall
    assert floor.cores >= 1
    # No run beats its floors: the best wall is at least the frames' own wall time and the main
    # thread's CPU.
    assert floor.best_wall >= floor.wall and floor.best_wall >= report.main_cpu
    assert floor.best_wall == pytest.approx(
        max(floor.wall, report.main_cpu, (floor.cpu + report.main_cpu) / floor.cores))
    assert floor.tracker_rate > 0.0


def test_the_command_prints_the_report(capsys):
    assert main(["bench", "ideal", "--repeat", "2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("scenario ideal: 4 s simulated")
    assert DRAKE_STAGE in out and "the 2 runs: wall" in out


def test_bench_refuses_bad_input(capsys):
    assert main(["bench", "no_such_scenario"]) == 2
    assert main(["bench", "ideal", "--repeat", "0"]) == 2
    assert main(["bench", "ideal", "--set", "tool.mass=-1"]) == 2
    error = capsys.readouterr().err
    assert "--repeat" in error and "mass" in error
