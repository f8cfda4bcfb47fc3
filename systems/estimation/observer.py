"""Multi-rate Kalman observer of the environment with time-stamped camera measurements (paper Sec. IV-A).

:class:`MultiRateKalmanObserver` is the Drake LeafSystem. The maths it wraps lives in plain functions
and classes so that it can be tested without Drake; their names are importable from here too:

- :mod:`active_damping.systems.estimation.kalman`: :func:`discretize` (exact zero-order hold, Van Loan's process noise),
  :func:`kalman_predict`, :func:`kalman_update` (gated, Joseph form) and :func:`chi_square_quantile`;
- :mod:`active_damping.systems.estimation.environment_model`: :class:`ExtendedEnvironmentModel`
  (the static workpiece position ``x_s`` and the environment's state ``z``, seen by the camera as
  ``x_s + n z1``);
- :mod:`active_damping.systems.estimation.delayed_filter`: :class:`DelayedKalmanFilter`, which
  fuses each camera measurement exactly at its capture time, with its
  :mod:`~active_damping.systems.estimation.filter_state` (:class:`FilterState`,
  :class:`Measurement` and :class:`StepInfo`).
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from active_damping.systems.estimation.adaptive_model import AdaptiveEnvironmentModel
from active_damping.systems.estimation.augmented_model import AugmentedEnvironmentModel
from active_damping.systems.estimation.observer_parameters import ObserverParameters, integer_ratio
from active_damping.systems.estimation.delayed_filter import DelayedKalmanFilter
from active_damping.systems.estimation.environment_model import ExtendedEnvironmentModel
from active_damping.systems.estimation.filter_state import (
    NIS_HISTORY, FilterState, Measurement, StepInfo)
from active_damping.systems.estimation.kalman import (
    KalmanUpdate, chi_square_quantile, discretize, kalman_predict, kalman_update, scalar_update)
from active_damping.systems.parameters import ParameterError

__all__ = [
    "DelayedKalmanFilter", "ExtendedEnvironmentModel", "FilterState", "KalmanUpdate", "Measurement",
    "MultiRateKalmanObserver", "ObserverParameters", "StepInfo", "chi_square_quantile", "discretize",
    "kalman_predict", "kalman_update", "scalar_update"]


def _per_entry(name, value, size):
    """A prior standard deviation (validated positive by ObserverParameters) for ``size``
    entries: one number for all, or one each."""
    array = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    if array.size == 1:
        return np.full(size, array[0])
    if array.size != size:
        raise ParameterError(name, f"must be one number or {size}, got {array.size}")
    return array


class MultiRateKalmanObserver(LeafSystem):
    """Multi-rate Kalman observer of the workpiece and its environment mode (paper Eqs. 53-54).

    The model (Sec. IV-A) extends the environment ``m dz2/dt = -k z1 - d z2 + f_c`` (or a lumped-mass
    chain) with the static nominal workpiece position ``x_s``; the camera measures the workpiece centre
    ``x_s + contact_normal * z1`` with the covariance it reports (Eq. 54). The environment parameters
    are those the controller believes (they may be wrong); model errors are covered by the process
    noise: a white force disturbance on the contact mass (``force_noise_density``, N^2 s) and a slow
    random walk of ``x_s`` (``position_random_walk_density``, m^2/s per axis). The discretisation is
    exact for the linear model (zero-order hold on the force, matrix exponential; Van Loan for the noise).

    .. pydrake_system::

        name: MultiRateKalmanObserver
        input_ports:
        - measured_force
        - position_measurement
        - measurement_covariance
        - measurement_valid
        - measurement_time
        - tool_state
        output_ports:
        - environment_state
        - workpiece_position
        - estimated_state
        - measurement_counts
        - capture_position_prediction
        - environment_parameters
        - innovation_nis
        - recent_nis
        - last_fusion_time
        - clock_offset
        - contact_scale

    With ``estimate_parameters`` the model is :class:`active_damping.systems.estimation.adaptive_model.AdaptiveEnvironmentModel`
    (the single mass with k/m, d/m and 1/m as states, an extended Kalman filter: an option beyond
    the paper); ``environment_parameters`` is then the estimated (m, k, d) (kg, N/m, N s/m), else the
    model's. ``innovation_nis`` is the normalised innovation squared of the last measurement that
    reached the gate (about 3 on average for a consistent filter; NaN before the first): the filter's
    health at a glance; ``recent_nis`` those of the last 16, newest first (NaN-padded), for a
    health test over a window; ``last_fusion_time`` the capture time of the newest accepted frame
    (NaN before the first). With ``reacquire_after`` N, the N+1-th gated measurement in a row is
    fused with the prior covariance inflated until it passes the gate, so that a drifted estimate
    cannot lock the camera out. With ``adaptation_hold`` (and ``estimate_parameters``), the
    parameters are held while the innovations say a disturbance is at work (see
    :class:`~active_damping.systems.estimation.delayed_filter.DelayedKalmanFilter`).

    With ``force_measurement`` (an option beyond the paper) every update also fuses the force
    reading with the tool's position (``tool_state``, [z3, z4]) read at the same instant, as a
    measurement of the penetration through ``contact_model`` and a learned compliance scale
    (``contact_scale``); a reading far from the estimate lets the next frames that agree with it
    past the gate at once. With ``estimate_clock_offset`` the camera's clock offset (stamp less
    capture, s) is a state, output as ``clock_offset``, and each frame is fused at its stamp less
    its estimate (see :mod:`active_damping.systems.estimation.augmented_model`).

    Timing (one periodic discrete update every ``prediction_period``, at t_k = k * prediction_period):

    - Every update reads ``measurement_time`` (1, s): the capture time of the frame on the
      measurement ports (NaN: none yet), and ``measurement_valid`` (1). When the capture time
      differs from the last frame read, or the same frame has become valid, the frame is new and
      the update reads ``position_measurement`` (3, m)
      and ``measurement_covariance`` (9, the row-major 3x3 covariance, m^2), and fuses the frame as a
      measurement of the workpiece centre at its capture time, exactly (see
      :class:`~active_damping.systems.estimation.delayed_filter.DelayedKalmanFilter`): whatever its latency (up to
      ``history``), lateness or order of arrival. It is counted as missing when
      ``measurement_valid < 0.5``, when the covariance is not finite and positive definite, or when
      it was captured before the observer's first update; as outside when it was captured more
      than ``history`` ago (or after the next instant: a wrong stamp), and dropped; as rejected when
      its normalised innovation squared exceeds the chi-square(3) ``gate_probability`` quantile.
      Rejected measurements do not shrink the covariance, so the gate widens during a run of
      rejections.
    - Then every update predicts one step ahead with the ``measured_force`` (1, N) read at t, held over
      the step.
    - The outputs held over [t_k, t_{k+1}) are the PREDICTION for t_{k+1}: a controller whose discrete
      update also runs at t_{k+1} (and, as Drake's simultaneous updates do, reads the values from before
      the instant) sees the estimate for its own instant. ``environment_state`` is the estimated
      ``[z1, z2]``, ``workpiece_position`` is ``x_s + contact_normal * z1``, ``estimated_state`` the
      whole mean ``[x_s, x1, v1, ...]`` and ``measurement_counts`` ``[accepted, rejected, missing,
      outside]``.
    - ``capture_position_prediction`` is the predicted workpiece centre at ``t_{k+1} -
      measurement_delay``, given every frame captured before that instant: the estimate at the
      capture instant of the frame expected next, the search prior for an edge tracker that runs
      just before that frame is due. A tracker that runs just after the capture wants
      ``workpiece_position`` instead (the prediction for its next step).

    A camera that is sampled and held every ``measurement_period`` (a ZeroOrderHold, RgbdSensorDiscrete)
    and read by this observer at the same instants is seen one measurement period after its capture,
    because the observer reads the value from before the instant: with the paper's 40 ms camera period
    that is the expected 40 ms delay, ``measurement_delay = measurement_period``.

    Everything (the mean and covariance of the last ``history / prediction_period + 1`` instants,
    the forces applied since, the frames fused in that window, the counters) lives in the discrete
    state vector, so contexts copy and simulations are deterministic.

    Args:
        mass, stiffness, damping: the environment as modelled: scalars, or equal-length sequences for a
            chain (see :class:`~active_damping.systems.plant.environment.LumpedMassModel`).
        initial_position: the nominal workpiece centre, the prior mean of ``x_s`` (m).
        contact_normal: unit vector from the tool into the environment (normalised here).
        measurement_period: the camera's period (s), an integer multiple of the prediction period.
        parameters: the sampling, noise model, prior and gate as one
            :class:`~active_damping.systems.estimation.observer_parameters.ObserverParameters` (or a
            dataclass derived from it, such as a scenario's ``sensing.observer`` block), taken whole
            and validated once (:meth:`ObserverParameters.validate` says what each field means);
            default its defaults.
        initial_environment_state: prior mean of the environment state ([z1, z2] or the chain's full
            state; default at rest).
        initial_covariance: a full prior covariance that replaces the prior standard deviations.
        contact_model: the model's contact law
            (:class:`~active_damping.systems.plant.contact.ContactModel`), for
            ``force_measurement``.
        force_sensor_noise: the force sensor's noise (N, one sigma), for ``force_measurement``.
        force_measurement_start: the readings are measurements from this time on (s; the
            sensor's tare may take the time before).
        **options: any field of ``parameters`` by name (``history=0.24``), replacing its value: the
            keyword constructor. The prior standard deviations may be given per entry for a chain.
    """

    def __init__(self, mass, stiffness, damping, initial_position, contact_normal=(0.0, 0.0, -1.0),
                 *, measurement_period=0.04, parameters: ObserverParameters | None = None,
                 initial_environment_state=None, initial_covariance=None, contact_model=None,
                 force_sensor_noise=0.0, force_measurement_start=0.0, **options):
        super().__init__()
        parameters = parameters if parameters is not None else ObserverParameters()
        if options:
            try:
                parameters = dataclasses.replace(parameters, **options)
            except TypeError:
                known = ", ".join(f.name for f in dataclasses.fields(parameters))
                unknown = ", ".join(sorted(set(options) - {f.name for f in
                                                            dataclasses.fields(parameters)}))
                raise TypeError(f"MultiRateKalmanObserver: unknown option(s) {unknown} "
                                f"(known: {known})") from None
        self.parameters = p = parameters.validate()
        prediction_period = p.prediction_period
        if not np.isfinite(measurement_period) or measurement_period <= 0:
            raise ParameterError("measurement_period", f"must be positive, got {measurement_period}")
        measurement_steps = integer_ratio(measurement_period, prediction_period)
        if measurement_steps is None or measurement_steps < 1:
            raise ParameterError("measurement_period", (
                f"must be an integer multiple of prediction_period, got {measurement_period} and "
                f"{prediction_period}"))
        delay_steps = integer_ratio(p.measurement_delay, prediction_period)
        history_steps = integer_ratio(p.history_length(), prediction_period)
        gate_threshold = (None if p.gate_probability is None
                          else chi_square_quantile(p.gate_probability, 3))
        position = np.asarray(initial_position, dtype=float).ravel()
        if position.size != 3 or not np.all(np.isfinite(position)):
            raise ValueError(f"initial_position must be a finite 3-vector, got {position.tolist()}")
        if p.estimate_parameters:
            if np.size(mass) != 1:
                raise ValueError("estimate_parameters needs the single-mass model")
            model = AdaptiveEnvironmentModel(
                float(np.ravel(mass)[0]), float(np.ravel(stiffness)[0]),
                float(np.ravel(damping)[0]), contact_normal, p.force_noise_density,
                p.position_random_walk_density, p.parameter_std)
            n_environment = 2
        else:
            model = ExtendedEnvironmentModel(mass, stiffness, damping, contact_normal,
                                             p.force_noise_density, p.position_random_walk_density,
                                             p.velocity_noise_density)
            n_environment = model.environment.num_states
        if p.force_measurement:
            if contact_model is None:
                raise ParameterError("force_measurement", "needs the model's contact law "
                                     "(contact_model)")
            model = AugmentedEnvironmentModel(
                model, contact_model, contact_scale_std=p.contact_scale_std,
                contact_noise=p.contact_noise, contact_error=p.contact_error,
                force_noise=force_sensor_noise, contact_threshold=p.contact_threshold,
                clock_offset=p.estimate_clock_offset, clock_offset_std=p.clock_offset_std,
                clock_offset_walk=p.clock_offset_walk, clock_offset_limit=p.clock_offset_limit,
                disturbance_std=p.disturbance_std, disturbance_time=p.disturbance_time)
        # Frames come one a camera period: the window holds at most this many captures.
        slots = history_steps // measurement_steps + 2
        self._filter = DelayedKalmanFilter(model, prediction_period, delay_steps, gate_threshold,
                                           p.reacquire_after, history_steps, slots,
                                           p.adaptation_hold, p.reacquire_alignment,
                                           force_measurement_start)
        self._prediction_period = float(prediction_period)
        self._measurement_steps = measurement_steps
        n = model.num_states

        environment = np.zeros(n_environment)
        if initial_environment_state is not None:
            given = np.asarray(initial_environment_state, dtype=float).ravel()
            if given.size not in (2, n_environment) or not np.all(np.isfinite(given)):
                raise ValueError(f"initial_environment_state must have 2 or {n_environment} finite "
                                 f"entries, got {given.tolist()}")
            environment[:given.size] = given
        mean = model.initial_mean(position, environment)
        if initial_covariance is None:
            masses = n_environment // 2
            displacement = _per_entry("initial_displacement_std", p.initial_displacement_std, masses)
            velocity = _per_entry("initial_velocity_std", p.initial_velocity_std, masses)
            std = np.concatenate([_per_entry("initial_position_std", p.initial_position_std, 3),
                                  np.column_stack([displacement, velocity]).ravel()])
            covariance = model.initial_covariance(np.diag(std**2))
        else:
            covariance = np.asarray(initial_covariance, dtype=float)
            if covariance.shape != (n, n) or not np.all(np.isfinite(covariance)):
                raise ValueError(f"initial_covariance must be a finite {n}x{n} matrix")
            if not np.allclose(covariance, covariance.T) or np.any(np.linalg.eigvalsh(covariance) <= 0):
                raise ValueError("initial_covariance must be symmetric positive definite")
        self._initial = self._filter.initial_state(mean, covariance)

        self._state_index = self.DeclareDiscreteState(self._initial.to_vector())
        # The three outputs read at every 4 ms step (by the controller, the torque loop and the
        # log) are also held as state groups of their own, written with the filter state, so that
        # they are the state itself (evaluated in C++, no Python callback).
        self._held = list(map(self.DeclareDiscreteState, self._held_values(self._initial)))
        self._last_written = (None, None)
        self.DeclarePeriodicDiscreteUpdateEvent(self._prediction_period, 0.0, self._update)
        self._measured_force = self.DeclareVectorInputPort("measured_force", 1)
        self._position_measurement = self.DeclareVectorInputPort("position_measurement", 3)
        self._measurement_covariance = self.DeclareVectorInputPort("measurement_covariance", 9)
        self._measurement_valid = self.DeclareVectorInputPort("measurement_valid", 1)
        self._measurement_time = self.DeclareVectorInputPort("measurement_time", 1)
        # [z3, z4]: read with the force when the force is a measurement.
        self._tool_state = self.DeclareVectorInputPort("tool_state", 2)
        state_only = {self.xd_ticket()}
        self._environment_state = self.DeclareStateOutputPort("environment_state", self._held[0])
        self._workpiece_position = self.DeclareStateOutputPort("workpiece_position", self._held[1])
        self._estimated_state = self.DeclareVectorOutputPort(
            "estimated_state", n, self._calc_estimated_state, prerequisites_of_calc=state_only)
        self._measurement_counts = self.DeclareVectorOutputPort(
            "measurement_counts", 4, self._calc_measurement_counts, prerequisites_of_calc=state_only)
        self._capture_position_prediction = self.DeclareVectorOutputPort(
            "capture_position_prediction", 3, self._calc_capture_position_prediction,
            prerequisites_of_calc=state_only)
        self._environment_parameters = self.DeclareVectorOutputPort(
            "environment_parameters", 3, self._calc_environment_parameters,
            prerequisites_of_calc=state_only)
        self._innovation = self.DeclareStateOutputPort("innovation_nis", self._held[2])
        self._recent_nis = self.DeclareVectorOutputPort(
            "recent_nis", NIS_HISTORY, lambda context, output: output.SetFromVector(
                FilterState.packed_recent_nis(self._packed(context))),
            prerequisites_of_calc=state_only)
        self._last_fusion_time = self.DeclareVectorOutputPort(
            "last_fusion_time", 1, lambda context, output: output.SetAtIndex(
                0, FilterState.packed_last_fusion_time(self._packed(context))),
            prerequisites_of_calc=state_only)
        self._clock_offset = self.DeclareVectorOutputPort(
            "clock_offset", 1, lambda context, output: output.SetAtIndex(
                0, self._model_clock_offset(self._packed_mean(context))),
            prerequisites_of_calc=state_only)
        self._contact_scale = self.DeclareVectorOutputPort(
            "contact_scale", 1, lambda context, output: output.SetAtIndex(
                0, self._model_contact_scale(self._packed_mean(context))),
            prerequisites_of_calc=state_only)

    def _model_clock_offset(self, mean):
        model = self.model
        return model.clock_offset(mean) if hasattr(model, "clock_offset") else 0.0

    def _model_contact_scale(self, mean):
        model = self.model
        return model.contact_scale(mean) if hasattr(model, "contact_scale") else 1.0

    # Ports.
    def get_measured_force_input_port(self):
        return self._measured_force

    def get_position_measurement_input_port(self):
        return self._position_measurement

    def get_measurement_covariance_input_port(self):
        return self._measurement_covariance

    def get_measurement_valid_input_port(self):
        return self._measurement_valid

    def get_measurement_time_input_port(self):
        return self._measurement_time

    def get_tool_state_input_port(self):
        return self._tool_state

    def get_clock_offset_output_port(self):
        return self._clock_offset

    def get_contact_scale_output_port(self):
        return self._contact_scale

    def get_environment_state_output_port(self):
        return self._environment_state

    def get_workpiece_position_output_port(self):
        return self._workpiece_position

    def get_estimated_state_output_port(self):
        return self._estimated_state

    def get_measurement_counts_output_port(self):
        return self._measurement_counts

    def get_capture_position_prediction_output_port(self):
        return self._capture_position_prediction

    def get_environment_parameters_output_port(self):
        return self._environment_parameters

    def get_innovation_nis_output_port(self):
        return self._innovation

    def get_recent_nis_output_port(self):
        return self._recent_nis

    def get_last_fusion_time_output_port(self):
        return self._last_fusion_time

    # Plain-Python pieces and context accessors.
    @property
    def filter(self) -> DelayedKalmanFilter:
        return self._filter

    @property
    def model(self) -> ExtendedEnvironmentModel:
        return self._filter.model

    def filter_state(self, context) -> FilterState:
        return FilterState.from_vector(self._packed(context), self._filter.num_states,
                                       self._filter.history_steps)

    def estimate(self, context):
        """(mean, covariance) of the held prediction, state ``[x_s, x1, v1, ...]``."""
        state = self.filter_state(context)
        return state.mean.copy(), state.covariance.copy()

    def accepted_measurements(self, context):
        return self.filter_state(context).accepted

    def rejected_measurements(self, context):
        return self.filter_state(context).rejected

    def outside_measurements(self, context):
        return self.filter_state(context).outside

    def set_initial_estimate(self, context, mean, covariance=None):
        """Restarts the filter in ``context`` from a prior (full state ``[x_s, x1, v1, ...]``); the
        covariance defaults to the constructor's prior. Clears the history and the counters (frames
        captured before the next update are then missing)."""
        if covariance is None:
            covariance = self._initial.covariance
        self.set_filter_state(context, self._filter.initial_state(mean, covariance))

    def set_filter_state(self, context, state: FilterState):
        """Puts ``state`` (a FilterState, e.g. one saved with :meth:`filter_state`) in
        ``context``: the packed filter state and the outputs held from it. (Write the state
        through here, not into the packed group alone: the held outputs would go stale.)"""
        context.SetDiscreteState(self._state_index, state.to_vector())
        for group, value in zip(self._held, self._held_values(state)):
            context.SetDiscreteState(group, value)

    def _update(self, context, discrete_state):
        vector = context.get_discrete_state(self._state_index).get_value()
        # The state the last update wrote is usually the one read now: reuse its unpacked form
        # (a cache keyed by the vector's bytes, so a context set any other way is unpacked).
        key = vector.tobytes()
        cached_key, cached_state = self._last_written
        state = cached_state if key == cached_key else FilterState.from_vector(
            vector, self._filter.num_states, self._filter.history_steps)
        step = int(round(context.get_time() / self._prediction_period))
        measurement = None
        stamp = float(self._measurement_time.Eval(context)[0])
        # A new frame: one whose capture time (NaN: none yet) or validity differs from the last
        # one read.
        if stamp == stamp and (stamp != state.last_time or not state.last_valid):
            valid = bool(self._measurement_valid.Eval(context)[0] >= 0.5)
            if stamp != state.last_time or valid:
                measurement = Measurement(self._position_measurement.Eval(context),
                                          self._measurement_covariance.Eval(context), valid,
                                          stamp)
        force = float(self._measured_force.Eval(context)[0])
        tool_state = self._tool_state.Eval(context) if self._filter.measures_force else None
        state, _ = self._filter.step(state, force, measurement, step, tool_state)
        written = state.to_vector()
        discrete_state.set_value(self._state_index, written)
        # The last innovation's NIS changes only with a measurement (the update starts from the
        # current state, so a group not written keeps its value).
        held = self._held_values(state)
        for group, value in zip(self._held if measurement is not None else self._held[:2],
                                held):
            discrete_state.set_value(group, value)
        self._last_written = (written.tobytes(), state)
        return EventStatus.Succeeded()

    def _held_values(self, state: FilterState):
        """The values of the held outputs for a filter state: environment_state [z1, z2] and
        workpiece_position of the prediction, and the last innovation's NIS."""
        mean = state.mean
        return mean[3:5], self.model.workpiece_position(mean), [state.nis]

    def _packed(self, context):
        return context.get_discrete_state(self._state_index).get_value()

    def _packed_mean(self, context, index=-1):
        return FilterState.packed_mean(self._packed(context), self._filter.num_states,
                                       self._filter.history_steps, index)

    def _calc_estimated_state(self, context, output: BasicVector):
        output.SetFromVector(self._packed_mean(context))

    def _calc_measurement_counts(self, context, output: BasicVector):
        output.SetFromVector(FilterState.packed_counts(self._packed(context)))

    def _calc_environment_parameters(self, context, output: BasicVector):
        output.SetFromVector(self.model.environment_parameters(self._packed_mean(context)))

    def _calc_capture_position_prediction(self, context, output: BasicVector):
        # The estimate measurement_delay before the next instant: that of the expected capture.
        filter = self._filter
        index = filter.history_steps - filter.delay_steps
        output.SetFromVector(self.model.workpiece_position(self._packed_mean(context, index)))
