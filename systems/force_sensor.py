"""A sampled force sensor: the contact force plus Gaussian noise, sampled and held."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import PassThrough, ZeroOrderHold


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
    if noise == 0 and bias == 0 and drift == 0 and scale_error == 0:
        return IdealForceSensor(period)
    return ForceSensor(period, noise, seed, bias, drift, scale_error)
