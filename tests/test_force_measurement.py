"""Tests of the real cell's observer states (systems/estimation/augmented_model.py and their use in
delayed_filter.py): the force sensor as a measurement in contact through a learned compliance
scale, the lost-contact bound, the disturbance a reading outside the gate lets the filter learn,
the camera's clock offset as a state, and the options' checks."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from active_damping import load_scenario
from active_damping.diagrams.scenario.documents import ScenarioError
from active_damping.systems.estimation.adaptive_model import AdaptiveEnvironmentModel
from active_damping.systems.estimation.augmented_model import AugmentedEnvironmentModel
from active_damping.systems.estimation.environment_model import ExtendedEnvironmentModel
from active_damping.systems.estimation.filter_state import FilterState, Measurement
from active_damping.systems.estimation.kalman import (discretize, kalman_update,
                                                      scalar_update)
from active_damping.systems.estimation.observer import MultiRateKalmanObserver
from active_damping.systems.parameters import ParameterError
from active_damping.systems.plant.contact import LinearContact, SmoothLinearContact

STEP = 0.004
NOMINAL = np.array([1.0, 0.0, 0.2])
NORMAL = np.array([0.0, 0.0, -1.0])
MASS, STIFFNESS, DAMPING = 10.0, 2000.0, 3.0
TRUE_CONTACT = 10000.0


def random_covariance(rng, n):
    root = rng.standard_normal((n, n))
    return root @ root.T + n * np.eye(n)


# --- The maths --------------------------------------------------------------------------------

def test_the_scalar_update_is_the_kalman_update_of_one_measurement():
    rng = np.random.default_rng(1)
    for _ in range(20):
        n = 9
        P = random_covariance(rng, n) * 1e-4
        mean = rng.standard_normal(n)
        H = rng.standard_normal(n)
        variance = float(rng.uniform(1e-6, 1e-3))
        y = float(rng.standard_normal())
        m1, P1, innovation, nis = scalar_update(mean, P, y, H @ mean, H, variance)
        full = kalman_update(mean, P, [y], [[variance]], H[None, :])
        np.testing.assert_allclose(m1, full.mean, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(P1, full.covariance, rtol=1e-9, atol=1e-16)
        assert nis == pytest.approx(full.nis, rel=1e-10)
        # A frozen state keeps its mean (a consider update), and the covariance stays symmetric
        # positive definite.
        m2, P2, _, _ = scalar_update(mean, P, y, H @ mean, H, variance, frozen=[2, 5])
        assert m2[2] == mean[2] and m2[5] == mean[5]
        assert np.all(np.linalg.eigvalsh(P2) > 0)


def test_a_predicted_measurement_replaces_h_times_the_mean():
    rng = np.random.default_rng(2)
    P = random_covariance(rng, 5) * 1e-3
    mean = rng.standard_normal(5)
    H = rng.standard_normal((3, 5))
    y = rng.standard_normal(3)
    linear = kalman_update(mean, P, y, np.eye(3) * 1e-3, H)
    shifted = kalman_update(mean, P, y + 0.1, np.eye(3) * 1e-3, H, predicted=H @ mean + 0.1)
    np.testing.assert_allclose(shifted.mean, linear.mean, atol=1e-12)
    np.testing.assert_allclose(shifted.covariance, linear.covariance, atol=1e-15)


def test_the_augmented_prediction_is_the_exact_linear_transition():
    """On the linear base, the augmented state [base, s, c, w] steps as
    [[Phi, 0, 0, Gamma], [0, I, 0], [0, 0, decay]]: the disturbance a force held over the
    step like the measured one, the scale and the offset constant."""
    base = ExtendedEnvironmentModel(MASS, STIFFNESS, DAMPING, NORMAL, 0.03, 1e-8)
    model = AugmentedEnvironmentModel(base, LinearContact(20000.0), clock_offset=True,
                                      disturbance_std=40.0, disturbance_time=0.1)
    n, nb = model.num_states, base.num_states
    assert (n, model.scale_index, model.clock_index, model.disturbance_index) == (8, 5, 6, 7)
    rng = np.random.default_rng(3)
    P = random_covariance(rng, n) * 1e-4
    mean = rng.standard_normal(n) * 0.01
    force = 7.0
    new_mean, new_P = model.predict(mean, P, force, STEP)
    Phi, Gamma, Qd = discretize(base.F, base.G, base.Qc, STEP)
    decay = np.exp(-STEP / 0.1)
    A = np.eye(n)
    A[:nb, :nb] = Phi
    A[:nb, 7] = Gamma[:, 0]
    A[7, 7] = decay
    Q = np.zeros((n, n))
    Q[:nb, :nb] = Qd
    expected_mean = A @ mean
    expected_mean[:nb] += Gamma[:, 0] * force
    np.testing.assert_allclose(new_mean, expected_mean, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(new_P, A @ P @ A.T + Q, rtol=1e-8, atol=1e-16)


def test_the_augmented_adaptive_prediction_keeps_the_base_block_and_carries_the_cross_terms():
    base = AdaptiveEnvironmentModel(MASS, STIFFNESS, DAMPING, NORMAL, 4e-5)
    model = AugmentedEnvironmentModel(base, LinearContact(20000.0), clock_offset=True)
    n, nb = model.num_states, base.num_states
    rng = np.random.default_rng(4)
    P = random_covariance(rng, n) * 1e-6
    mean = np.concatenate([NOMINAL, [0.01, 0.1], base.nominal_parameters, [1.5, 0.01]])
    new_mean, new_P = model.predict(mean, P, 5.0, STEP)
    base_mean, base_P = base.predict(mean[:nb], P[:nb, :nb], 5.0, STEP)
    np.testing.assert_array_equal(new_mean[:nb], base_mean)
    np.testing.assert_allclose(new_P[:nb, :nb], base_P, rtol=1e-12, atol=1e-20)
    np.testing.assert_array_equal(new_mean[nb:], mean[nb:])
    np.testing.assert_allclose(new_P[nb:, nb:], P[nb:, nb:], rtol=1e-12)
    # The cross terms through the Jacobian: a finite difference of the mean along a direction
    # of the base state, seen from a unit covariance with the extras.
    direction = np.zeros(nb)
    direction[3:5] = (1e-6, 1e-5)
    shifted = base.predict(mean[:nb] + direction, P[:nb, :nb], 5.0, STEP)[0]
    cross = np.zeros((n, n))
    cross[:nb, nb] = direction
    cross[nb, :nb] = direction
    cross[nb, nb] = 1.0
    moved = model.predict(mean, cross, 5.0, STEP)[1][:nb, nb]
    np.testing.assert_allclose(moved, shifted - base_mean, rtol=1e-5, atol=1e-12)


def test_a_reading_measures_the_penetration_and_no_contact_bounds_the_box():
    base = ExtendedEnvironmentModel(MASS, STIFFNESS, DAMPING, NORMAL)
    law = SmoothLinearContact(20000.0, 0.001)
    model = AugmentedEnvironmentModel(base, law, contact_noise=1e-4, contact_error=0.1,
                                      contact_threshold=2.0)
    mean = np.concatenate([NOMINAL, [0.005, 0.0], [1.8]])
    H, predicted, measured, variance, kind = model.force_measurement(mean, 15.0, 0.0065)
    penetration = law.inverse(15.0)
    assert kind == "contact" and measured == 0.0065
    assert predicted == pytest.approx(0.005 + 1.8 * penetration)
    assert H[3] == 1.0 and H[model.scale_index] == pytest.approx(penetration)
    assert variance == pytest.approx(1e-8 + (0.1 * 1.8 * penetration) ** 2)
    # No contact and none estimated: nothing to fuse.
    assert model.force_measurement(mean, 0.5, 0.004) is None
    # No contact while the estimate presses (z3 beyond z1 by more than the threshold's
    # penetration): the box is at least that far.
    H, predicted, measured, _, kind = model.force_measurement(mean, 0.5, 0.008)
    assert kind == "lost" and predicted == 0.005
    assert measured == pytest.approx(0.008 - 1.8 * law.inverse(2.0))
    assert H[model.scale_index] == 0.0


# --- The filter ---------------------------------------------------------------------------------

def contact_run(contact_model, stamp_offset=0.0, tool=None, duration=4.0, initial=(0.0, 0.0),
                noise=1e-4, seed=0, latency_steps=10, **options):
    """The box on its spring pressed by a tool at z3(t) through the true linear contact, seen by
    a camera every 40 ms (``latency_steps`` steps late, stamped ``stamp_offset`` late) and read
    by the force sensor every step. Returns (times, filter states, truth z1 at each state's
    instant, the filter)."""
    if tool is None:
        def tool(t):
            return 0.0015 + 0.008 * np.sin(2 * np.pi * 2.0 * t) * (t > 0.5)

    def rhs(t, y):
        force = max(TRUE_CONTACT * (tool(t) - y[0]), 0.0)
        return [y[1], (-STIFFNESS * y[0] - DAMPING * y[1] + force) / MASS]

    truth = solve_ivp(rhs, (0.0, duration + 0.1), list(initial), max_step=1e-4, rtol=1e-9,
                      atol=1e-12, dense_output=True).sol
    settings = dict(estimate_parameters=True, force_noise_density=4e-5, gate_probability=0.999,
                    reacquire_after=3, history=0.24, measurement_delay=0.04,
                    position_random_walk_density=0.0, force_measurement=True)
    settings.update(options)
    observer = MultiRateKalmanObserver(MASS, STIFFNESS, DAMPING, NOMINAL, NORMAL,
                                       contact_model=contact_model, **settings)
    kalman, state = observer.filter, observer.filter_state(observer.CreateDefaultContext())
    rng = np.random.default_rng(seed)
    times, states, truths = [], [], []
    for k in range(int(round(duration / STEP))):
        t = k * STEP
        z1 = truth(t)[0]
        force = max(TRUE_CONTACT * (tool(t) - z1), 0.0)
        frame = None
        if (k - latency_steps) % 10 == 0 and k >= latency_steps:
            capture = (k - latency_steps) * STEP
            position = NOMINAL + NORMAL * truth(capture)[0] + rng.normal(0.0, noise, 3)
            frame = Measurement(position, np.eye(3) * noise ** 2, True, capture + stamp_offset)
        velocity = (tool(t + 1e-6) - tool(t - 1e-6)) / 2e-6
        state, _ = kalman.step(state, force, frame, k, (tool(t), velocity))
        times.append(t + STEP)
        states.append(state)
        truths.append(truth(t + STEP)[0])
    return np.array(times), states, np.array(truths), kalman


def test_in_contact_the_readings_learn_the_compliance_and_track_the_box():
    # The model's law twice as stiff as the true one: the compliance scale learns 2, and the
    # estimate is better than the camera's alone (the tool leaves and meets the box twice a
    # second).
    law = LinearContact(2 * TRUE_CONTACT)
    times, states, truths, kalman = contact_run(law, contact_noise=5e-5, contact_error=0.02)
    late = times > 2.0
    scale = np.array([s.mean[kalman.model.scale_index] for s in states])
    assert np.all(np.abs(scale[late] - 2.0) < 0.05)
    rms = {}
    for readings in (True, False):
        states, truths = contact_run(law, contact_noise=5e-5, contact_error=0.02,
                                     force_measurement=readings)[1:3]
        errors = np.array([s.mean[3] for s in states]) - truths
        rms[readings] = np.sqrt(np.mean(errors[late] ** 2))
    assert rms[True] < 0.7 * rms[False], rms


def test_the_clock_offset_is_learned_in_contact_and_held_before_it():
    for offset in (0.01, -0.04):
        # Free oscillation until 2 s, then the tool holds the surface at rest.
        times, states, truths, kalman = contact_run(
            LinearContact(TRUE_CONTACT), stamp_offset=offset, initial=(0.02, 0.0),
            tool=lambda t: -0.05 if t < 2.0 else 0.0, duration=4.0, contact_noise=5e-5,
            contact_error=0.0, estimate_clock_offset=True, clock_offset_std=0.02)
        model = kalman.model
        clock = np.array([s.mean[model.clock_index] for s in states])
        variance = np.array([s.covariance[model.clock_index, model.clock_index] for s in states])
        before = times < 1.9
        # Before any contact the offset and the oscillation's phase are one: no frame teaches
        # it, and its prior stands.
        np.testing.assert_array_equal(clock[before], 0.0)
        np.testing.assert_array_equal(variance[before], 0.02 ** 2)
        assert abs(clock[-1] - offset) < 2e-3, (offset, clock[-1])


def test_the_history_re_fuses_the_readings_so_a_late_frame_gives_the_timely_result():
    """Frames 40 ms late, fused at their capture and re-propagated through the stored force
    readings, give the estimate of a filter whose frames came one step after capture, once both
    have the same frames."""
    law = LinearContact(2 * TRUE_CONTACT)
    late = contact_run(law, duration=2.0, contact_noise=5e-5, contact_error=0.02)[1]
    timely = contact_run(law, duration=2.0, contact_noise=5e-5, contact_error=0.02,
                         latency_steps=1)[1]
    for k in range(20, 500, 10):
        np.testing.assert_allclose(late[k].mean, timely[k].mean, rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(late[k].covariance, timely[k].covariance, rtol=1e-6,
                                   atol=1e-16)


def test_a_lost_contact_bounds_the_estimate_raises_the_alarm_and_lets_the_camera_in_at_once():
    law = LinearContact(TRUE_CONTACT)
    observer = MultiRateKalmanObserver(
        MASS, STIFFNESS, DAMPING, NOMINAL, NORMAL, contact_model=law, estimate_parameters=True,
        force_noise_density=4e-5, gate_probability=0.999, reacquire_after=3,
        reacquire_alignment=0.9, adaptation_hold=10, history=0.24, force_measurement=True,
        contact_noise=5e-4, contact_error=0.0, contact_threshold=2.0, disturbance_std=40.0)
    kalman = observer.filter
    # A box estimated at rest in contact at 15 N (z1 = 7.5 mm, z3 = 9 mm), sure of itself.
    mean, covariance = observer.estimate(observer.CreateDefaultContext())
    mean[3:5] = (0.0075, 0.0)
    covariance[:5, :5] = np.diag([1e-4, 1e-4, 1e-4, 2e-5, 1e-4]) ** 2
    state = kalman.initial_state(mean, covariance)
    # The force sensor reads nothing: the box has gone (pushed 15 mm away). One reading 1.3 mm
    # from the bound (0.5 mm of noise) is inside the gate; three together are not.
    for k in range(3):
        state, _ = kalman.step(state, 0.0, None, k, (0.009, 0.0))
        assert (state.alarm_time == state.alarm_time) == (k == 2)
    assert state.mean[3] >= 0.009 - law.inverse(2.0) - 5e-4
    assert state.alarm_time == 2 * STEP and state.alarm_sign == 1.0
    assert state.hold == 10                      # the learned parameters held
    # A frame that shows the box 15 mm away, far outside the gate of the estimate before the
    # reading, is taken at once.
    frame = Measurement(NOMINAL + NORMAL * 0.0225, np.eye(3) * 1e-8, True, 0.0)
    after, info = kalman.step(state, 0.0, frame, 3, (0.009, 0.0))
    assert info.status == "accepted"
    assert abs(after.mean[3] - 0.0225) < 2e-3
    # Without the force's word the same frame is gated, as the first of a run of rejections.
    quiet = kalman.initial_state(mean, covariance)
    for k in range(3):
        quiet, _ = kalman.step(quiet, 15.0, None, k, (0.009, 0.0))
    _, info = kalman.step(quiet, 15.0, frame, 3, (0.009, 0.0))
    assert info.status == "rejected"


def test_the_filter_state_keeps_the_readings_through_a_vector():
    law = LinearContact(TRUE_CONTACT)
    times, states, truths, kalman = contact_run(law, duration=1.0, estimate_clock_offset=True,
                                                disturbance_std=40.0)
    state = states[-1]
    back = FilterState.from_vector(state.to_vector(), kalman.num_states, kalman.history_steps)
    np.testing.assert_array_equal(back.tool_states, state.tool_states)
    np.testing.assert_array_equal(back.force_scales, state.force_scales)
    np.testing.assert_array_equal(back.fused, state.fused)
    assert back.contact_time == state.contact_time
    assert back.to_vector().size == FilterState.vector_size(
        kalman.num_states, kalman.history_steps, kalman.measurement_slots)


# --- The options ----------------------------------------------------------------------------

def test_the_options_are_checked_with_the_field_named():
    with pytest.raises(ParameterError, match="estimate_clock_offset"):
        MultiRateKalmanObserver(MASS, STIFFNESS, DAMPING, NOMINAL, estimate_clock_offset=True)
    with pytest.raises(ParameterError, match="force_measurement"):
        MultiRateKalmanObserver(MASS, STIFFNESS, DAMPING, NOMINAL, force_measurement=True)
    with pytest.raises(ParameterError, match="disturbance_std"):
        MultiRateKalmanObserver(MASS, STIFFNESS, DAMPING, NOMINAL, disturbance_std=10.0)
    with pytest.raises(ParameterError, match="contact_noise"):
        MultiRateKalmanObserver(MASS, STIFFNESS, DAMPING, NOMINAL, force_measurement=True,
                                contact_noise=-1.0, contact_model=LinearContact(1e4))
    with pytest.raises(ScenarioError, match="sensing.observer.clock_offset_std"):
        load_scenario("paper_improved_synthetic", {"sensing.observer.clock_offset_std": 0.0})


def test_paper_improved_has_the_options_and_the_paper_has_none():
    improved = load_scenario("paper_improved").sensing.observer
    assert improved.force_measurement and improved.estimate_clock_offset
    assert improved.disturbance_std == 40.0
    paper = load_scenario("paper").sensing.observer
    assert not paper.force_measurement and not paper.estimate_clock_offset
    assert paper.disturbance_std is None


def test_the_observer_reads_the_tool_state_and_outputs_its_estimates():
    observer = MultiRateKalmanObserver(
        MASS, STIFFNESS, DAMPING, NOMINAL, contact_model=LinearContact(2e4),
        estimate_parameters=True, force_measurement=True, estimate_clock_offset=True)
    context = observer.CreateDefaultContext()
    assert observer.get_tool_state_input_port().size() == 2
    assert observer.get_clock_offset_output_port().Eval(context)[0] == 0.0
    assert observer.get_contact_scale_output_port().Eval(context)[0] == 1.0
    plain = MultiRateKalmanObserver(MASS, STIFFNESS, DAMPING, NOMINAL)
    plain_context = plain.CreateDefaultContext()
    assert plain.get_clock_offset_output_port().Eval(plain_context)[0] == 0.0
    assert plain.get_contact_scale_output_port().Eval(plain_context)[0] == 1.0


def test_readings_before_the_start_are_not_measurements():
    """A sensor still being tared (here reading a 3 N offset with the tool 50 mm clear) says
    nothing about the box before ``force_measurement_start``; after it the same reading is a
    contact reading."""
    options = dict(contact_model=LinearContact(TRUE_CONTACT), estimate_parameters=True,
                   force_noise_density=4e-5, gate_probability=0.999, reacquire_after=3,
                   force_measurement=True, contact_threshold=2.0)
    observer = MultiRateKalmanObserver(MASS, STIFFNESS, DAMPING, NOMINAL, NORMAL,
                                       force_measurement_start=2.0, **options)
    late = observer.filter
    plain = MultiRateKalmanObserver(MASS, STIFFNESS, DAMPING, NOMINAL, NORMAL,
                                    estimate_parameters=True, force_noise_density=4e-5,
                                    gate_probability=0.999, reacquire_after=3).filter
    state = late.initial_state(*observer.estimate(observer.CreateDefaultContext()))
    reference = plain.initial_state(state.mean[:8], state.covariance[:8, :8])
    for k in range(5):
        state, _ = late.step(state, 3.0, None, k, (-0.05, 0.0))
        reference, _ = plain.step(reference, 3.0, None, k)
    np.testing.assert_allclose(state.mean[:8], reference.mean, rtol=1e-12, atol=1e-15)
    assert state.alarm_time != state.alarm_time
    # At the start the reading is one of contact: the box is pulled to the tool.
    for k in range(500, 503):
        state, _ = late.step(state, 3.0, None, k, (-0.05, 0.0))
    assert state.contact_time == 502 * STEP
    assert state.mean[3] < -0.01
