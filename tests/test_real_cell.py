"""What a real cell does to the method (paper_improved, synthetic measurement, seed 0), judged as
the fault sweeps judge it: the off-nominal criteria (peak 45 N, estimate 0.5 mm) and no trip of the
supervisor. One run a fault; the sweeps in benchmarks/sweeps/fault_*.yaml measure each over
seeds and values."""

import numpy as np
import pytest

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario

OFF_NOMINAL = {"sensing.measurement": "synthetic", "criteria.peak_force": 45.0,
               "criteria.estimation_rms": 0.0005}


def run(**faults):
    overrides = {**OFF_NOMINAL, **{f"faults.{name}": value for name, value in faults.items()}}
    return simulate(load_scenario("paper_improved", overrides))


def passes(result):
    metrics = result.metrics()
    failed = [name for name, check in metrics["criteria"].items() if check["passed"] is False]
    return metrics["passed"], failed, metrics


@pytest.mark.slow
@pytest.mark.parametrize("faults", [
    {"camera_delay": 0.2},                        # five times the latency the observer expects
    {"late_frame_rate": 0.2},                     # one period late, in order
    {"out_of_order_rate": 0.1},
    {"outlier_rate": 0.2, "outlier_magnitude": 0.02},
])
def test_the_criteria_hold_under_the_camera_faults_of_a_real_cell(faults):
    passed, failed, metrics = passes(run(**faults))
    assert passed, (faults, failed)
    assert metrics["supervisor_trips"] == []


@pytest.mark.slow
@pytest.mark.parametrize("bias, drift", [(2.0, 0.0), (-2.0, 0.0), (2.0, 0.1)])
def test_a_tared_sensor_holds_the_true_stationary_force(bias, drift):
    passed, failed, metrics = passes(run(force_bias=bias, force_drift=drift))
    assert passed, failed
    # The stationary force of the run without the sensor's fault, to 0.02 N: the tare removes it.
    reference = fault_free_metrics()
    assert metrics["stationary_force_error"] == pytest.approx(
        reference["stationary_force_error"], abs=0.02)


_FAULT_FREE = {}


def fault_free_metrics():
    """The metrics of the run without a fault (made once)."""
    if not _FAULT_FREE:
        _FAULT_FREE.update(run().metrics())
    return _FAULT_FREE


@pytest.mark.slow
def test_a_push_does_not_drag_the_learned_parameters():
    result = run(push_force=20.0, push_time=4.0, push_duration=0.1)
    before = np.searchsorted(result.time, 3.99)
    for name in ("mass_estimate", "stiffness_estimate", "damping_estimate"):
        values = result.extra[name]
        assert values[-1] == pytest.approx(values[before], rel=0.1), name
    # The box recovers: by the end the stationary force is back (its oscillation takes longer,
    # see fault_push_recovery.yaml).
    assert abs(result.metrics()["stationary_force_error"]) < 1.0


@pytest.mark.slow
def test_beyond_the_breaking_points_the_force_stays_bounded():
    for faults in ({"outlier_rate": 0.6, "outlier_magnitude": 0.02}, {"frame_drop_rate": 1.0},
                   {"push_force": -30.0, "push_time": 4.0, "push_duration": 0.1}):
        metrics = run(**faults).metrics()
        assert not metrics["diverged"], faults
        assert metrics["time_above_max_force"] <= 0.02, (faults, metrics["time_above_max_force"])


@pytest.mark.slow
def test_after_a_push_that_trips_the_law_takes_the_box_back():
    # 80 N for 0.1 s, the task settled: the box swings back at the tool far harder than the law
    # can take it. The supervisor trips; once its safe mode has been calm for resume_after it
    # hands the tool back to the law, which ends the run in contact at the stationary force.
    # (On the proxy of the tracker's measured noise, as the real-cell benchmark.)
    push = {"criteria.peak_force": 45.0, "criteria.estimation_rms": 0.0005,
            "faults.push_force": 80.0, "faults.push_time": 4.0, "faults.push_duration": 0.1,
            "simulation.duration": 8.0}
    result = simulate(load_scenario("paper_improved_synthetic", push))
    metrics = result.metrics()
    trips = metrics["supervisor_trips"]
    assert trips and trips[-1]["resumed"] > trips[-1]["time"] >= 4.0
    assert not metrics["diverged"]
    assert abs(metrics["stationary_force_error"]) < 1.0
    assert result.contact_force[-1] > 10.0               # in contact at the end
    # The same push with a latching supervisor ends out of contact.
    latched = simulate(load_scenario("paper_improved_synthetic", {
        **push, "supervisor.resume_after": None})).metrics()
    assert latched["supervisor_trips"] and "resumed" not in latched["supervisor_trips"][-1]
    assert abs(latched["stationary_force_error"]) > 10.0
