"""Tests of the observer's plain-Python maths (systems/estimation/kalman.py, environment_model.py, filter_state.py, delayed_filter.py): the
discretisation and the gate, consistency on data from the filter's own model, the exact fusion of
delayed frames, missing and wild measurements, and a wrong damping in the model."""

import numpy as np
import pytest
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.primitives import LinearSystem
from scipy.linalg import expm

from active_damping.systems.estimation.adaptive_model import AdaptiveEnvironmentModel
from active_damping.systems.estimation.delayed_filter import DelayedKalmanFilter
from active_damping.systems.estimation.environment_model import ExtendedEnvironmentModel
from active_damping.systems.estimation.filter_state import FilterState, Measurement
from active_damping.systems.plant.environment import LumpedMassModel
from active_damping.systems.estimation.kalman import chi_square_quantile, discretize, kalman_predict

PREDICTION_PERIOD = 0.004
MEASUREMENT_STEPS = 10          # 40 ms camera period
DELAY_STEPS = 10                # 40 ms camera delay
NOMINAL_POSITION = np.array([1.0, 0.0, 0.2])
# Camera noise: 1 mm along the viewing depth (world x here), 0.2 mm across it (y and vertical z).
CAMERA_COVARIANCE = np.diag([1e-3, 2e-4, 2e-4]) ** 2
PRIOR_COVARIANCE = np.diag([1e-2, 1e-2, 1e-2, 3e-2, 3e-1]) ** 2


def make_filter(damping=3.0, delay_steps=DELAY_STEPS, gate_probability=0.999, **model_options):
    model = ExtendedEnvironmentModel(10.0, 2000.0, damping, **model_options)
    threshold = None if gate_probability is None else chi_square_quantile(gate_probability, 3)
    return DelayedKalmanFilter(model, PREDICTION_PERIOD, delay_steps, threshold)


def simulate_truth(num_steps, x0, forces, damping=3.0, process_noise_rng=None, reference=None):
    """Exactly sampled trajectory of the extended linear model, optionally with the filter's own
    discrete process noise; returns states at steps 0..num_steps."""
    truth = ExtendedEnvironmentModel(10.0, 2000.0, damping) if reference is None else reference.model
    Phi, Gamma, Qd = discretize(truth.F, truth.G, truth.Qc, PREDICTION_PERIOD)
    if reference is not None:
        Phi, Gamma, Qd = reference.Phi, reference.Gamma, reference.Qd
    eigenvalues, eigenvectors = np.linalg.eigh(Qd)
    noise_root = eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None))
    states = [np.asarray(x0, dtype=float)]
    for k in range(num_steps):
        x = Phi @ states[-1] + Gamma[:, 0] * forces[k]
        if process_noise_rng is not None:
            x = x + noise_root @ process_noise_rng.standard_normal(x.size)
        states.append(x)
    return np.array(states)


def camera_samples(truth, H, rng, num_steps, delay_steps=DELAY_STEPS, covariance=CAMERA_COVARIANCE):
    """The measurement offered at each step: None between camera instants; at camera instants the
    noisy position captured delay_steps earlier (invalid before the first capture)."""
    root = np.linalg.cholesky(covariance)
    samples = []
    for k in range(num_steps):
        if k % MEASUREMENT_STEPS:
            samples.append(None)
        elif k < delay_steps:
            samples.append(Measurement(np.zeros(3), covariance, False))
        else:
            position = H @ truth[k - delay_steps] + root @ rng.standard_normal(3)
            samples.append(Measurement(position, covariance, True))
    return samples


def paper_initial_truth():
    return np.concatenate([NOMINAL_POSITION, [0.02, 0.0]])


def prior_state(kalman):
    return kalman.initial_state(np.concatenate([NOMINAL_POSITION, [0.0, 0.0]]), PRIOR_COVARIANCE)


def rms(values):
    return float(np.sqrt(np.mean(np.square(values))))


# --- The maths ------------------------------------------------------------------------------------

