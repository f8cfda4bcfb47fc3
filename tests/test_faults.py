"""Each fault does what it says, and shows in the log where it acts."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from diagrams.contact_transition import simulate
from diagrams.scenario import ScenarioError, load_scenario
from systems.faults import DROPPED, LATE, NO_FAULT, OUTLIER, MeasurementFaults, PushForce
from systems.force_sensor import ForceSensor

SYNTHETIC = {"simulation.duration": 1.5, "simulation.approach_only": True}


def frame_faults(result):
    """The fault of every frame the observer read (at the multiples of 40 ms)."""
    reads = np.isclose(np.mod(result.time + 1e-9, 0.04), 0.0, atol=1e-6) & (result.time > 0)
    return result.extra["measurement_fault"][reads]


def test_frame_drops_at_random_and_in_a_window():
    result = simulate(load_scenario("paper_synthetic", {
        **SYNTHETIC, "simulation.duration": 6.0, "simulation.approach_only": False,
        "faults.frame_drop_rate": 0.3, "faults.frame_drop_window": [1.0, 1.4]}))
    faults = frame_faults(result)
    # Every frame the observer reads in [1.0, 1.4) is lost (reads 25 to 34).
    assert np.all(faults[24:34] == DROPPED)
    outside = np.concatenate([faults[:24], faults[34:]])
    assert 0.2 < np.mean(outside == DROPPED) < 0.4
    # A dropped frame reaches the observer as invalid: no measured position in the log.
    dropped = result.extra["measurement_fault"] == DROPPED
    assert np.all(np.isnan(result.extra["z1_measured"][dropped]))


def test_measurement_faults_system_moves_outliers_by_the_magnitude_and_hands_late_frames_over():
    faults = MeasurementFaults(0.04, seed=4, outlier_rate=0.3, outlier_magnitude=0.02,
                               late_rate=0.3)
    simulator = Simulator(faults)
    context = simulator.get_mutable_context()
    seen = {NO_FAULT: 0, OUTLIER: 0, LATE: 0}
    previous = None
    for k in range(1, 60):
        position = np.array([1.0, 0.0, 0.2 + 0.001 * k])
        faults.GetInputPort("position_measurement").FixValue(context, position)
        faults.GetInputPort("measurement_covariance").FixValue(context, np.eye(3).ravel() * 1e-8)
        faults.GetInputPort("measurement_valid").FixValue(context, [1.0])
        # Just before the k-th read: the outputs show frame k, the state holds frame k - 1.
        simulator.AdvanceTo(k * 0.04 - 1e-6)
        out = faults.GetOutputPort("position_measurement").Eval(context)
        fault = faults.get_fault_output_port().Eval(context)[0]
        seen[fault] += 1
        if fault == OUTLIER:
            assert np.linalg.norm(out - position) == pytest.approx(0.02)
        elif fault == LATE and previous is not None:
            np.testing.assert_allclose(out, previous)
        else:
            np.testing.assert_allclose(out, position)
        previous = out
        simulator.AdvanceTo(k * 0.04 + 1e-6)   # the k-th read: the state keeps frame k
    assert all(count > 5 for count in seen.values())


def test_the_true_camera_delay_is_the_one_asked_for():
    scenario = load_scenario("paper_synthetic", {
        **SYNTHETIC, "faults.camera_delay": 0.064,
        "sensing.measurement.noise_std": [1e-9, 1e-9, 1e-9]})
    result = simulate(scenario)
    t = result.time
    reads = np.flatnonzero(np.isclose(np.mod(t + 1e-9, 0.04), 0.0, atol=1e-6) & (t > 0.2))
    measured = result.extra["z1_measured"][reads]
    # The observer reads at t the box as it was at t - 64 ms (not at t - 40 ms, as it models).
    np.testing.assert_allclose(measured, np.interp(t[reads] - 0.064, t, result.z1), atol=1e-5)
    assert np.max(np.abs(measured - np.interp(t[reads] - 0.040, t, result.z1))) > 2e-3
    with pytest.raises(ScenarioError, match="faults.camera_delay: must be a multiple"):
        load_scenario("paper_synthetic", {"faults.camera_delay": 0.1})


def test_force_sensor_bias_drift_and_scale():
    sensor = ForceSensor(0.004, bias=1.0, drift=0.5, scale_error=0.1)
    assert sensor.reading(20.0, 2.0) == pytest.approx(1.1 * 20.0 + 1.0 + 0.5 * 2.0)
    result = simulate(load_scenario("paper_synthetic", {
        **SYNTHETIC, "faults.force_bias": 1.0}))
    # Out of contact the sensor reads the bias.
    np.testing.assert_allclose(result.measured_force[result.time > 0.01], 1.0)


def test_a_push_moves_the_box():
    push = PushForce(20.0, 0.5, 0.1)
    context = push.CreateDefaultContext()
    simulator = Simulator(push, context)
    values = []
    for t in (0.4, 0.52, 0.59, 0.61, 0.9):
        simulator.AdvanceTo(t)
        values.append(push.get_force_output_port().Eval(context)[0])
    assert values == [0.0, 20.0, 20.0, 0.0, 0.0]
    quiet = simulate(load_scenario("paper_synthetic", {**SYNTHETIC, "controller.type": "hover"}))
    pushed = simulate(load_scenario("paper_synthetic", {
        **SYNTHETIC, "controller.type": "hover", "faults.push_force": 20.0,
        "faults.push_time": 0.5, "faults.push_duration": 0.1}))
    assert np.max(pushed.extra["push_force"]) == 20.0
    assert np.all(pushed.extra["push_force"][pushed.time < 0.5] == 0.0)
    # 2 N s of impulse on 10 kg: about 0.2 m/s more, some 14 mm more swing at 14 rad/s.
    assert np.max(np.abs(pushed.z1 - quiet.z1)) > 0.005


def test_torque_limits_saturate_the_arm():
    limits = [30.0, 20.0, 5.0]
    result = simulate(load_scenario("paper_synthetic", {
        "simulation.duration": 3.0, "faults.torque_limits": limits}))
    for joint, limit in enumerate(limits):
        tau = result.extra[f"tau{joint + 1}"]
        assert np.all(np.abs(tau) <= limit + 1e-9)
    assert np.any(np.isclose(np.abs(result.extra["tau1"]), 30.0))
    with pytest.raises(ScenarioError, match="faults.torque_limits: apply to the arm"):
        load_scenario("ideal", {"faults.torque_limits": limits})


@pytest.mark.slow
def test_calibration_error_and_occlusion_act_on_the_rendered_camera():
    base = {"simulation.duration": 0.6, "simulation.approach_only": True}
    clean = simulate(load_scenario("paper", base))
    shifted = simulate(load_scenario("paper", {**base,
                                               "faults.calibration_translation": [0, 0, 0.004]}))
    # A camera believed 4 mm higher sees the box 4 mm higher: 4 mm less along the normal.
    bias = np.nanmean(shifted.extra["z1_measured"][shifted.time > 0.1]
                      - clean.extra["z1_measured"][clean.time > 0.1])
    assert bias == pytest.approx(-0.004, abs=0.0005)
    occluded = simulate(load_scenario("paper", {**base, "faults.occlusion_window": [0.2, 0.5],
                                                "faults.occlusion_fraction": 0.9}))
    covered = occluded.extra["occluded"] == 1.0
    assert np.all(covered[(occluded.time > 0.2) & (occluded.time < 0.5)])
    assert not np.any(covered[occluded.time > 0.5])
    # Most of the box hidden: the tracker loses frames it tracks without the occluder.
    window = (occluded.time > 0.25) & (occluded.time <= 0.5)
    assert np.mean(np.isnan(occluded.extra["z1_measured"][window])) > 0.3
    assert not np.any(np.isnan(clean.extra["z1_measured"][window]))
