"""A camera stand-in: the workpiece centre sampled with Gaussian noise, for diagrams without rendering.

:class:`SampledPositionSensor` shows each sample from its capture on; :class:`DelayedPositionSensor`
adds a latency from Drake's C++ primitives (a discrete-time delay on the observer's clock), and
:func:`position_sensor_system` picks the one a latency needs.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import Demultiplexer, DiscreteTimeDelay, Multiplexer

from active_damping.systems.parameters import ParameterError
from active_damping.systems.parts import PartDiagram, Ports, named

# What the position and validity outputs show before the first sample.
_NOTHING = np.zeros(4)
_NO_ERROR = np.zeros(3)


class SampledPositionSensor(LeafSystem):
    """Measures the workpiece centre ``nominal_position + contact_normal * z1`` (or, where the
    ``box_position`` input is connected, the centre it gives) every ``period``,
    with zero-mean Gaussian noise of per-axis standard deviations ``noise_std`` (world frame, m), and
    reports the covariance of that noise and the capture time: the same ports as the vision
    pipeline's tracker. With ``noise_correlation`` rho the noise is a first-order autoregression
    from frame to frame, e_k = rho e_(k-1) + sqrt(1 - rho^2) noise_std w_k (stationary: every
    frame's standard deviation is ``noise_std``, the first frame's drawn as such), the
    frame-to-frame correlation of a tracker's error; 0 (the default) gives white noise. With
    ``axis_correlation`` [r_xy, r_xz, r_yz] the three axes' noises are correlated with these
    coefficients (a tracker's pose error along the line of sight moves all three at once) and the
    reported covariance is the full one; zeros (the default) give independent axes. With
    ``frame_errors`` (a mapping from the frame index k to a world-frame error, m) the sensor replays
    a recorded error instead of drawing one: frame k is the true centre plus ``frame_errors[k]``
    (nothing for a frame the mapping lacks), the reported covariance still that of ``noise_std``
    and ``axis_correlation``. With ``in_contact`` (a :class:`NoisePhase`) the frames captured
    while the ``contact_force`` input is positive draw the noise of that phase instead (a
    tracker's error with the tool in view: larger, slower, with a mean), the autoregression
    going on from the last frame's error; the reported covariance stays that of ``noise_std``
    and ``axis_correlation``, as a tracker's does.

    .. pydrake_system::

        name: SampledPositionSensor
        input_ports:
        - environment_state
        - box_position
        - contact_force
        output_ports:
        - position_measurement
        - measurement_covariance
        - measurement_valid
        - measurement_time

    A periodic discrete update at ``offset + k * period`` samples the position and holds it, with
    ``measurement_time`` that instant; a reader with discrete updates on the same clock reads it at
    its next update after the capture (Drake's simultaneous updates read pre-instant values): an
    observer that updates every ``step`` a step after it, one that updates every ``period`` a
    period after it. The noise w_k of sample k comes from a generator seeded by (seed, k). Before the
    first sample the outputs say invalid, captured at NaN.
    """

    def __init__(self, nominal_position, contact_normal=(0.0, 0.0, -1.0), period=0.04,
                 noise_std=(0.0005, 0.0005, 0.0002), seed=0, offset=0.0, noise_correlation=0.0,
                 axis_correlation=(0.0, 0.0, 0.0), frame_errors=None, in_contact=None):
        super().__init__()
        self.nominal_position = np.asarray(nominal_position, dtype=float).ravel()
        if self.nominal_position.size != 3 or not np.all(np.isfinite(self.nominal_position)):
            raise ValueError(f"nominal_position must be a finite 3-vector, got {nominal_position}")
        normal = np.asarray(contact_normal, dtype=float).ravel()
        if normal.size != 3 or not np.isclose(np.linalg.norm(normal), 1.0):
            raise ValueError(f"contact_normal must be a unit 3-vector, got {contact_normal}")
        self.contact_normal = normal
        if not np.isfinite(period) or period <= 0:
            raise ValueError(f"period must be positive, got {period}")
        self.period = float(period)
        noise_std = np.broadcast_to(np.asarray(noise_std, dtype=float), (3,)).copy()
        if not np.all(np.isfinite(noise_std)) or np.any(noise_std <= 0):
            raise ValueError(f"noise_std must be positive, got {noise_std.tolist()}")
        self.noise_std = noise_std
        self.noise_factor = noise_factor(noise_std, axis_correlation)
        self.frame_errors = None
        if frame_errors is not None:
            self.frame_errors = {int(k): np.asarray(e, dtype=float).reshape(3)
                                 for k, e in frame_errors.items()}
            if not all(np.all(np.isfinite(e)) for e in self.frame_errors.values()):
                raise ValueError("frame_errors must be finite")
        if not (np.isfinite(noise_correlation) and 0.0 <= noise_correlation < 1.0):
            raise ValueError(f"noise_correlation must be in [0, 1), got {noise_correlation}")
        self.noise_correlation = float(noise_correlation)
        self.seed = int(seed)
        if not (np.isfinite(offset) and 0.0 <= offset < self.period):
            raise ValueError(f"offset must be in [0, period), got {offset}")
        self.offset = float(offset)
        self._environment_state = self.DeclareVectorInputPort("environment_state", 2)
        # Optional: the box centre's world position itself, where the box does not move along
        # the normal alone (a multibody plant's box on a tilted or tilting mount).
        self._box_position = self.DeclareVectorInputPort("box_position", 3)
        # Optional: the true contact force, for a noise of its own in contact (in_contact).
        self._contact_force = self.DeclareVectorInputPort("contact_force", 1)
        self.in_contact = in_contact
        self._contact_factor = None
        if in_contact is not None:
            factor = noise_factor(in_contact.noise_std, in_contact.axis_correlation)
            self._contact_factor = (np.diag(in_contact.noise_std) if factor is None else factor)
        # What the outputs show: [position (3), valid (1)], and the capture time.
        self._sample = self.DeclareDiscreteState(_NOTHING)
        self._time = self.DeclareDiscreteState(np.array([np.nan]))
        # The last frame's noise (NaN before the first), for a correlated noise.
        self._noise = self.DeclareDiscreteState(np.full(3, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.offset, self._update)
        ticket = {self.xd_ticket()}
        self._position = self.DeclareVectorOutputPort(
            "position_measurement", 3,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._sample).value()[:3]),
            prerequisites_of_calc=ticket)
        covariance = (np.diag(self.noise_std**2) if self.noise_factor is None
                      else self.noise_factor @ self.noise_factor.T).ravel()
        self._covariance = self.DeclareVectorOutputPort(
            "measurement_covariance", 9, lambda context, output: output.SetFromVector(covariance),
            prerequisites_of_calc={self.nothing_ticket()})
        self._valid = self.DeclareVectorOutputPort(
            "measurement_valid", 1,
            lambda context, output: output.SetAtIndex(
                0, context.get_discrete_state(self._sample).value()[3]),
            prerequisites_of_calc=ticket)
        self._measurement_time = self.DeclareStateOutputPort("measurement_time", self._time)

    def get_environment_state_input_port(self):
        return self._environment_state

    def get_position_measurement_output_port(self):
        return self._position

    def get_measurement_covariance_output_port(self):
        return self._covariance

    def get_measurement_valid_output_port(self):
        return self._valid

    def get_measurement_time_output_port(self):
        return self._measurement_time

    def _update(self, context, discrete_state):
        if self._box_position.HasValue(context):
            centre = self._box_position.Eval(context)
        else:
            centre = (self.nominal_position
                      + self.contact_normal * self._environment_state.Eval(context)[0])
        time = context.get_time()
        index = int(round((time - self.offset) / self.period))
        noise = self._frame_noise(context, discrete_state, index)
        discrete_state.get_mutable_vector(self._sample).SetFromVector(
            np.append(centre + noise, 1.0))
        discrete_state.get_mutable_vector(self._time).SetAtIndex(0, time)

    def _frame_noise(self, context, discrete_state, index):
        """Frame ``index``'s error: the replayed one, or a draw (correlated with the last frame's
        with ``noise_correlation``, whose state it updates)."""
        if self.frame_errors is not None:
            return self.frame_errors.get(index, _NO_ERROR)
        draw = np.random.default_rng([self.seed, index]).standard_normal(3)
        if self._contact_factor is not None and self._contact_force.HasValue(context) and \
                self._contact_force.Eval(context)[0] > 0.0:
            # In contact: the phase's own noise, about its mean (the AR state holds the part
            # about the mean).
            phase = self.in_contact
            noise = self._contact_factor @ draw
            rho = phase.noise_correlation
            last = context.get_discrete_state(self._noise).value()
            if rho > 0.0 and np.all(np.isfinite(last)):
                noise = rho * last + np.sqrt(1.0 - rho * rho) * noise
            discrete_state.get_mutable_vector(self._noise).SetFromVector(noise)
            return noise + phase.mean
        noise = self.noise_std * draw if self.noise_factor is None else self.noise_factor @ draw
        rho = self.noise_correlation
        if rho > 0.0 or self._contact_factor is not None:
            last = context.get_discrete_state(self._noise).value()
            if rho > 0.0 and np.all(np.isfinite(last)):
                noise = rho * last + np.sqrt(1.0 - rho * rho) * noise
            discrete_state.get_mutable_vector(self._noise).SetFromVector(noise)
        return noise


class NoisePhase:
    """The noise of one phase of a run (:class:`SampledPositionSensor`'s ``in_contact``):
    per-axis standard deviations ``noise_std`` (m), the frame-to-frame ``noise_correlation``,
    the ``axis_correlation`` [r_xy, r_xz, r_yz] and a ``mean`` (m, world frame)."""

    def __init__(self, noise_std, noise_correlation=0.0, axis_correlation=(0.0, 0.0, 0.0),
                 mean=(0.0, 0.0, 0.0)):
        self.noise_std = np.broadcast_to(np.asarray(noise_std, dtype=float), (3,)).copy()
        if not np.all(np.isfinite(self.noise_std)) or np.any(self.noise_std <= 0):
            raise ValueError(f"noise_std must be positive, got {self.noise_std.tolist()}")
        if not (np.isfinite(noise_correlation) and 0.0 <= noise_correlation < 1.0):
            raise ValueError(f"noise_correlation must be in [0, 1), got {noise_correlation}")
        self.noise_correlation = float(noise_correlation)
        self.axis_correlation = tuple(float(value) for value in axis_correlation)
        self.mean = np.asarray(mean, dtype=float).reshape(3)
        if not np.all(np.isfinite(self.mean)):
            raise ValueError(f"mean must be finite, got {self.mean.tolist()}")


def noise_factor(noise_std, axis_correlation):
    """The Cholesky factor L (L L^T the covariance) of noise with per-axis ``noise_std`` and the
    correlations ``axis_correlation`` [r_xy, r_xz, r_yz]; None for independent axes."""
    r_xy, r_xz, r_yz = (float(value) for value in axis_correlation)
    if r_xy == r_xz == r_yz == 0.0:
        return None
    correlation = np.array([[1.0, r_xy, r_xz], [r_xy, 1.0, r_yz], [r_xz, r_yz, 1.0]])
    try:
        return np.diag(noise_std) @ np.linalg.cholesky(correlation)
    except np.linalg.LinAlgError:
        raise ParameterError("axis_correlation", (
            f"{list(axis_correlation)} is not a correlation of three axes (its matrix must be "
            f"positive definite)")) from None


class DelayedPositionSensor(PartDiagram):
    """:class:`SampledPositionSensor` seen ``latency`` seconds after each capture by a reader that
    updates every ``step`` (an observer on the force sensor's clock): the sample, its validity and
    its capture time pass through a :class:`pydrake.systems.primitives.DiscreteTimeDelay` on that
    clock, in C++. The reader's first update at or after ``capture + latency`` (latency at least
    two steps) reads sample k; the same ports as the sensor. (The delay starts full of zeros: until
    the first sample comes through, the outputs say invalid, captured at 0 and then at NaN.)
    :meth:`add_to` adds its systems to a builder.

    .. pydrake_system::

        name: DelayedPositionSensor
        input_ports:
        - environment_state
        - box_position
        - contact_force
        output_ports:
        - position_measurement
        - measurement_covariance
        - measurement_valid
        - measurement_time
    """

    def __init__(self, nominal_position, contact_normal=(0.0, 0.0, -1.0), period=0.04,
                 noise_std=(0.0005, 0.0005, 0.0002), seed=0, offset=0.0, latency=0.04,
                 step=0.004, noise_correlation=0.0, axis_correlation=(0.0, 0.0, 0.0),
                 frame_errors=None, in_contact=None):
        super().__init__(nominal_position, contact_normal, period, noise_std, seed, offset,
                         latency, step, noise_correlation, axis_correlation, frame_errors,
                         in_contact)
        self.sensor = self.ports.systems["sampler"]
        self.latency = delay_steps(latency, step) * step

    @staticmethod
    def add_to(builder, nominal_position, contact_normal=(0.0, 0.0, -1.0), period=0.04,
               noise_std=(0.0005, 0.0005, 0.0002), seed=0, offset=0.0, latency=0.04, step=0.004,
               noise_correlation=0.0, axis_correlation=(0.0, 0.0, 0.0), frame_errors=None,
               in_contact=None, prefix=""):
        steps = delay_steps(latency, step)
        if steps < 2:
            raise ValueError(f"latency must be at least two steps ({2 * step:g} s), got {latency}")
        sensor = builder.AddNamedSystem(named(prefix, "sampler"), SampledPositionSensor(
            nominal_position, contact_normal, period, noise_std, seed, offset,
            noise_correlation, axis_correlation, frame_errors, in_contact))
        pack = builder.AddNamedSystem(named(prefix, "pack"), Multiplexer([3, 1, 1]))
        # A reader one step after an update of the delay sees the sample the delay took then;
        # the sampler's sample reaches the delay one step after the capture.
        delay = builder.AddNamedSystem(named(prefix, "delay"), DiscreteTimeDelay(step, steps - 2, 5))
        unpack = builder.AddNamedSystem(named(prefix, "unpack"), Demultiplexer([3, 1, 1]))
        names = ("position_measurement", "measurement_valid", "measurement_time")
        for index, name in enumerate(names):
            builder.Connect(sensor.GetOutputPort(name), pack.get_input_port(index))
        builder.Connect(pack.get_output_port(), delay.get_input_port())
        builder.Connect(delay.get_output_port(), unpack.get_input_port())
        outputs = {"measurement_covariance": sensor.GetOutputPort("measurement_covariance")}
        for index, name in enumerate(names):
            outputs[name] = unpack.get_output_port(index)
        return Ports({"environment_state": [sensor.GetInputPort("environment_state")],
                      "box_position": [sensor.GetInputPort("box_position")],
                      "contact_force": [sensor.GetInputPort("contact_force")]},
                     outputs, {"sampler": sensor})

    def get_environment_state_input_port(self):
        return self.GetInputPort("environment_state")

    def get_position_measurement_output_port(self):
        return self.GetOutputPort("position_measurement")

    def get_measurement_covariance_output_port(self):
        return self.GetOutputPort("measurement_covariance")

    def get_measurement_valid_output_port(self):
        return self.GetOutputPort("measurement_valid")

    def get_measurement_time_output_port(self):
        return self.GetOutputPort("measurement_time")


def delay_steps(latency, step):
    """The latency in whole steps of a reader's clock (rounded up: the reader's first update at or
    after it)."""
    if not (np.isfinite(latency) and latency >= 0.0):
        raise ValueError(f"latency must be non-negative, got {latency}")
    return int(math.ceil(latency / step - 1e-9))


def position_sensor_system(nominal_position, contact_normal=(0.0, 0.0, -1.0), period=0.04,
                           noise_std=(0.0005, 0.0005, 0.0002), seed=0, latency=0.04, step=0.004,
                           noise_correlation=0.0, axis_correlation=(0.0, 0.0, 0.0),
                           frame_errors=None, in_contact=None):
    """The synthetic position measurement that a reader updating every ``step`` sees ``latency``
    after each capture: :class:`SampledPositionSensor` for one step, :class:`DelayedPositionSensor`
    for more."""
    if delay_steps(latency, step) <= 1:
        return SampledPositionSensor(nominal_position, contact_normal, period, noise_std, seed,
                                     noise_correlation=noise_correlation,
                                     axis_correlation=axis_correlation, frame_errors=frame_errors,
                                     in_contact=in_contact)
    return DelayedPositionSensor(nominal_position, contact_normal, period, noise_std, seed,
                                 latency=latency, step=step, noise_correlation=noise_correlation,
                                 axis_correlation=axis_correlation, frame_errors=frame_errors,
                                 in_contact=in_contact)


def add_position_sensor(builder, nominal_position, contact_normal=(0.0, 0.0, -1.0), period=0.04,
                        noise_std=(0.0005, 0.0005, 0.0002), seed=0, latency=0.04, step=0.004,
                        noise_correlation=0.0, axis_correlation=(0.0, 0.0, 0.0),
                        frame_errors=None, in_contact=None, name="position_sensor") -> Ports:
    """What :func:`position_sensor_system` would make, added to ``builder`` itself (the delayed
    sensor's systems with no Diagram of their own); returns its ports."""
    if delay_steps(latency, step) <= 1:
        sensor = builder.AddNamedSystem(name, SampledPositionSensor(
            nominal_position, contact_normal, period, noise_std, seed,
            noise_correlation=noise_correlation, axis_correlation=axis_correlation,
            frame_errors=frame_errors, in_contact=in_contact))
        return Ports({"environment_state": [sensor.GetInputPort("environment_state")],
                      "box_position": [sensor.GetInputPort("box_position")],
                      "contact_force": [sensor.GetInputPort("contact_force")]},
                     {port: sensor.GetOutputPort(port) for port in (
                         "position_measurement", "measurement_covariance", "measurement_valid",
                         "measurement_time")}, {"sampler": sensor})
    return DelayedPositionSensor.add_to(
        builder, nominal_position, contact_normal, period, noise_std, seed, latency=latency,
        step=step, noise_correlation=noise_correlation, axis_correlation=axis_correlation,
        frame_errors=frame_errors, in_contact=in_contact, prefix=name)
