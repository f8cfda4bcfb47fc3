"""A sampled force sensor: the contact force plus Gaussian noise, sampled and held; and its tare."""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import PassThrough, ZeroOrderHold

from active_damping.systems.parameters import require_non_negative


def _sampling_period(period):
    if not np.isfinite(period) or period <= 0:
        raise ValueError(f"period must be positive, got {period}")
    return float(period)


class ForceSensor(LeafSystem):
    """Samples ``contact_force`` every ``period`` and holds it (zero-order hold), adding zero-mean
    Gaussian noise of standard deviation ``noise`` (N). The noise of sample k comes from a generator
    seeded by (seed, k), so a run is repeatable and independent of how often the output is read.
    A miscalibrated sensor reads ``(1 + scale_error) f + bias + drift t`` (N, N/s) before the noise.

    .. pydrake_system::

        name: ForceSensor
        input_ports:
        - contact_force
        output_ports:
        - measured_force
        - force_sample

    ``measured_force`` is the held sample, for continuous-time consumers (and plots); a consumer
    with discrete updates at the sampling instants would read there, at t_k, the sample of t_(k-1)
    (Drake's simultaneous updates see pre-instant values). ``force_sample`` is for such consumers:
    the contact force plus the noise of the current sample, so that read at t_k it is the sample
    taken at t_k (the sensor and the consumer on the same clock, no extra delay).
    """

    def __init__(self, period=0.004, noise=0.0, seed=0, bias=0.0, drift=0.0, scale_error=0.0):
        super().__init__()
        period = _sampling_period(period)
        if not np.isfinite(noise) or noise < 0:
            raise ValueError(f"noise must be non-negative, got {noise}")
        self.period = float(period)
        self.noise = float(noise)
        self.seed = int(seed)
        for name, value in (("bias", bias), ("drift", drift), ("scale_error", scale_error)):
            if not np.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        self.bias, self.drift, self.scale_error = float(bias), float(drift), float(scale_error)
        self._contact_force = self.DeclareVectorInputPort("contact_force", 1)
        self._sample = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self._measured_force = self.DeclareStateOutputPort("measured_force", self._sample)
        self._force_sample = self.DeclareVectorOutputPort(
            "force_sample", 1, self._calc_force_sample,
            prerequisites_of_calc={self._contact_force.ticket(), self.time_ticket()})

    def get_contact_force_input_port(self):
        return self._contact_force

    def get_measured_force_output_port(self):
        return self._measured_force

    def get_force_sample_output_port(self):
        return self._force_sample

    def _noise(self, index):
        if self.noise == 0:
            return 0.0
        return self.noise * np.random.default_rng([self.seed, index]).standard_normal()

    def _sample_index(self, time):
        # The sample whose instant is at or before ``time`` (robust to rounding at the instants).
        return int(np.floor(time / self.period + 1e-9))

    def reading(self, force, time):
        """What the sensor reads at ``time`` for the contact force ``force``."""
        value = force
        if self.scale_error or self.bias or self.drift:
            value = (1.0 + self.scale_error) * force + self.bias + self.drift * time
        return value + self._noise(self._sample_index(time))

    def _calc_force_sample(self, context, output):
        output.SetAtIndex(0, self.reading(self._contact_force.Eval(context)[0], context.get_time()))

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector().SetAtIndex(
            0, self.reading(self._contact_force.Eval(context)[0], context.get_time()))


class IdealForceSensor(Diagram):
    """:class:`ForceSensor` without noise or miscalibration, from Drake's C++ primitives: a
    zero-order hold sampling ``contact_force`` every ``period`` (``measured_force``) and the force
    itself (``force_sample``, read at the sampling instants: the sample taken then). The same
    ports and values as ``ForceSensor(period)``, with no Python in the loop.

    .. pydrake_system::

        name: IdealForceSensor
        input_ports:
        - contact_force
        output_ports:
        - measured_force
        - force_sample
    """

    def __init__(self, period=0.004):
        super().__init__()
        self.period = _sampling_period(period)
        builder = DiagramBuilder()
        hold = builder.AddNamedSystem("hold", ZeroOrderHold(self.period, 1))
        sample = builder.AddNamedSystem("sample", PassThrough(1))
        builder.ExportInput(hold.get_input_port(), "contact_force")
        builder.ConnectInput("contact_force", sample.get_input_port())
        builder.ExportOutput(hold.get_output_port(), "measured_force")
        builder.ExportOutput(sample.get_output_port(), "force_sample")
        builder.BuildInto(self)

    def get_contact_force_input_port(self):
        return self.GetInputPort("contact_force")

    def get_measured_force_output_port(self):
        return self.GetOutputPort("measured_force")

    def get_force_sample_output_port(self):
        return self.GetOutputPort("force_sample")


def force_sensor_system(period=0.004, noise=0.0, seed=0, bias=0.0, drift=0.0, scale_error=0.0):
    """The force sensor for these parameters: :class:`IdealForceSensor` (C++) when it adds
    nothing to the force, :class:`ForceSensor` otherwise."""
    if _ideal(noise, bias, drift, scale_error):
        return IdealForceSensor(period)
    return ForceSensor(period, noise, seed, bias, drift, scale_error)


def _ideal(noise, bias, drift, scale_error):
    return noise == 0 and bias == 0 and drift == 0 and scale_error == 0


