"""The synthetic position sensor's noise: white and independent by default, optionally
correlated from frame to frame and across the axes, as a tracker's error is; and the proxies'
noise, the tracker's as measured."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from active_damping.diagrams.scenario.schema import ScenarioError, load_scenario
from active_damping.systems.sensing.position_sensor import NoisePhase, SampledPositionSensor

NOMINAL = np.array([1.0, 0.0, 0.2])
STD = np.array([1e-4, 2e-4, 3e-4])


def frame_noise(frames, contact_force=None, **options):
    """The noise of ``frames`` frames of a sensor on a box at rest, and its reported covariance
    (with ``contact_force``, that constant on the sensor's contact_force input)."""
    builder = DiagramBuilder()
    sensor = builder.AddSystem(SampledPositionSensor(NOMINAL, period=0.04, noise_std=STD, seed=3,
                                                     **options))
    rest = builder.AddSystem(ConstantVectorSource([0.0, 0.0]))
    builder.Connect(rest.get_output_port(), sensor.get_environment_state_input_port())
    if contact_force is not None:
        force = builder.AddSystem(ConstantVectorSource([contact_force]))
        builder.Connect(force.get_output_port(), sensor.GetInputPort("contact_force"))
    simulator = Simulator(builder.Build())
    context = sensor.GetMyContextFromRoot(simulator.get_context())
    noise = []
    for frame in range(frames):
        simulator.AdvanceTo(0.04 * frame + 0.02)
        noise.append(sensor.get_position_measurement_output_port().Eval(context) - NOMINAL)
    covariance = sensor.get_measurement_covariance_output_port().Eval(context).reshape(3, 3)
    return np.array(noise), covariance


def test_the_default_noise_is_white_and_independent_as_seeded():
    noise, covariance = frame_noise(5)
    for frame, value in enumerate(noise):
        np.testing.assert_allclose(value, STD * np.random.default_rng([3, frame]).standard_normal(3),
                                   rtol=0, atol=1e-15)
    np.testing.assert_array_equal(covariance, np.diag(STD**2))


def test_correlated_axes_have_the_stated_correlations_and_report_the_full_covariance():
    correlation = [-0.9, 0.88, -0.92]
    noise, covariance = frame_noise(4000, axis_correlation=correlation)
    measured = np.corrcoef(noise.T)
    np.testing.assert_allclose([measured[0, 1], measured[0, 2], measured[1, 2]], correlation,
                               atol=0.02)
    np.testing.assert_allclose(noise.std(axis=0), STD, rtol=0.05)
    expected = np.outer(STD, STD) * np.array([[1.0, -0.9, 0.88], [-0.9, 1.0, -0.92],
                                              [0.88, -0.92, 1.0]])
    np.testing.assert_allclose(covariance, expected, rtol=1e-12)


def test_frame_to_frame_correlation_keeps_the_standard_deviation():
    noise, _ = frame_noise(4000, noise_correlation=0.64)
    centred = noise - noise.mean(axis=0)
    lag_one = np.sum(centred[:-1] * centred[1:], axis=0) / np.sum(centred**2, axis=0)
    np.testing.assert_allclose(lag_one, 0.64, atol=0.04)
    np.testing.assert_allclose(noise.std(axis=0), STD, rtol=0.1)


@pytest.mark.parametrize("field, value", [("axis_correlation", [0.99, 0.99, -0.99]),
                                          ("axis_correlation", [0.0, 0.0]),
                                          ("noise_correlation", 1.0)])
def test_a_noise_that_is_no_correlation_is_refused_naming_the_field(field, value):
    with pytest.raises(ScenarioError) as error:
        load_scenario("paper_synthetic", {f"sensing.measurement.{field}": value})
    assert f"sensing.measurement.{field}" in str(error.value)
    assert "\n" not in str(error.value)


def test_both_proxies_carry_the_same_measured_noise():
    proxies = [load_scenario(name).sensing.measurement
               for name in ("paper_synthetic", "paper_improved_synthetic")]
    assert proxies[0] == proxies[1]
    assert proxies[0].type_name == "synthetic" and any(proxies[0].axis_correlation)


def test_recorded_errors_are_replayed_frame_by_frame():
    errors = {1: [1e-4, -2e-4, 3e-4], 3: [0.0, 0.0, -5e-4]}
    noise, covariance = frame_noise(5, frame_errors=errors)
    for frame in range(5):
        np.testing.assert_allclose(noise[frame], errors.get(frame, [0.0, 0.0, 0.0]), atol=1e-15)
    np.testing.assert_array_equal(covariance, np.diag(STD**2))    # still the stated noise's


def test_a_replay_file_is_read_and_a_bad_one_refused_naming_the_field(tmp_path):
    good = tmp_path / "errors.npz"
    np.savez(good, frames=np.array([0, 1, 2]), errors=np.full((3, 3), 1e-4))
    scenario = load_scenario("paper_synthetic", {"sensing.measurement.replay": str(good)})
    assert sorted(scenario.sensing.measurement.frame_errors()) == [0, 1, 2]
    bad = tmp_path / "bad.npz"
    np.savez(bad, frames=np.array([0, 1]), errors=np.zeros((3, 3)))
    for path in (bad, tmp_path / "missing.npz"):
        with pytest.raises(ScenarioError) as error:
            load_scenario("paper_synthetic", {"sensing.measurement.replay": str(path)})
        assert "sensing.measurement.replay" in str(error.value)
        assert "\n" not in str(error.value)


def test_in_contact_the_frames_have_the_noise_of_that_phase():
    phase = NoisePhase([2e-4, 3e-4, 4e-4], noise_correlation=0.73,
                       axis_correlation=[-0.9, 0.9, -0.95], mean=[-1e-4, 5e-5, -4e-5])
    noise, covariance = frame_noise(6000, contact_force=15.0, in_contact=phase)
    np.testing.assert_allclose(noise.mean(axis=0), phase.mean, atol=2e-5)
    np.testing.assert_allclose(noise.std(axis=0), phase.noise_std, rtol=0.1)
    centred = noise - noise.mean(axis=0)
    lag_one = np.sum(centred[:-1] * centred[1:], axis=0) / np.sum(centred**2, axis=0)
    np.testing.assert_allclose(lag_one, 0.73, atol=0.05)
    measured = np.corrcoef(noise.T)
    np.testing.assert_allclose([measured[0, 1], measured[0, 2], measured[1, 2]],
                               phase.axis_correlation, atol=0.03)
    # The reported covariance stays the stated one, as the tracker's does in contact.
    np.testing.assert_array_equal(covariance, np.diag(STD**2))
    # Out of contact (no force, or no contact input) the frames keep the white noise.
    for force in (0.0, None):
        free, _ = frame_noise(5, contact_force=force, in_contact=phase)
        for frame, value in enumerate(free):
            np.testing.assert_allclose(
                value, STD * np.random.default_rng([3, frame]).standard_normal(3), atol=1e-15)


def test_a_contact_phase_is_checked_naming_the_field_and_runs_in_a_scenario():
    with pytest.raises(ScenarioError) as error:
        load_scenario("paper_synthetic", {"sensing.measurement.in_contact": {
            "noise_std": [1e-4, 1e-4, 1e-4], "noise_correlation": 1.0}})
    assert "sensing.measurement.in_contact.noise_correlation" in str(error.value)
    scenario = load_scenario("paper_synthetic", {
        "sensing.measurement.in_contact": {"noise_std": [1.33e-4, 1.83e-4, 1.86e-4],
                                           "noise_correlation": 0.73},
        "simulation.duration": 2.8})
    from active_damping import simulate
    result = simulate(scenario)
    assert result.metrics()["first_contact_time"] is not None

