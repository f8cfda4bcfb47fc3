"""Tests of the MultiRateKalmanObserver LeafSystem (systems/observer.py): alone and inside a diagram with
the environment and a synthetic delayed camera; the filter it wraps is tested in test_kalman.py."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

import systems.delayed_filter
import systems.kalman
import systems.observer
from systems.environment import LumpedMassEnvironment, MassSpringDamperEnvironment
from systems.observer import MultiRateKalmanObserver
from test_kalman import (
    CAMERA_COVARIANCE, DELAY_STEPS, MEASUREMENT_STEPS, NOMINAL_POSITION, PREDICTION_PERIOD, rms)


def test_the_filter_names_are_importable_from_the_observer_module():
    for module in (systems.kalman, systems.delayed_filter):
        for name in dir(module):
            value = getattr(module, name)
            if not name.startswith("_") and getattr(value, "__module__", None) == module.__name__:
                assert getattr(systems.observer, name) is value, name


# --- The LeafSystem -------------------------------------------------------------------------------

def fixed_observer_context(observer, force=0.0, position=NOMINAL_POSITION, valid=0.0):
    context = observer.CreateDefaultContext()
    observer.get_measured_force_input_port().FixValue(context, [force])
    observer.get_position_measurement_input_port().FixValue(context, position)
    observer.get_measurement_covariance_input_port().FixValue(context, CAMERA_COVARIANCE.ravel())
    observer.get_measurement_valid_input_port().FixValue(context, [valid])
    return context


def test_output_held_over_a_step_is_the_prediction_for_the_next_instant():
    observer = MultiRateKalmanObserver(10.0, 2000.0, 3.0, NOMINAL_POSITION,
                                       initial_environment_state=[0.02, 0.0])
    assert observer.get_environment_state_output_port().get_name() == "environment_state"
    context = fixed_observer_context(observer, force=4.0)
    mean, covariance = observer.estimate(context)
    np.testing.assert_array_equal(observer.get_environment_state_output_port().Eval(context),
                                  [0.02, 0.0])
    simulator = Simulator(observer, context)
    kalman = observer.filter
    for k in range(3):
        simulator.AdvanceTo(k * PREDICTION_PERIOD + 0.001)       # just after the update at t_k
        mean, covariance = kalman.predict(mean, covariance, 4.0)    # the prediction for t_{k+1}
        np.testing.assert_allclose(observer.get_environment_state_output_port().Eval(context),
                                   mean[3:5], rtol=1e-12)
        np.testing.assert_allclose(observer.get_workpiece_position_output_port().Eval(context),
                                   mean[:3] + np.array([0.0, 0.0, -1.0]) * mean[3], rtol=1e-12)
        np.testing.assert_allclose(observer.get_estimated_state_output_port().Eval(context), mean)
    # The frame read at t = 0 would show the position at t = -40 ms: before the history, missing.
    assert observer.missing_measurements(context) == 1


def test_counts_in_a_context_and_restart():
    observer = MultiRateKalmanObserver(10.0, 2000.0, 3.0, NOMINAL_POSITION)
    context = fixed_observer_context(observer, position=NOMINAL_POSITION, valid=1.0)
    simulator = Simulator(observer, context)
    simulator.AdvanceTo(0.41)                         # frames at 0, 0.04, ..., 0.40
    assert observer.accepted_measurements(context) == 10
    assert observer.missing_measurements(context) == 1
    observer.get_position_measurement_input_port().FixValue(context, NOMINAL_POSITION + [0, 0, 0.05])
    simulator.AdvanceTo(0.45)
    assert observer.rejected_measurements(context) == 1
    np.testing.assert_array_equal(observer.get_measurement_counts_output_port().Eval(context),
                                  [10, 1, 1])
    # The held outputs (state groups of their own) agree with the packed filter state.
    nis = observer.get_innovation_nis_output_port().Eval(context)[0]
    assert nis == observer.filter_state(context).nis and nis > 0
    copy = context.Clone()
    observer.set_initial_estimate(copy, np.concatenate([NOMINAL_POSITION, [0.01, 0.0]]))
    np.testing.assert_array_equal(observer.get_measurement_counts_output_port().Eval(copy), [0, 0, 0])
    np.testing.assert_array_equal(observer.get_environment_state_output_port().Eval(copy),
                                  [0.01, 0.0])
    np.testing.assert_array_equal(observer.get_workpiece_position_output_port().Eval(copy),
                                  NOMINAL_POSITION + np.array([0.0, 0.0, -1.0]) * 0.01)
    assert np.isnan(observer.get_innovation_nis_output_port().Eval(copy)[0])
    assert observer.rejected_measurements(context) == 1


def test_a_saved_filter_state_restores_the_held_outputs():
    observer = MultiRateKalmanObserver(10.0, 2000.0, 3.0, NOMINAL_POSITION,
                                       initial_environment_state=[0.02, 0.0])
    context = fixed_observer_context(observer, force=4.0, valid=1.0)
    saved = observer.filter_state(context)
    Simulator(observer, context).AdvanceTo(0.2)
    moved = observer.get_environment_state_output_port().Eval(context).copy()
    observer.set_filter_state(context, saved)
    np.testing.assert_array_equal(observer.get_environment_state_output_port().Eval(context),
                                  saved.mean[3:5])
    assert not np.array_equal(moved, saved.mean[3:5])
    np.testing.assert_array_equal(observer.get_workpiece_position_output_port().Eval(context),
                                  observer.model.workpiece_position(saved.mean))


class SyntheticCamera(LeafSystem):
    """Samples the workpiece centre x_s + n z1 with Gaussian noise every 40 ms and holds it; read by
    the observer at the next camera instant, each frame is 40 ms old (the paper's delay)."""

    def __init__(self, workpiece_position, covariance, seed, num_frames=200):
        super().__init__()
        self._position = np.asarray(workpiece_position, dtype=float)
        self._covariance = np.asarray(covariance, dtype=float)
        # Noise indexed by frame number keeps the system deterministic per context.
        self._noise = (np.linalg.cholesky(self._covariance)
                       @ np.random.default_rng(seed).standard_normal((3, num_frames))).T
        self._period = MEASUREMENT_STEPS * PREDICTION_PERIOD
        self._state = self.DeclareVectorInputPort("environment_state", 2)
        self.DeclareDiscreteState(4)                 # position (3), valid
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._capture)
        self.DeclareVectorOutputPort(
            "position_measurement", 3,
            lambda context, out: out.SetFromVector(context.get_discrete_state_vector().value()[:3]),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "measurement_covariance", 9,
            lambda context, out: out.SetFromVector(self._covariance.ravel()),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareVectorOutputPort(
            "measurement_valid", 1,
            lambda context, out: out.SetFromVector(context.get_discrete_state_vector().value()[3:]),
            prerequisites_of_calc={self.xd_ticket()})

    def _capture(self, context, discrete_state):
        frame = int(round(context.get_time() / self._period))
        z1 = self._state.Eval(context)[0]
        position = self._position + np.array([0.0, 0.0, -1.0]) * z1 + self._noise[frame]
        discrete_state.get_mutable_vector().SetFromVector(np.append(position, 1.0))


@pytest.mark.parametrize("chain", [False, True])
def test_observer_in_a_diagram_tracks_the_environment(chain):
    if chain:
        parameters = ([10.0, 4.0], [2000.0, 9000.0], [3.0, 1.0])
        environment = LumpedMassEnvironment(*parameters)
    else:
        parameters = (10.0, 2000.0, 3.0)
        environment = MassSpringDamperEnvironment(*parameters)
    builder = DiagramBuilder()
    builder.AddSystem(environment)
    force = builder.AddSystem(ConstantVectorSource([5.0]))
    camera = builder.AddSystem(SyntheticCamera(NOMINAL_POSITION, CAMERA_COVARIANCE, seed=5))
    observer = builder.AddSystem(MultiRateKalmanObserver(*parameters, NOMINAL_POSITION))
    builder.Connect(force.get_output_port(), environment.get_contact_force_input_port())
    builder.Connect(force.get_output_port(), observer.get_measured_force_input_port())
    builder.Connect(environment.get_contact_point_state_output_port(), camera.get_input_port())
    for name in ("position_measurement", "measurement_covariance", "measurement_valid"):
        builder.Connect(camera.GetOutputPort(name), observer.GetInputPort(name))
    true_log = LogVectorOutput(environment.get_contact_point_state_output_port(), builder,
                               PREDICTION_PERIOD)
    estimate_log = LogVectorOutput(observer.get_environment_state_output_port(), builder,
                                   PREDICTION_PERIOD)
    capture_log = LogVectorOutput(observer.get_capture_position_prediction_output_port(), builder,
                                  PREDICTION_PERIOD)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    environment.set_initial_state(environment.GetMyMutableContextFromRoot(context), [0.02, 0.0])
    simulator = Simulator(diagram, context)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    simulator.AdvanceTo(2.0)
    times = true_log.FindLog(context).sample_times()
    truth = true_log.FindLog(context).data()[0]
    estimate = estimate_log.FindLog(context).data()[0]
    after = times >= 0.5
    error = rms((estimate - truth)[after])
    # The logger at t_k sees the value held since t_{k-1}: the prediction for t_k.
    one_step_late = rms((estimate[:-1] - truth[1:])[after[1:]])
    print(f"diagram ({'chain' if chain else 'one mass'}): z1 RMS after 0.5 s {1e3 * error:.3f} mm "
          f"(compared one step late: {1e3 * one_step_late:.3f} mm)")
    assert error <= 0.3e-3
    assert one_step_late > 2.0 * error
    # Read at t_k, the capture prediction is the position at t_k - 40 ms (10 samples earlier).
    capture = capture_log.FindLog(context).data()
    true_positions = NOMINAL_POSITION[:, None] + np.array([[0.0], [0.0], [-1.0]]) * truth
    capture_error = (capture[:, DELAY_STEPS:] - true_positions[:, :-DELAY_STEPS])[:, after[10:]]
    assert rms(capture_error[2]) <= 0.3e-3
    assert np.max(np.abs(capture_error[:2])) < 1e-3
    observer_context = observer.GetMyContextFromRoot(context)
    assert observer.accepted_measurements(observer_context) == 49
    assert observer.rejected_measurements(observer_context) == 0


# --- Parameter validation -------------------------------------------------------------------------

@pytest.mark.parametrize("options,name", [
    (dict(prediction_period=0.0), "prediction_period"),
    (dict(prediction_period=-0.004), "prediction_period"),
    (dict(measurement_period=0.0), "measurement_period"),
    (dict(measurement_period=0.041), "measurement_period"),
    (dict(measurement_period=0.002), "measurement_period"),
    (dict(measurement_delay=-0.04), "measurement_delay"),
    (dict(measurement_delay=0.041), "measurement_delay"),
    (dict(mass=0.0), "mass"),
    (dict(stiffness=-1.0), "stiffness"),
    (dict(damping=-3.0), "damping"),
    (dict(mass=[10.0, 5.0]), "same length"),
    (dict(initial_position=[1.0, 0.0]), "initial_position"),
    (dict(contact_normal=(0.0, 0.0, 0.0)), "contact_normal"),
    (dict(force_noise_density=-1.0), "force_noise_density"),
    (dict(position_random_walk_density=np.nan), "position_random_walk_density"),
    (dict(initial_environment_state=[0.0, 0.0, 0.0]), "initial_environment_state"),
    (dict(initial_position_std=0.0), "initial_position_std"),
    (dict(initial_displacement_std=[0.1, 0.1]), "initial_displacement_std"),
    (dict(initial_velocity_std=-0.3), "initial_velocity_std"),
    (dict(initial_covariance=np.eye(4)), "initial_covariance"),
    (dict(initial_covariance=-np.eye(5)), "initial_covariance"),
    (dict(gate_probability=1.0), "gate_probability"),
])
def test_invalid_parameters_raise(options, name):
    arguments = dict(mass=10.0, stiffness=2000.0, damping=3.0, initial_position=NOMINAL_POSITION)
    arguments.update(options)
    with pytest.raises(ValueError, match=name):
        MultiRateKalmanObserver(**arguments)


def test_zero_delay_and_no_gate_are_accepted():
    observer = MultiRateKalmanObserver(10.0, 2000.0, 3.0, NOMINAL_POSITION, measurement_delay=0.0,
                                       gate_probability=None)
    assert observer.filter.delay_steps == 0 and observer.filter.gate_threshold is None
    context = fixed_observer_context(observer, valid=1.0)
    Simulator(observer, context).AdvanceTo(0.05)
    assert observer.accepted_measurements(context) == 2          # frames at 0 and 0.04 s