def add_force_sensor(builder, contact_force, period=0.004, noise=0.0, seed=0, bias=0.0,
                     drift=0.0, scale_error=0.0, name="force_sensor"):
    """Adds the force sensor for these parameters to ``builder``, reading the output port
    ``contact_force``; returns its (measured_force, force_sample) output ports. Without noise or
    miscalibration it is :class:`IdealForceSensor`'s zero-order hold alone, and the sample of
    the instant is the contact force itself; otherwise a :class:`ForceSensor`."""
    if _ideal(noise, bias, drift, scale_error):
        hold = builder.AddNamedSystem(name, ZeroOrderHold(_sampling_period(period), 1))
        builder.Connect(contact_force, hold.get_input_port())
        return hold.get_output_port(), contact_force
    sensor = builder.AddNamedSystem(name, ForceSensor(period, noise, seed, bias, drift,
                                                      scale_error))
    builder.Connect(contact_force, sensor.get_contact_force_input_port())
    return sensor.GetOutputPort("measured_force"), sensor.GetOutputPort("force_sample")


@dataclass
class ForceTareParameters:
    """Taring the force sensor in free space (an option beyond the paper; a scenario's
    ``sensing.force_tare``): with ``enabled``, the samples from ``start`` (s) to the damping law's
    start (the tool hovers clear of the workpiece until then) estimate the sensor's offset, and
    with ``drift`` also its rate; the estimate is subtracted from every reading."""

    enabled: bool = False
    drift: bool = False
    # The simulated sensor reads the contact force alone (no tool inertia), so every free-space
    # sample from the start is the offset; on a real arm, start once the arm is still.
    start: float = 0.0

    def validate(self):
        require_non_negative("start", self.start)
        return self


class ForceTare(LeafSystem):
    """Tares a force sensor in free space: while the tool cannot touch anything (from ``start``
    to ``end``, s), the sensor's reading is its offset, so the samples of that window estimate
    it (their mean, or with ``drift`` a straight line through them: the offset and its rate);
    the estimate is subtracted from the readings then and after (extrapolated with the rate).

    .. pydrake_system::

        name: ForceTare
        input_ports:
        - force_sample
        - measured_force
        output_ports:
        - force_sample
        - measured_force
        - force_offset

    A periodic update every ``period`` (the sensor's) adds the ``force_sample`` of its instant
    to the window's sums [n, sum t, sum f, sum t^2, sum t f] while ``start <= t < end``. The
    outputs are the inputs less the offset estimated from the samples so far: at the current
    time for ``force_sample``, at the held sample's instant for ``measured_force``;
    ``force_offset`` is the estimate at the current time (N; 0 before the first sample). A sensor
    that reads exactly 0 in the window is passed on unchanged, bit for bit.
    """

    def __init__(self, period=0.004, start=0.0, end=2.0, drift=False):
        super().__init__()
        self.period = _sampling_period(period)
        if not (np.isfinite(start) and np.isfinite(end) and 0.0 <= start < end):
            raise ValueError(f"the window must satisfy 0 <= start < end, got [{start}, {end}]")
        self.start, self.end, self.drift = float(start), float(end), bool(drift)
        self._sample_in = self.DeclareVectorInputPort("force_sample", 1)
        self._held_in = self.DeclareVectorInputPort("measured_force", 1)
        self._sums = self.DeclareDiscreteState(np.zeros(5))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._add)
        state = {self.xd_ticket(), self.time_ticket()}
        self._sample_out = self.DeclareVectorOutputPort(
            "force_sample", 1, lambda context, output: output.SetAtIndex(
                0, self._sample_in.Eval(context)[0] - self.offset(context, context.get_time())),
            prerequisites_of_calc=state | {self._sample_in.ticket()})
        self._held_out = self.DeclareVectorOutputPort(
            "measured_force", 1, lambda context, output: output.SetAtIndex(
                0, self._held_in.Eval(context)[0] - self.offset(context, self._held_time(context))),
            prerequisites_of_calc=state | {self._held_in.ticket()})
        self._offset_out = self.DeclareVectorOutputPort(
            "force_offset", 1, lambda context, output: output.SetAtIndex(
                0, self.offset(context, context.get_time())),
            prerequisites_of_calc=state)

    def get_force_sample_input_port(self):
        return self._sample_in

    def get_measured_force_input_port(self):
        return self._held_in

    def get_force_sample_output_port(self):
        return self._sample_out

    def get_measured_force_output_port(self):
        return self._held_out

    def get_force_offset_output_port(self):
        return self._offset_out

    def _held_time(self, context):
        return np.floor(context.get_time() / self.period + 1e-9) * self.period

    def estimate(self, sums):
        """(offset at t = 0, rate) from the window's sums: the mean and no rate, or with
        ``drift`` the least-squares line (the mean while the samples cannot fix a slope)."""
        n, s_t, s_f, s_tt, s_tf = sums
        if n == 0:
            return 0.0, 0.0
        if self.drift and n >= 2:
            spread = n * s_tt - s_t * s_t
            if spread > 1e-12 * max(1.0, n * s_tt):
                rate = (n * s_tf - s_t * s_f) / spread
                return (s_f - rate * s_t) / n, rate
        return s_f / n, 0.0

    def offset(self, context, time):
        intercept, rate = self.estimate(context.get_discrete_state(self._sums).get_value())
        return intercept + rate * time

    def _add(self, context, discrete_state):
        t = context.get_time()
        if not (self.start - 1e-9 <= t < self.end - 1e-9):
            return
        f = float(self._sample_in.Eval(context)[0])
        sums = context.get_discrete_state(self._sums).get_value()
        discrete_state.get_mutable_vector(self._sums).SetFromVector(
            sums + np.array([1.0, t, f, t * t, t * f]))