@pytest.mark.parametrize("period", [PREDICTION_PERIOD, 0.04])
def test_discretisation_matches_integrating_the_continuous_model(period):
    """RK4 with 10 us steps on dPhi/dt = F Phi, dGamma/dt = F Gamma + G and
    dQd/dt = F Qd + Qd F^T + Qc (zero at t = 0), which needs no matrix exponential."""
    model = ExtendedEnvironmentModel([10.0, 4.0], [2000.0, 9000.0], [3.0, 1.0],
                                     force_noise_density=0.5, position_random_walk_density=1e-6)
    F, G, Qc = model.F, model.G, model.Qc

    def derivative(state):
        Phi, Gamma, Qd = state
        return F @ Phi, F @ Gamma + G, F @ Qd + Qd @ F.T + Qc

    state = (np.eye(model.num_states), np.zeros_like(G), np.zeros_like(Qc))
    num_steps = int(round(period / 1e-5))
    dt = period / num_steps
    for _ in range(num_steps):
        k1 = derivative(state)
        k2 = derivative([x + 0.5 * dt * k for x, k in zip(state, k1)])
        k3 = derivative([x + 0.5 * dt * k for x, k in zip(state, k2)])
        k4 = derivative([x + dt * k for x, k in zip(state, k3)])
        state = tuple(x + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
                      for x, a, b, c, d in zip(state, k1, k2, k3, k4))
    Phi, Gamma, Qd = discretize(F, G, Qc, period)
    np.testing.assert_allclose(Phi, state[0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Gamma, state[1], rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(Qd, state[2], rtol=1e-10, atol=1e-18)


@pytest.mark.parametrize("masses,stiffnesses,dampings", [
    (10.0, 2000.0, 3.0), ([10.0, 4.0], [2000.0, 9000.0], [3.0, 1.0])])
def test_discretisation_matches_drake_zero_order_hold_and_van_loan(masses, stiffnesses, dampings):
    model = ExtendedEnvironmentModel(masses, stiffnesses, dampings, force_noise_density=0.5,
                                     position_random_walk_density=1e-6)
    Phi, Gamma, Qd = discretize(model.F, model.G, model.Qc, PREDICTION_PERIOD)
    n = model.num_states
    drake = DiscreteTimeApproximation(
        LinearSystem(model.F, model.G, np.eye(n), np.zeros((n, 1))), PREDICTION_PERIOD)
    np.testing.assert_allclose(Phi, drake.A(), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Gamma, drake.B(), rtol=1e-10, atol=1e-16)
    # Qd = int_0^h e^{Fs} Qc e^{F^T s} ds by composite Simpson quadrature.
    s = np.linspace(0.0, PREDICTION_PERIOD, 201)
    integrand = np.array([expm(model.F * t) @ model.Qc @ expm(model.F * t).T for t in s])
    weights = np.ones(s.size)
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    quadrature = np.tensordot(weights, integrand, axes=1) * (s[1] - s[0]) / 3.0
    np.testing.assert_allclose(Qd, quadrature, rtol=1e-9, atol=1e-18)


def test_chi_square_quantiles():
    assert chi_square_quantile(0.999, 3) == pytest.approx(16.2662362, rel=1e-7)
    assert chi_square_quantile(0.95, 2) == pytest.approx(5.9914645, rel=1e-7)
    assert chi_square_quantile(0.025, 150) == pytest.approx(117.98449, rel=1e-6)
    assert chi_square_quantile(0.975, 150) == pytest.approx(185.80044, rel=1e-6)
    for probability, dof in ((0.0, 3), (1.0, 3), (0.5, 0)):
        with pytest.raises(ValueError):
            chi_square_quantile(probability, dof)


def test_lumped_chain_model_blocks():
    chain = LumpedMassModel([10.0, 4.0], [2000.0, 9000.0], [3.0, 1.0])
    model = ExtendedEnvironmentModel([10.0, 4.0], [2000.0, 9000.0], [3.0, 1.0],
                                     contact_normal=(0.0, 0.0, -2.0))
    assert model.num_states == 7
    np.testing.assert_array_equal(model.F[3:, 3:], chain.A)
    np.testing.assert_array_equal(model.F[:3, :], 0.0)
    np.testing.assert_array_equal(model.G[3:, 0], chain.B[:, 0])
    np.testing.assert_array_equal(model.H, np.hstack([np.eye(3), [[0.0], [0.0], [-1.0]],
                                                      np.zeros((3, 3))]))


def test_filter_state_round_trips_through_a_vector():
    kalman = make_filter()
    state, _ = kalman.step(prior_state(kalman), 2.0)
    vector = state.to_vector()
    assert vector.size == FilterState.vector_size(5, DELAY_STEPS, kalman.measurement_slots)
    back = FilterState.from_vector(vector, 5, DELAY_STEPS)
    np.testing.assert_array_equal(back.to_vector(), vector)
    assert back.num_steps == 1 and np.isnan(back.last_time)
    # The observer's output ports read single fields straight from the packed vector.
    for index in range(-(DELAY_STEPS + 1), DELAY_STEPS + 1):
        np.testing.assert_array_equal(FilterState.packed_mean(vector, 5, DELAY_STEPS, index),
                                      back.means[index])
    np.testing.assert_array_equal(FilterState.packed_counts(vector),
                                  [back.accepted, back.rejected, back.missing, back.outside])
    np.testing.assert_equal(FilterState.packed_nis(vector), back.nis)
    np.testing.assert_equal(FilterState.packed_last_time(vector), back.last_time)
    np.testing.assert_equal(FilterState.packed_recent_nis(vector), back.recent_nis)


# --- Consistency on data from the filter's own model ---------------------------------------------

NUM_RUNS = 30
RUN_STEPS = 500                 # 2 s


@pytest.fixture(scope="module")
def monte_carlo():
    """NUM_RUNS runs of the delayed filter on data simulated from its own model and noises."""
    kalman = make_filter(gate_probability=None)
    rng = np.random.default_rng(20240605)
    prior = prior_state(kalman)
    prior_root = np.linalg.cholesky(PRIOR_COVARIANCE)
    nees, innovations = [], []
    for _ in range(NUM_RUNS):
        x0 = prior.mean + prior_root @ rng.standard_normal(5)
        forces = 10.0 * np.sin(2.0 * np.pi * 1.3 * PREDICTION_PERIOD * np.arange(RUN_STEPS))
        truth = simulate_truth(RUN_STEPS, x0, forces, process_noise_rng=rng, reference=kalman)
        samples = camera_samples(truth, kalman.model.H, rng, RUN_STEPS)
        means, covariances, infos, _ = kalman.run(prior, forces, samples)
        errors = means - truth[1:]
        nees.append(np.einsum("ki,kij,kj->k", errors, np.linalg.inv(covariances), errors))
        whitened = [np.linalg.solve(np.linalg.cholesky(info.update.innovation_covariance),
                                    info.update.innovation)
                    for info in infos if info.status == "accepted"]
        innovations.append(np.array(whitened))
    return np.array(nees), innovations


def normalised_autocorrelation(sequences, lag):
    """Pooled sum_j nu_j . nu_{j+lag} / sqrt(sum |nu_j|^2 sum |nu_{j+lag}|^2) over the runs."""
    cross = sum(float(np.sum(s[:-lag] * s[lag:])) for s in sequences)
    head = sum(float(np.sum(s[:-lag] ** 2)) for s in sequences)
    tail = sum(float(np.sum(s[lag:] ** 2)) for s in sequences)
    return cross / np.sqrt(head * tail), sum(s[:-lag].size for s in sequences)


def test_nees_within_chi_square_bounds(monte_carlo):
    nees, _ = monte_carlo
    average = nees.mean(axis=0)                       # per step, over the runs
    dof = 5 * NUM_RUNS
    low = chi_square_quantile(0.005, dof) / NUM_RUNS
    high = chi_square_quantile(0.995, dof) / NUM_RUNS
    inside = np.mean((average >= low) & (average <= high))
    print(f"NEES: mean {nees.mean():.3f} (dim 5), per-step average inside the 99% bounds "
          f"[{low:.2f}, {high:.2f}] at {100 * inside:.1f}% of steps")
    assert inside >= 0.95
    assert abs(nees.mean() - 5.0) < 0.5


def test_innovation_sequence_is_white(monte_carlo):
    _, innovations = monte_carlo
    mean_nis = np.mean([np.sum(s**2, axis=1).mean() for s in innovations])
    assert mean_nis == pytest.approx(3.0, abs=0.3)
    for lag in range(1, 6):
        rho, num_terms = normalised_autocorrelation(innovations, lag)
        assert abs(rho) < 3.0 / np.sqrt(num_terms), (lag, rho)


# --- The delay ------------------------------------------------------------------------------------

def oscillation_data(num_steps=1500, seed=3, damping=3.0, delay_steps=DELAY_STEPS):
    """The paper's free oscillation (z1(0) = 20 mm, no force) with 40 ms camera frames."""
    forces = np.zeros(num_steps)
    truth = simulate_truth(num_steps, paper_initial_truth(), forces, damping=damping)
    model = ExtendedEnvironmentModel(10.0, 2000.0, damping)
    samples = camera_samples(truth, model.H, np.random.default_rng(seed), num_steps, delay_steps)
    return forces, truth, samples


def z1_rms_after(means, truth, start=0.5):
    times = PREDICTION_PERIOD * np.arange(1, len(means) + 1)
    return rms((means[:, 3] - truth[1:, 3])[times >= start])


def test_exact_delay_fusion_beats_treating_measurements_as_current():
    forces, truth, samples = oscillation_data()
    exact = make_filter(delay_steps=DELAY_STEPS, gate_probability=None)
    naive = make_filter(delay_steps=0, gate_probability=None)
    exact_means, _, exact_infos, _ = exact.run(prior_state(exact), forces, samples)
    naive_means, _, naive_infos, _ = naive.run(prior_state(naive), forces, samples)
    exact_rms = z1_rms_after(exact_means, truth)
    naive_rms = z1_rms_after(naive_means, truth)
    print(f"z1 RMS after 0.5 s with a 40 ms delay: exact {1e3 * exact_rms:.3f} mm, "
          f"as current {1e3 * naive_rms:.3f} mm")
    assert exact_rms < 0.2e-3
    assert naive_rms > 5.0 * exact_rms

    # A free oscillation seen 40 ms late is itself a free oscillation, so the naive filter's
    # innovations look plausible: only the estimate's error reveals the lag.
    nis = [info.update.nis for info in exact_infos[100:] if info.status == "accepted"]
    assert np.mean(nis) == pytest.approx(3.0, abs=1.0)


def textbook_kalman(Phi, Gamma, Qd, H, mean, covariance, forces, measurements):
    """Plain Kalman filter: at step k, correct with measurements[k] (or not), then predict."""
    means, covariances = [], []
    for force, measurement in zip(forces, measurements):
        if measurement is not None:
            position, R = measurement
            S = H @ covariance @ H.T + R
            gain = covariance @ H.T @ np.linalg.inv(S)
            mean = mean + gain @ (position - H @ mean)
            covariance = (np.eye(mean.size) - gain @ H) @ covariance
        mean = Phi @ mean + Gamma[:, 0] * force
        covariance = Phi @ covariance @ Phi.T + Qd
        means.append(mean)
        covariances.append(covariance)
    return np.array(means), np.array(covariances)


def test_zero_delay_equals_plain_kalman_filter():
    forces, truth, samples = oscillation_data(num_steps=600, delay_steps=0)
    kalman = make_filter(delay_steps=0, gate_probability=None)
    prior = prior_state(kalman)
    means, covariances, _, _ = kalman.run(prior, forces, samples)
    offered = [None if s is None or not s.valid else (s.position, s.covariance) for s in samples]
    reference_means, reference_covariances = textbook_kalman(
        kalman.Phi, kalman.Gamma, kalman.Qd, kalman.model.H, prior.mean, prior.covariance, forces,
        offered)
    np.testing.assert_allclose(means, reference_means, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(covariances, reference_covariances, rtol=1e-7, atol=1e-15)


@pytest.mark.parametrize("delay_steps", [DELAY_STEPS, 25])
def test_delayed_fusion_equals_filter_that_had_each_frame_at_capture(delay_steps):
    """At every step k, the estimate equals a plain filter that fused, at their capture steps, the
    frames that had arrived by step k (25 steps: several frames in flight)."""
    num_steps = 90
    forces = 5.0 * np.cos(0.05 * np.arange(num_steps))
    truth = simulate_truth(num_steps, paper_initial_truth(), forces)
    kalman = make_filter(delay_steps=delay_steps, gate_probability=None)
    samples = camera_samples(truth, kalman.model.H, np.random.default_rng(7), num_steps,
                             delay_steps)
    prior = prior_state(kalman)
    means, covariances, _, _ = kalman.run(prior, forces, samples)
    for k in range(num_steps):
        arrived = [None] * (k + 1)
        for arrival in range(k + 1):
            sample = samples[arrival]
            if sample is not None and sample.valid:
                arrived[arrival - delay_steps] = (sample.position, sample.covariance)
        reference_means, reference_covariances = textbook_kalman(
            kalman.Phi, kalman.Gamma, kalman.Qd, kalman.model.H, prior.mean, prior.covariance,
            forces[:k + 1], arrived)
        np.testing.assert_allclose(means[k], reference_means[-1], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(covariances[k], reference_covariances[-1], rtol=1e-7,
                                   atol=1e-15)


# --- Missing and wild measurements ---------------------------------------------------------------

def test_invalid_frames_predict_only_and_covariance_grows():
    forces, truth, samples = oscillation_data(num_steps=500)
    outage = range(250, 350)                          # 1.0 s to 1.4 s: ten frames
    samples = [s if k not in outage or s is None else Measurement(s.position, s.covariance, False)
               for k, s in enumerate(samples)]
    kalman = make_filter()
    state = prior_state(kalman)
    means, covariances, infos, final = kalman.run(state, forces[:250], samples[:250])
    before = np.trace(kalman.model.H @ covariances[-1] @ kalman.model.H.T)
    mean, covariance = means[-1], covariances[-1]
    state = final
    for k in outage:
        state, info = kalman.step(state, forces[k], samples[k])
        mean, covariance = kalman_predict(mean, covariance, forces[k], kalman.Phi, kalman.Gamma,
                                          kalman.Qd)
        np.testing.assert_allclose(state.mean, mean, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(state.covariance, covariance, rtol=1e-12, atol=1e-18)
    after = np.trace(kalman.model.H @ state.covariance @ kalman.model.H.T)
    assert state.missing - final.missing == 10
    assert after > 2.0 * before
    # The measurements that resume bring the covariance back down.
    means, covariances, _, resumed = kalman.run(state, forces[350:], samples[350:])
    assert np.trace(kalman.model.H @ covariances[-1] @ kalman.model.H.T) < 2.0 * before
    assert resumed.accepted == state.accepted + 15


def test_single_outlier_is_rejected_and_counted():
    forces, truth, samples = oscillation_data(num_steps=400)
    outlier_step = 250
    wild = Measurement(samples[outlier_step].position + [0.0, 0.0, 0.05],
                       samples[outlier_step].covariance)
    with_outlier = list(samples)
    with_outlier[outlier_step] = wild
    without = list(samples)
    without[outlier_step] = Measurement(wild.position, wild.covariance, False)
    kalman = make_filter()
    means, _, infos, final = kalman.run(prior_state(kalman), forces, with_outlier)
    reference, _, _, reference_final = kalman.run(prior_state(kalman), forces, without)
    assert infos[outlier_step].status == "rejected"
    assert infos[outlier_step].update.nis > kalman.gate_threshold
    assert (final.rejected, final.accepted) == (1, 38)
    assert (reference_final.rejected, reference_final.missing) == (0, final.missing + 1)
    np.testing.assert_array_equal(means, reference)
    # Without the gate the same frame drags the estimate off by millimetres.
    ungated = make_filter(gate_probability=None)
    ungated_means, _, _, _ = ungated.run(prior_state(ungated), forces, with_outlier)
    assert np.max(np.abs(ungated_means[outlier_step:, 3] - reference[outlier_step:, 3])) > 2e-3


# --- Model error ----------------------------------------------------------------------------------

def test_converges_with_damping_100_percent_too_high():
    forces, truth, samples = oscillation_data(num_steps=1000, seed=11)
    kalman = make_filter(damping=6.0)
    means, _, infos, final = kalman.run(prior_state(kalman), forces, samples)
    error = means[:, 3] - truth[1:, 3]
    times = PREDICTION_PERIOD * np.arange(1, len(means) + 1)
    print(f"z1 RMS with d 100% too high: {1e3 * rms(error[times >= 0.5]):.3f} mm after 0.5 s, "
          f"{1e3 * rms(error[times >= 2.0]):.3f} mm after 2 s")
    assert np.max(np.abs(error[times < 0.05])) > 5e-3
    assert rms(error[times >= 0.5]) < 0.35e-3
    assert final.rejected == 0


def test_velocity_dependent_force_noise():
    """The discrete process noise at speed v is that of a force density q0 + c v^2."""
    model = ExtendedEnvironmentModel(10.0, 2000.0, 6.0, force_noise_density=0.003,
                                     velocity_noise_density=0.5)
    kalman = DelayedKalmanFilter(model, 0.004, delay_steps=10)
    covariance = np.eye(model.num_states) * 1e-6
    for speed in (0.0, 0.1, 0.3):
        mean = np.array([1.0, 0.0, 0.2, 0.01, speed])
        _, predicted = kalman.predict(mean, covariance, 5.0)
        density = 0.003 + 0.5 * speed**2
        reference = ExtendedEnvironmentModel(10.0, 2000.0, 6.0, force_noise_density=density)
        Phi, _, Qd = discretize(reference.F, reference.G, reference.Qc, 0.004)
        np.testing.assert_allclose(predicted, Phi @ covariance @ Phi.T + Qd, rtol=1e-10,
                                   atol=1e-18)
    with pytest.raises(ValueError, match="velocity_noise_density"):
        ExtendedEnvironmentModel(10.0, 2000.0, 6.0, velocity_noise_density=-1.0)


# --- Time-stamped frames ---------------------------------------------------------------------------

def stamped_frames(truth, H, rng, num_steps, step=PREDICTION_PERIOD, captures_every=10):
    """The frame captured at every ``captures_every``-th step: (capture step, Measurement with its
    capture time)."""
    root = np.linalg.cholesky(CAMERA_COVARIANCE)
    frames = []
    for k in range(0, num_steps, captures_every):
        position = H @ truth[k] + root @ rng.standard_normal(3)
        frames.append((k, Measurement(position, CAMERA_COVARIANCE, True, time=k * step)))
    return frames


def run_arrivals(kalman, forces, arrivals):
    """Steps the filter, offering at step k the frames in ``arrivals[k]`` (one a step; several
    arriving at one step are offered at the next steps, in the order given). Returns the means,
    the final state and the frames offered."""
    state = prior_state(kalman)
    queue, means, offered = [], [], []
    for k, force in enumerate(forces):
        queue.extend(arrivals.get(k, []))
        frame = queue.pop(0) if queue else None
        state, _ = kalman.step(state, force, frame)
        if frame is not None:
            offered.append(frame)
        means.append(state.mean)
    return np.array(means), state, offered


def test_frames_in_any_order_and_latency_give_the_filter_that_had_them_at_capture():
    num_steps = 150
    forces = 5.0 * np.cos(0.05 * np.arange(num_steps))
    truth = simulate_truth(num_steps, paper_initial_truth(), forces)
    kalman = DelayedKalmanFilter(ExtendedEnvironmentModel(10.0, 2000.0, 3.0), PREDICTION_PERIOD,
                                 DELAY_STEPS, None, history_steps=60, measurement_slots=8)
    frames = stamped_frames(truth, kalman.model.H, np.random.default_rng(11), num_steps)
    rng = np.random.default_rng(5)
    # Latencies from 1 to 50 steps: frames overtake each other.
    arrivals = {}
    for capture, frame in frames:
        arrivals.setdefault(capture + int(rng.integers(1, 51)), []).append(frame)
    means, state, offered = run_arrivals(kalman, forces, arrivals)
    order = [frame.time for frame in offered]
    assert order != sorted(order) and state.accepted == len(offered) > 10
    # The reference: a plain filter with every frame offered, at its capture step.
    seen = {int(round(frame.time / PREDICTION_PERIOD)): (frame.position, frame.covariance)
            for frame in offered}
    offered = [seen.get(k) for k in range(num_steps)]
    prior = prior_state(kalman)
    reference, _ = textbook_kalman(kalman.Phi, kalman.Gamma, kalman.Qd, kalman.model.H,
                                   prior.mean, prior.covariance, forces, offered)
    np.testing.assert_allclose(means[-1], reference[-1], rtol=1e-9, atol=1e-12)


def test_a_frame_between_steps_is_fused_at_its_capture_time():
    """A frame captured half-way through a 4 ms step equals a 2 ms filter that had it at one of its
    own instants (the force held over the 4 ms step, the discretisation exact in both)."""
    num_steps = 60
    forces = 5.0 * np.cos(0.1 * np.arange(num_steps))
    truth = simulate_truth(num_steps, paper_initial_truth(), forces)
    model = ExtendedEnvironmentModel(10.0, 2000.0, 3.0, force_noise_density=0.05)
    coarse = DelayedKalmanFilter(model, PREDICTION_PERIOD, 10, None, history_steps=20)
    fine = DelayedKalmanFilter(model, PREDICTION_PERIOD / 2, 20, None, history_steps=40)
    root = np.linalg.cholesky(CAMERA_COVARIANCE)
    rng = np.random.default_rng(3)
    captures = {k: Measurement(kalman_position(model, truth[k]) + root @ rng.standard_normal(3),
                               CAMERA_COVARIANCE, True, time=(k + 0.5) * PREDICTION_PERIOD)
                for k in range(2, num_steps - 12, 9)}
    coarse_state, fine_state = prior_state(coarse), prior_state(fine)
    for k in range(num_steps):
        frame = captures.get(k - 10)
        coarse_state, _ = coarse.step(coarse_state, forces[k], frame)
        for half in range(2):
            fine_state, _ = fine.step(fine_state, forces[k], frame if half == 0 else None)
        np.testing.assert_allclose(coarse_state.mean, fine_state.mean, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(coarse_state.covariance, fine_state.covariance, rtol=1e-8,
                                   atol=1e-15)
    assert coarse_state.accepted == len(captures)


def kalman_position(model, state):
    return model.H @ state


def test_frames_older_than_the_history_or_from_the_future_are_counted_and_dropped():
    kalman = DelayedKalmanFilter(ExtendedEnvironmentModel(10.0, 2000.0, 3.0), PREDICTION_PERIOD,
                                 10, None, history_steps=20)
    state = prior_state(kalman)
    for _ in range(40):
        state, _ = kalman.step(state, 0.0)
    before = state
    frame = lambda time: Measurement(NOMINAL_POSITION, CAMERA_COVARIANCE, True, time=time)
    # At step 40 the history reaches back to step 20.
    state, info = kalman.step(before, 0.0, frame(19 * PREDICTION_PERIOD))
    assert info.status == "outside" and state.outside == 1
    np.testing.assert_array_equal(state.mean, kalman.step(before, 0.0)[0].mean)
    assert kalman.step(before, 0.0, frame(42 * PREDICTION_PERIOD))[1].status == "outside"
    assert kalman.step(before, 0.0, frame(20 * PREDICTION_PERIOD))[1].status == "accepted"
    assert kalman.step(before, 0.0, frame(40.5 * PREDICTION_PERIOD))[1].status == "accepted"
    # The same capture offered twice is taken once.
    state, _ = kalman.step(before, 0.0, frame(30 * PREDICTION_PERIOD))
    again, info = kalman.step(state, 0.0, frame(30 * PREDICTION_PERIOD))
    assert info.status is None and again.accepted == 1


def test_the_adaptation_hold_keeps_the_parameters_through_a_push():
    """A free oscillation, then the box displaced 5 mm at once (a push): the gate rejects, the
    filter re-acquires; with the hold the learned parameters do not move, without it they do."""
    num_steps = 750
    truth = simulate_truth(num_steps, paper_initial_truth(), np.zeros(num_steps))
    pushed = truth.copy()
    pushed[500:, 3] += 0.005
    results = {}
    for hold in (None, 10):
        model = AdaptiveEnvironmentModel(10.0, 2000.0, 3.0, force_noise_density=4e-5)
        kalman = DelayedKalmanFilter(model, PREDICTION_PERIOD, DELAY_STEPS,
                                     chi_square_quantile(0.999, 3), reacquire_after=3,
                                     adaptation_hold=hold)
        state = kalman.initial_state(model.initial_mean(NOMINAL_POSITION, [0.0, 0.0]),
                                     model.initial_covariance(PRIOR_COVARIANCE))
        samples = camera_samples(pushed, ExtendedEnvironmentModel(10.0, 2000.0, 3.0).H,
                                 np.random.default_rng(4), num_steps)
        parameters = []
        for k in range(num_steps):
            state, _ = kalman.step(state, 0.0, samples[k])
            parameters.append(state.mean[5:].copy())
        assert state.reacquired >= 1
        results[hold] = np.array(parameters)
    before = results[10][505]
    change = np.abs(results[10][-1] - before) / before
    drift = np.abs(results[None][-1] - results[None][505]) / results[None][505]
    print("relative change of (k/m, d/m) over the push: with the hold", change[:2],
          "without", drift[:2])
    assert np.all(change[:2] < 0.01), change
    assert np.max(drift[:2]) > 5 * np.max(change[:2]), drift


def test_a_far_frame_is_a_push_only_along_the_normal_and_only_when_it_persists():
    model = AdaptiveEnvironmentModel(10.0, 2000.0, 3.0)
    kalman = DelayedKalmanFilter(model, PREDICTION_PERIOD, DELAY_STEPS,
                                 chi_square_quantile(0.999, 3), reacquire_after=3,
                                 adaptation_hold=10, reacquire_alignment=0.9)
    # The box seen 5 mm further along the normal (-z), give or take a little across it.
    assert kalman.along_normal(np.array([0.001, 0.0, -0.005]))
    assert not kalman.along_normal(np.array([0.004, 0.0, -0.005]))
    # Two frames pointing the same way (within 25 degrees) confirm each other; outliers scatter.
    assert kalman.aligned_with(np.array([0.0, 0.001, -0.008]), np.array([0.0, 0.0, -0.004]))
    assert not kalman.aligned_with(np.array([0.02, 0.0, 0.0]), np.array([0.0, 0.0, -0.02]))
    assert not kalman.aligned_with(np.array([0.0, 0.0, -0.02]), np.full(3, np.nan))


def test_the_adaptive_step_is_the_exact_discretisation_of_its_jacobian():
    """The adaptive model's one-exponential step equals discretize's two (zero-order hold and
    Van Loan) on the same Jacobian, to rounding."""
    model = AdaptiveEnvironmentModel(10.0, 2000.0, 6.0, (0.0, 0.0, -1.0), 4e-5, 1e-8)
    rng = np.random.default_rng(0)
    for _ in range(10):
        root = rng.standard_normal((8, 8))
        P = root @ root.T * 1e-6
        mean = np.concatenate([NOMINAL_POSITION, rng.normal(0.0, [0.01, 0.1]),
                               model.nominal_parameters * rng.uniform(0.8, 1.2, 3)])
        force = float(rng.uniform(0.0, 30.0))
        new_mean, new_P = model.predict(mean, P, force, PREDICTION_PERIOD)
        z1, z2 = mean[3], mean[4]
        a_k, a_d, b = mean[5:]
        A = np.zeros((5, 5))
        A[0, 1] = 1.0
        A[1] = (-a_k, -a_d, -z1, -z2, force)
        B = np.array([[0.0], [b], [0.0], [0.0], [0.0]])
        Qc = np.zeros((5, 5))
        Qc[1, 1] = 4e-5 * b * b
        Phi, Gamma, Qd = discretize(A, B, Qc, PREDICTION_PERIOD)
        expected = mean.copy()
        expected[3:5] = Phi[:2, :2] @ mean[3:5] + Gamma[:2, 0] * force
        expected_P = P.copy()
        expected_P[3:, 3:] = Phi @ P[3:, 3:] @ Phi.T + Qd
        expected_P[3:, :3] = Phi @ P[3:, :3]
        expected_P[:3, 3:] = expected_P[3:, :3].T
        expected_P[:3, :3] += 1e-8 * PREDICTION_PERIOD * np.eye(3)
        np.testing.assert_allclose(new_mean, expected, rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(new_P, expected_P, rtol=1e-10, atol=1e-18)
