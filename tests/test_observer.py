"""Tests of the MultiRateKalmanObserver LeafSystem (systems/estimation/observer.py): alone and inside a diagram with
the environment and a synthetic delayed camera; the filter it wraps is tested in test_kalman.py."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

import active_damping.systems.estimation.delayed_filter
import active_damping.systems.estimation.environment_model
import active_damping.systems.estimation.filter_state
import active_damping.systems.estimation.kalman
import active_damping.systems.estimation.observer
from active_damping.systems.plant.environment import LumpedMassEnvironment, MassSpringDamperEnvironment
from active_damping.systems.estimation.observer import MultiRateKalmanObserver
from active_damping.systems.sensing.position_sensor import position_sensor_system
from test_kalman import (
    CAMERA_COVARIANCE, DELAY_STEPS, NOMINAL_POSITION, PREDICTION_PERIOD, rms)


def test_the_filter_names_are_importable_from_the_observer_module():
    for module in (active_damping.systems.estimation.kalman,
                   active_damping.systems.estimation.environment_model,
                   active_damping.systems.estimation.filter_state,
                   active_damping.systems.estimation.delayed_filter):
        for name in dir(module):
            value = getattr(module, name)
            if not name.startswith("_") and getattr(value, "__module__", None) == module.__name__:
                assert getattr(active_damping.systems.estimation.observer, name) is value, name


# --- The LeafSystem -------------------------------------------------------------------------------

def fixed_observer_context(observer, force=0.0, position=NOMINAL_POSITION, valid=0.0,
                           time=np.nan):
    context = observer.CreateDefaultContext()
    observer.get_measured_force_input_port().FixValue(context, [force])
    observer.get_position_measurement_input_port().FixValue(context, position)
    observer.get_measurement_covariance_input_port().FixValue(context, CAMERA_COVARIANCE.ravel())
    observer.get_measurement_valid_input_port().FixValue(context, [valid])
    observer.get_measurement_time_input_port().FixValue(context, [time])
    return context


def offer(observer, context, simulator, time, position=NOMINAL_POSITION, valid=1.0):
    """Puts a frame captured at ``time`` on the ports and advances past the next update."""
    observer.get_position_measurement_input_port().FixValue(context, position)
    observer.get_measurement_valid_input_port().FixValue(context, [valid])
    observer.get_measurement_time_input_port().FixValue(context, [time])
    simulator.AdvanceTo(context.get_time() + PREDICTION_PERIOD)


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
    # No frame on the ports (a capture time of NaN): nothing is counted.
    np.testing.assert_array_equal(observer.get_measurement_counts_output_port().Eval(context),
                                  [0, 0, 0, 0])


def test_each_frame_is_taken_once_when_its_capture_time_changes():
    observer = MultiRateKalmanObserver(10.0, 2000.0, 3.0, NOMINAL_POSITION, history=0.24)
    context = fixed_observer_context(observer, valid=1.0, time=0.0)
    simulator = Simulator(observer, context)
    simulator.AdvanceTo(0.4)         # the same frame on the ports at 101 updates: taken once
    assert observer.accepted_measurements(context) == 1
    for k in range(9):               # frames captured 100 to 200 ms ago, between the steps
        offer(observer, context, simulator, 0.2 + 0.013 * k)
    assert observer.accepted_measurements(context) == 10
    # Invalid: missing; captured before the observer started: missing; older than the history
    # (0.24 s here): outside, dropped; a capture time already fused: ignored.
    offer(observer, context, simulator, 0.40, valid=0.0)
    offer(observer, context, simulator, -0.004)
    offer(observer, context, simulator, context.get_time() - 0.25)
    offer(observer, context, simulator, 0.2 + 0.013 * 8)
    offer(observer, context, simulator, 0.44, position=NOMINAL_POSITION + [0, 0, 0.05])
    np.testing.assert_array_equal(observer.get_measurement_counts_output_port().Eval(context),
                                  [10, 1, 2, 1])
    assert observer.outside_measurements(context) == 1
    # The held outputs (state groups of their own) agree with the packed filter state.
    nis = observer.get_innovation_nis_output_port().Eval(context)[0]
    assert nis == observer.filter_state(context).nis and nis > 16.27
    recent = observer.get_recent_nis_output_port().Eval(context)
    assert recent[0] == nis and np.all(np.isfinite(recent[:11])) and np.all(np.isnan(recent[11:]))
    assert observer.get_last_fusion_time_output_port().Eval(context)[0] == pytest.approx(0.304)


def test_restart_clears_the_counts():
    observer = MultiRateKalmanObserver(10.0, 2000.0, 3.0, NOMINAL_POSITION)
    context = fixed_observer_context(observer, valid=1.0, time=0.0)
    simulator = Simulator(observer, context)
    simulator.AdvanceTo(0.05)
    offer(observer, context, simulator, 0.01, position=NOMINAL_POSITION + [0, 0, 0.05])
    copy = context.Clone()
    observer.set_initial_estimate(copy, np.concatenate([NOMINAL_POSITION, [0.01, 0.0]]))
    np.testing.assert_array_equal(observer.get_measurement_counts_output_port().Eval(copy),
                                  [0, 0, 0, 0])
    np.testing.assert_array_equal(observer.get_environment_state_output_port().Eval(copy),
                                  [0.01, 0.0])
    np.testing.assert_array_equal(observer.get_workpiece_position_output_port().Eval(copy),
                                  NOMINAL_POSITION + np.array([0.0, 0.0, -1.0]) * 0.01)
    assert np.isnan(observer.get_innovation_nis_output_port().Eval(copy)[0])
    assert observer.rejected_measurements(context) == 1


def test_a_saved_filter_state_restores_the_held_outputs():
    observer = MultiRateKalmanObserver(10.0, 2000.0, 3.0, NOMINAL_POSITION,
                                       initial_environment_state=[0.02, 0.0])
    context = fixed_observer_context(observer, force=4.0, valid=1.0, time=0.0)
    saved = observer.filter_state(context)
    Simulator(observer, context).AdvanceTo(0.2)
    moved = observer.get_environment_state_output_port().Eval(context).copy()
    observer.set_filter_state(context, saved)
    np.testing.assert_array_equal(observer.get_environment_state_output_port().Eval(context),
                                  saved.mean[3:5])
    assert not np.array_equal(moved, saved.mean[3:5])
    np.testing.assert_array_equal(observer.get_workpiece_position_output_port().Eval(context),
                                  observer.model.workpiece_position(saved.mean))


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
    # The synthetic camera: frames every 40 ms, seen by the observer 40 ms after capture.
    camera = builder.AddSystem(position_sensor_system(
        NOMINAL_POSITION, period=0.04, noise_std=np.sqrt(np.diag(CAMERA_COVARIANCE)), seed=5,
        latency=0.04, step=PREDICTION_PERIOD))
    observer = builder.AddSystem(MultiRateKalmanObserver(*parameters, NOMINAL_POSITION))
    builder.Connect(force.get_output_port(), environment.get_contact_force_input_port())
    builder.Connect(force.get_output_port(), observer.get_measured_force_input_port())
    builder.Connect(environment.get_contact_point_state_output_port(),
                    camera.get_environment_state_input_port())
    for name in ("position_measurement", "measurement_covariance", "measurement_valid",
                 "measurement_time"):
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
    (dict(history=0.02), "history"),
    (dict(history=0.041), "history"),
    (dict(adaptation_hold=2), "adaptation_hold"),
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
    # The default history is the expected delay and 80 ms more.
    assert observer.filter.history_steps == 20
    context = fixed_observer_context(observer, valid=1.0)
    simulator = Simulator(observer, context)
    # Each captured at the update that reads it (the update at the current time).
    offer(observer, context, simulator, 0.0)
    offer(observer, context, simulator, 0.004)
    offer(observer, context, simulator, 0.012)     # after the next instant: outside
    assert observer.accepted_measurements(context) == 2
    assert observer.outside_measurements(context) == 1


def test_an_observer_option_is_one_field_of_its_parameters_and_the_code_that_reads_it():
    """docs/scenarios.md's worked example: an option added to the parameters dataclass reaches
    the observer whole, by keyword too, and is checked by the dataclass's own validate."""
    import dataclasses
    from typing import Optional

    from active_damping.systems.estimation.observer_parameters import ObserverParameters
    from active_damping.systems.parameters import require_optional_positive

    @dataclasses.dataclass
    class WithFloor(ObserverParameters):
        measurement_std_floor: Optional[float] = None

        def validate(self):
            ObserverParameters.validate(self)
            require_optional_positive("measurement_std_floor", self.measurement_std_floor)
            return self

    def observer(**options):
        return MultiRateKalmanObserver(10.0, 2000.0, 3.0, [1.0, 0.0, 0.2],
                                       parameters=WithFloor(), **options)

    assert observer().parameters.measurement_std_floor is None
    assert observer(measurement_std_floor=2e-4).parameters.measurement_std_floor == 2e-4
    with pytest.raises(ValueError, match="^measurement_std_floor: must be positive"):
        observer(measurement_std_floor=-1.0)
    with pytest.raises(TypeError, match="unknown option"):
        observer(no_such_option=1.0)
