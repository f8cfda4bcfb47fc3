"""``active-damping compare``: the controllers on the same scenario and seeds, each metric's
median [min, max] over the seeds, a controller passing only when every seed passes, and an energy
account that closes for every controller and seed."""

import json

import pytest

from active_damping.diagrams.commands.cli import main
from active_damping.diagrams.scenario.documents import variant_names
from active_damping.diagrams.scenario.schema import Scenario

SHORT = ["--set", "simulation.duration=3.5", "--quiet"]


def test_compare_over_seeds_keeps_each_seed_and_passes_only_when_every_seed_does(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "paper_synthetic", "--out", str(out), "--seeds", "2",
                 "--controllers", "switched,impedance", *SHORT]) == 0
    table = capsys.readouterr().out
    entries = json.loads((out / "comparison.json").read_text())
    assert [entry["controller"] for entry in entries] == ["switched", "impedance"]
    for entry in entries:
        assert [run["seed"] for run in entry["seeds"]] == [0, 1]
        assert set(entry) >= {"controller", "metrics", "passed"}      # the public shape
        assert entry["metrics"] == entry["seeds"][0]["metrics"]
        assert entry["passed"] == all(run["passed"] for run in entry["seeds"])
        peaks = sorted(run["metrics"]["peak_force"] for run in entry["seeds"])
        row = next(line for line in table.splitlines() if line.startswith(f"| {entry['controller']} |"))
        assert f"[{peaks[0]:.3g}, {peaks[1]:.3g}]" in row
        assert row.rstrip(" |").endswith("seeds)")
    # The two seeds differ (the sampled position's noise), so the range is a range.
    switched = entries[0]["seeds"]
    assert switched[0]["metrics"]["residual_amplitude"] != switched[1]["metrics"]["residual_amplitude"]


def test_compare_refuses_a_seed_and_seeds_together(tmp_path, capsys):
    assert main(["compare", "ideal", "--out", str(tmp_path / "c"), "--seeds", "3",
                 "--set", "seed=4"]) == 2
    assert main(["compare", "ideal", "--out", str(tmp_path / "d"), "--seeds", "0"]) == 2
    assert "--seeds" in capsys.readouterr().err


@pytest.mark.parametrize("controller", variant_names(Scenario, "controller"))
def test_the_energy_account_closes_for_every_controller(tmp_path, controller):
    """E(first contact) - E(end) equals what the tool and the damper removed, within 1 % of
    E(first contact), on two seeds."""
    out = tmp_path / controller
    assert main(["compare", "paper_synthetic", "--out", str(out), "--seeds", "2",
                 "--controllers", controller, *SHORT]) == 0
    (entry,) = json.loads((out / "comparison.json").read_text())
    for run in entry["seeds"]:
        metrics = run["metrics"]
        start, end = metrics["energy_at_first_contact"], metrics["energy_at_end"]
        removed = (metrics["energy_removed_by_tool"] + metrics["energy_removed_by_damper"]
                   + metrics["energy_removed_by_other_forces"])
        assert abs((start - end) - removed) <= 0.01 * start, (controller, run["seed"], metrics)
        assert abs(metrics["energy_account_error"]) <= 0.01
        assert metrics["energy_removed_by_damper"] > 0.0
        if "energy_removed_by_force_error" in metrics:     # a law with a desired force
            parts = (metrics["energy_removed_by_stationary_force"]
                     + metrics["energy_removed_by_desired_force_variation"]
                     + metrics["energy_removed_by_force_error"])
            assert parts == pytest.approx(metrics["energy_removed_by_tool"], abs=1e-12)
        else:
            assert controller in ("full_state", "hover")      # no desired force


def test_the_energy_account_counts_a_push_as_another_force():
    from active_damping.diagrams.running.simulation import simulate
    from active_damping.diagrams.scenario.schema import load_scenario
    metrics = simulate(load_scenario("paper_synthetic", {
        "simulation.duration": 3.5, "faults.push_force": 30.0, "faults.push_time": 3.0,
        "faults.push_duration": 0.1})).metrics()
    assert abs(metrics["energy_removed_by_other_forces"]) > 1e-3       # the push did work
    assert abs(metrics["energy_account_error"]) <= 0.01
