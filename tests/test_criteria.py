"""Criteria, --check, divergence and the one seed."""

import json

import numpy as np
import pytest

from active_damping.diagrams.commands.cli import main
from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.criteria import CriteriaConfig, failures
from active_damping.diagrams.scenario.schema import load_scenario


def test_criteria_judge_each_metric_against_its_limit():
    criteria = CriteriaConfig(peak_force=36.0, contact_losses=1, residual_amplitude=0.001,
                              stationary_force_error=1.0, estimation_rms=None,
                              settling_after_contact=1.0)
    trip = {"time": 2.25, "cause": "max_force", "value": 61.5}
    metrics = {"peak_force": 36.5, "contact_losses": 1, "residual_amplitude": 0.0004,
               "stationary_force_error": -1.2, "estimation_rms": 0.1,
               "settling_after_contact": None, "supervisor_trips": [trip]}
    checks = criteria.evaluate(metrics)
    assert {name: check["passed"] for name, check in checks.items()} == {
        "peak_force": False, "contact_losses": True, "residual_amplitude": True,
        "stationary_force_error": False, "settling_after_contact": False,
        "supervisor_trips": False}
    assert checks["supervisor_trips"]["value"] == 1
    lines = failures({"criteria": checks, "supervisor_trips": [trip]})
    assert len(lines) == 4 and lines[0].startswith("criterion peak_force: value 36.5 N")
    assert lines[-1] == ("criterion supervisor_trips: 1 trip(s) beyond the limit 0 (max_force at "
                         "t = 2.250 s, measured force 61.5 N)")
    assert criteria.evaluate({**metrics, "supervisor_trips": []})["supervisor_trips"]["passed"]
    # Without an observer the estimate criterion does not apply.
    assert CriteriaConfig().evaluate({"estimation_rms": None})["estimation_rms"]["passed"] is None


def test_check_exits_1_on_a_failed_criterion_and_0_otherwise(tmp_path, capsys):
    common = ["--quiet"]
    assert main(["run", "ideal", "--out", str(tmp_path / "a"), *common]) == 0
    assert main(["run", "ideal", "--out", str(tmp_path / "b"), "--check", *common]) == 0
    capsys.readouterr()
    strict = ["--set", "criteria.peak_force=20.0"]
    assert main(["run", "ideal", "--out", str(tmp_path / "c"), *common, *strict]) == 0
    err = capsys.readouterr().err
    assert err.startswith("warning: criterion peak_force")
    assert main(["run", "ideal", "--out", str(tmp_path / "d"), "--check", *common, *strict]) == 1
    err = capsys.readouterr().err
    assert err.splitlines() == [line for line in err.splitlines()
                                if line.startswith("active-damping: criterion")]
    assert "peak_force" in err
    report = json.loads((tmp_path / "d" / "metrics.json").read_text())
    assert report["passed"] is False and report["criteria"]["peak_force"]["passed"] is False
    assert report["criteria"]["peak_force"]["limit"] == 20.0


def test_a_diverging_run_stops_early_and_says_so():
    assert simulate(load_scenario("ideal")).metrics()["diverged"] is False
    # A push of 5 kN on the box drives it 0.2 m from rest within a fraction of a second.
    pushed = simulate(load_scenario("ideal", {"faults.push_force": 5000.0, "faults.push_time": 1.0,
                                              "faults.push_duration": 1.0}))
    m = pushed.metrics()
    assert m["diverged"] is True and m["diverged_signal"] == "z1"
    assert 1.0 < m["diverged_time"] < 1.5
    assert pushed.time[-1] < 1.6   # stopped early
    assert m["passed"] is False


def test_one_seed_drives_every_random_source():
    base = {"simulation.duration": 2.3, "sensing.force_noise": 0.2}
    first = simulate(load_scenario("paper_synthetic", {**base, "seed": 4}))
    again = simulate(load_scenario("paper_synthetic", {**base, "seed": 4}))
    other = simulate(load_scenario("paper_synthetic", {**base, "seed": 5}))
    np.testing.assert_array_equal(first.z1_estimate, again.z1_estimate)
    np.testing.assert_array_equal(first.measured_force, again.measured_force)
    # Another seed changes the position measurement noise and the force noise at once.
    assert not np.array_equal(first.extra["z1_measured"], other.extra["z1_measured"])
    assert not np.array_equal(first.measured_force, other.measured_force)


def test_every_printed_figure_has_its_unit_and_metrics_json_names_them_once(tmp_path, capsys):
    """The run's table and a criterion's warning speak in mm, N, s and mJ; metrics.json keeps SI
    and says which unit once, under "units"."""
    assert main(["run", "ideal", "--out", str(tmp_path / "a"), "--quiet",
                 "--set", "criteria.residual_amplitude=0.0005"]) == 0
    captured = capsys.readouterr()
    table = dict(line.split(None, 1) for line in captured.out.splitlines()
                 if line.startswith("  "))
    assert table["residual_amplitude"].endswith(" mm") and table["peak_force"].endswith(" N")
    assert table["oscillation_energy_at_start"].endswith(" mJ")
    assert table["settling_after_contact"].endswith(" s")
    assert table["real_time_factor"].endswith("x real time")
    saved = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert saved["units"]["residual_amplitude"] == "m" and saved["units"]["peak_force"] == "N"
    residual_mm = float(table["residual_amplitude"].split()[0])
    assert residual_mm == pytest.approx(1e3 * saved["residual_amplitude"], rel=1e-3)
    warning = [line for line in captured.err.splitlines() if "residual_amplitude" in line]
    assert warning and "mm beyond the limit 0.5 mm" in warning[0]
