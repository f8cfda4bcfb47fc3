"""The observer with a wrong model: online parameter estimation (the EKF option) keeps tracking,
the gate with re-acquisition cannot lock the camera out, the NIS is logged."""

import numpy as np
import pytest

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario
from active_damping.systems.estimation.adaptive_model import AdaptiveEnvironmentModel
from active_damping.systems.estimation.delayed_filter import DelayedKalmanFilter
from active_damping.systems.estimation.environment_model import ExtendedEnvironmentModel
from active_damping.systems.estimation.filter_state import Measurement
from active_damping.systems.estimation.kalman import chi_square_quantile
from test_kalman import (CAMERA_COVARIANCE, DELAY_STEPS, NOMINAL_POSITION, PREDICTION_PERIOD,
                               PRIOR_COVARIANCE, camera_samples, simulate_truth)

ADAPTIVE = {"sensing.observer.estimate_parameters": True,
            "controller.use_estimated_parameters": True,
            "sensing.observer.force_noise_density": 4e-5}


def heavy_truth(num_steps, mass=12.0):
    """The free oscillation of a box 20 % heavier than the filters' 10 kg model."""
    truth_model = ExtendedEnvironmentModel(mass, 2000.0, 3.0)
    reference = DelayedKalmanFilter(truth_model, PREDICTION_PERIOD)
    x0 = np.concatenate([NOMINAL_POSITION, [0.02, 0.0]])
    return simulate_truth(num_steps, x0, np.zeros(num_steps), reference=reference)


def test_the_adaptive_model_learns_the_frequency_of_a_heavier_box():
    num_steps = 750   # 3 s of free oscillation
    truth = heavy_truth(num_steps)
    model = AdaptiveEnvironmentModel(10.0, 2000.0, 6.0, force_noise_density=4e-5)
    kalman = DelayedKalmanFilter(model, PREDICTION_PERIOD, DELAY_STEPS,
                                 chi_square_quantile(0.999, 3))
    prior = np.concatenate([NOMINAL_POSITION, [0.0, 0.0]])
    state = kalman.initial_state(model.initial_mean(prior[:3], prior[3:]),
                                 model.initial_covariance(PRIOR_COVARIANCE))
    samples = camera_samples(truth, ExtendedEnvironmentModel(10.0, 2000.0, 6.0).H,
                             np.random.default_rng(2), num_steps)
    means, _, _, state = kalman.run(state, np.zeros(num_steps), samples)
    # k/m = 2000 / 12: the squared natural frequency of the heavier box, within 2 %.
    assert state.mean[5] == pytest.approx(2000.0 / 12.0, rel=0.02)
    # The prediction for the next step tracks z1 within a fraction of a millimetre from 0.5 s on.
    error = means[125:, 3] - truth[126:num_steps + 1, 3]
    assert np.max(np.abs(error)) < 1e-3
    # Without force the mass itself is not observable: b stays near its prior.
    assert 1.0 / state.mean[7] == pytest.approx(10.0, rel=0.25)


@pytest.mark.slow
def test_with_a_20_percent_wrong_mass_the_estimate_tracks_the_truth_within_1_mm():
    scenario = load_scenario("paper_synthetic", {**ADAPTIVE, "environment.masses": [12.0]})
    result = simulate(scenario)
    late = result.time >= 0.5
    error = result.z1_estimate[late] - result.z1[late]
    # Within 1 mm RMS over every 0.2 s; the largest error (at first contact, while the mass is
    # being learned) 1.3 mm.
    window = int(round(0.2 / scenario.simulation.log_period))
    windowed = np.sqrt(np.convolve(error ** 2, np.ones(window) / window, mode="valid"))
    assert np.max(windowed) < 1e-3 and np.max(np.abs(error)) < 1.5e-3
    # The mass is learned once the tool presses on the box.
    assert result.extra["mass_estimate"][-1] == pytest.approx(12.0, rel=0.05)
    assert result.extra["stiffness_estimate"][-1] == pytest.approx(2000.0, rel=0.05)
    m = result.metrics()
    assert m["passed"] and m["peak_force"] < 36.0
    # The paper's filter, on the same run, is gated out and the run diverges.
    paper = simulate(load_scenario("paper_synthetic", {"environment.masses": [12.0],
                                                       "sensing.observer.gate_probability": 0.999}))
    assert paper.metrics()["diverged"] or paper.metrics()["estimation_rms"] > 5e-3


def test_after_a_burst_of_outliers_the_gate_reacquires():
    """0.5 s of frames 50 mm off are gated; meanwhile an unmodelled 20 N push (the filter is not
    told of it) moves the box, so that the good frames after the burst are far from the
    prediction and gated too: the gate locks the camera out. With re-acquisition the filter
    takes them back after three rejections and tracks again."""
    num_steps = 750
    truth_model = ExtendedEnvironmentModel(10.0, 2000.0, 3.0)
    forces = np.zeros(num_steps)
    forces[300:325] = 20.0   # 1.2 s to 1.3 s
    truth = simulate_truth(num_steps, np.concatenate([NOMINAL_POSITION, [0.02, 0.0]]), forces,
                           reference=DelayedKalmanFilter(truth_model, PREDICTION_PERIOD))
    samples = camera_samples(truth, truth_model.H, np.random.default_rng(4), num_steps)
    for k in range(250, 375):   # 1.0 s to 1.5 s
        if samples[k] is not None and samples[k].valid:
            samples[k] = Measurement(samples[k].position + np.array([0.0, 0.0, 0.05]),
                                     CAMERA_COVARIANCE, True)
    results = {}
    for reacquire in (None, 3):
        model = ExtendedEnvironmentModel(10.0, 2000.0, 6.0, force_noise_density=0.0144,
                                         position_random_walk_density=0.0)
        kalman = DelayedKalmanFilter(model, PREDICTION_PERIOD, DELAY_STEPS,
                                     chi_square_quantile(0.999, 3), reacquire_after=reacquire)
        state = kalman.initial_state(np.concatenate([NOMINAL_POSITION, [0.0, 0.0]]),
                                     PRIOR_COVARIANCE)
        means, _, infos, state = kalman.run(state, np.zeros(num_steps), samples)
        error = means[500:, 3] - truth[501:, 3]   # from 2 s on
        statuses = [info.status for info in infos[375:]]
        results[reacquire] = (float(np.sqrt(np.mean(error ** 2))), state, statuses)
    locked_rms, _, locked_statuses = results[None]
    rms, reacquired, statuses = results[3]
    assert locked_statuses.count("accepted") <= 5 and locked_rms > 5e-3
    assert reacquired.reacquired >= 1 and statuses.count("accepted") >= 25
    assert rms < 1e-3


def test_the_innovation_statistics_are_logged():
    result = simulate(load_scenario("paper_synthetic", {"simulation.duration": 1.5,
                                                        "simulation.approach_only": True}))
    nis = result.extra["innovation_nis"]
    assert np.isnan(nis[0])
    settled = nis[result.time > 0.5]
    # A consistent filter's NIS is chi-square(3): mean 3.
    assert 1.0 < np.mean(settled) < 6.0
