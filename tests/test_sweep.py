"""Sweeps: the local pool and a Dask cluster give the same metrics; a killed sweep resumes with
every run exactly once; a run that raises is a failed row and the sweep goes on."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from active_damping.diagrams.commands.cli import main
from active_damping.diagrams.commands.sweep import finished_runs, plan_sweep

ROOT = Path(__file__).resolve().parents[1]
TIMES = ("wall_clock_time", "real_time_factor")


def write_sweep(folder, grid, seeds=1, scenario="ideal", duration=0.6):
    path = folder / "sweep.in.yaml"
    lines = [f"scenario: {scenario}", "overrides:", f"  simulation.duration: {duration}", "grid:"]
    lines += [f"  {name}: {json.dumps(values)}" for name, values in grid.items()]
    lines.append(f"seeds: {seeds}")
    path.write_text("\n".join(lines) + "\n")
    return path


def rows_by_run(out):
    rows = finished_runs(out / "results.jsonl")
    for row in rows.values():
        for key in TIMES:
            (row["metrics"] or {}).pop(key, None)
        row.pop("wall_time")
    return rows


def test_plan_is_the_product_of_the_grid_times_the_seeds(tmp_path):
    path = write_sweep(tmp_path, {"environment.masses": [[9.0], [11.0]],
                                  "controller.k3": [20.0, 30.0, 40.0]}, seeds=2)
    plan = plan_sweep(path)
    assert len(plan.runs) == 12
    assert len({spec.run for spec in plan.runs}) == 12
    assert {spec.seed for spec in plan.runs} == {0, 1}
    # Each run carries its whole resolved scenario as plain data.
    masses = sorted({spec.document["environment"]["masses"][0] for spec in plan.runs})
    assert masses == [9.0, 11.0]


def test_random_draws_over_ranges(tmp_path):
    path = tmp_path / "draws.yaml"
    path.write_text("scenario: ideal\nrandom:\n  count: 5\n  seed: 3\n  ranges:\n"
                    "    environment.masses: [8.0, 12.0]\n    controller.k3: [15.0, 25.0]\n")
    plan = plan_sweep(path)
    assert len(plan.runs) == 5
    for spec in plan.runs:
        assert 8.0 <= spec.overrides["environment.masses"][0] <= 12.0
        assert 15.0 <= spec.overrides["controller.k3"] <= 25.0
    assert plan_sweep(path).runs[0].overrides == plan.runs[0].overrides   # the draws repeat


@pytest.mark.slow
def test_local_pool_and_dask_cluster_give_identical_metrics(tmp_path):
    from distributed import LocalCluster

    path = write_sweep(tmp_path, {"environment.masses": [[9.0], [11.0]]}, seeds=2)
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert main(["sweep", str(path), "--out", str(local), "--workers", "2", "--quiet"]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        assert main(["sweep", str(path), "--out", str(dask), "--scheduler",
                     cluster.scheduler_address, "--quiet"]) == 0
    assert rows_by_run(local) == rows_by_run(dask)
    assert len(rows_by_run(local)) == 4
    assert (local / "summary.md").exists() and (local / "sweep.yaml").exists()
    assert list(local.glob("pass_rate_*.png")) == [] and list(local.glob("metrics_*.png"))


@pytest.mark.slow
def test_a_killed_sweep_resumes_with_every_run_exactly_once(tmp_path):
    path = write_sweep(tmp_path, {"controller.k3": [16.0, 18.0, 20.0, 22.0, 24.0, 26.0]},
                       seeds=2, duration=1.5)
    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-m", "active_damping.diagrams.commands.cli", "sweep", str(path), "--out", str(out),
         "--workers", "1", "--quiet"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    results = out / "results.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline:
        if results.exists() and len(results.read_text().splitlines()) >= 2:
            break
        time.sleep(0.2)
    process.send_signal(signal.SIGTERM)
    process.communicate(timeout=60)
    assert process.returncode == 143
    partial = len(finished_runs(results))
    assert 2 <= partial < 12
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 2
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet",
                 "--resume"]) == 0
    lines = [json.loads(line) for line in results.read_text().splitlines()]
    runs = [row["run"] for row in lines]
    assert len(runs) == 12 and len(set(runs)) == 12
    assert {spec.run for spec in plan_sweep(path).runs} == set(runs)


def test_a_run_that_raises_is_recorded_and_the_sweep_goes_on(tmp_path):
    # The arm cannot reach a tool start 1.5 m above the box: that run raises when it is built.
    path = write_sweep(tmp_path, {"tool.initial_z3": [-0.05, -1.5]}, scenario="arm_ideal",
                       duration=0.3)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    rows = sorted(finished_runs(out / "results.jsonl").values(),
                  key=lambda row: row["overrides"]["tool.initial_z3"])
    assert [row["status"] for row in rows] == ["failed", "ok"]
    assert "reach" in rows[0]["error"] and rows[0]["metrics"] is None
    assert rows[1]["metrics"]["peak_force"] >= 0.0
    assert "raised" in (out / "summary.md").read_text()


def test_bad_sweep_files_name_the_key(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenario: ideal\ngird:\n  controller.k3: [1.0]\n")
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "gird: unknown sweep key" in capsys.readouterr().err
    bad.write_text("scenario: ideal\ngrid:\n  controller.k33: [1.0]\n")
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "controller.k33: unknown field" in capsys.readouterr().err
    # Every run of a sweep has an id of its own: a field is swept one way, and a random block
    # draws at least one field, a positive number of times, between two numbers.
    for text, message in [
            ("grid:\n  controller.k3: [15.0, 25.0]\nrandom:\n  count: 3\n  ranges:\n"
             "    controller.k3: [15.0, 25.0]\n", "random.ranges.controller.k3: also in grid"),
            ("random:\n  count: 3\n", "random.ranges: expected the fields to draw"),
            ("random:\n  count: true\n  ranges:\n    controller.k3: [15.0, 25.0]\n",
             "random.count: must be a positive integer"),
            ("random:\n  count: 3\n  ranges:\n    controller.k3: [low, high]\n",
             "random.ranges.controller.k3: expected [low, high]")]:
        bad.write_text("scenario: ideal\n" + text)
        assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
        assert message in capsys.readouterr().err


def test_a_sweep_scenario_file_is_found_beside_the_sweep_file(tmp_path):
    (tmp_path / "mine.yaml").write_text("base: ideal\nname: mine\n")
    path = tmp_path / "sweep.yaml"
    path.write_text("scenario: mine.yaml\ngrid:\n  controller.k3: [15.0, 25.0]\nseeds: 2\n")
    plan = plan_sweep(path)
    assert len({spec.run for spec in plan.runs}) == 4
    assert {spec.document["name"] for spec in plan.runs} == {"mine"}
    assert sorted({spec.document["controller"]["k3"] for spec in plan.runs}) == [15.0, 25.0]
    assert sorted(spec.document["seed"] for spec in plan.runs) == [0, 0, 1, 1]
