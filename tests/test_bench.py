"""``active-damping bench``: the stage split, the render floor from the run's own frames, the CPU
floor, and its refusals."""

import re

import pytest

from active_damping.diagrams.commands.cli import main

SHORT_PAPER = ["--set", "simulation.duration=0.3", "--set", "simulation.approach_only=true"]


def _stages(text):
    return {name.strip(): float(seconds) for name, seconds in
            re.findall(r"^ {4}(\S.*?)\s+([0-9.]+) s\s+\d+%$", text, flags=re.MULTILINE)}


def test_bench_splits_a_run_without_a_camera_by_stage(capsys):
    assert main(["bench", "ideal", "--repeat", "1"]) == 0
    text = capsys.readouterr().out
    wall = float(re.search(r"wall ([0-9.]+) s, ([0-9.]+)x real time", text).group(1))
    stages = _stages(text)
    # The full-state law and the contact run in C++ (no Python stage of theirs); no camera, so
    # no frames to wait for.
    assert "controller" not in stages and "contact and sensors" not in stages
    assert stages["Drake C++: integration, plant, events, logging"] > 0.0
    assert "waiting for frames" not in stages and "image noise" not in stages
    assert sum(stages.values()) == pytest.approx(wall, rel=0.05, abs=0.01)
    assert "render floor" not in text and "edge tracker" not in text
    assert "runs: wall" not in text


def test_bench_gives_the_spread_of_several_runs(capsys):
    assert main(["bench", "ideal", "--repeat", "3"]) == 0
    text = capsys.readouterr().out
    best = re.search(r"wall ([0-9.]+) s, ([0-9.]+)x real time \(best of 3\)", text)
    spread = re.search(r"the 3 runs: wall ([0-9.]+) / ([0-9.]+) / ([0-9.]+) s \(fastest / median "
                       r"/ slowest\), ([0-9.]+)x / ([0-9.]+)x / ([0-9.]+)x real time", text)
    assert best is not None and spread is not None
    low, median, high = (float(spread.group(i)) for i in (1, 2, 3))
    assert low <= median <= high
    # The best is printed to 10 ms, the spread to 1 ms.
    assert low == pytest.approx(float(best.group(1)), abs=0.0051)
    factors = [float(spread.group(i)) for i in (4, 5, 6)]
    assert factors[0] >= factors[1] >= factors[2]
    assert factors[1] == pytest.approx(4.0 / median, rel=0.02)


def test_bench_renders_the_runs_own_frames_for_the_floor(capsys):
    assert main(["bench", "paper", "--repeat", "1", *SHORT_PAPER]) == 0
    text = capsys.readouterr().out
    stages = _stages(text)
    assert stages["tracking"] > 0.0 and stages["image noise"] > 0.0
    # Captures at the camera phase, every 40 ms, in 0.3 s: the floor renders that many frames.
    floor = re.search(r"render floor: the run's (\d+) frames one after the other, ([0-9.]+) s "
                      r"wall \(([0-9.]+) s CPU\)", text)
    assert floor is not None and 7 <= int(floor.group(1)) <= 8
    empty = re.search(r"of which fixed: the same camera over an empty scene, ([0-9.]+) ms wall "
                      r"\(([0-9.]+) ms CPU\) a frame, (\d+) % of the frames' CPU", text)
    assert empty is not None and 0 < float(empty.group(2))
    cpu_floor = re.search(r"CPU floor: .* ([0-9.]+) s over (\d+) cores, overlapping perfectly: "
                          r"([0-9.]+) s wall, at best ([0-9.]+)x real time", text)
    assert cpu_floor is not None
    # No run beats its floors: the best wall is at least the frames' own wall time.
    assert float(cpu_floor.group(3)) >= float(floor.group(2)) - 0.005
    assert float(cpu_floor.group(4)) == pytest.approx(0.3 / float(cpu_floor.group(3)), rel=0.05)
    assert re.search(r"edge tracker alone: \d+ frames/s", text)


def test_bench_refuses_bad_input(capsys):
    assert main(["bench", "no_such_scenario"]) == 2
    assert main(["bench", "ideal", "--repeat", "0"]) == 2
    assert main(["bench", "ideal", "--set", "tool.mass=-1"]) == 2
    error = capsys.readouterr().err
    assert "--repeat" in error and "mass" in error
