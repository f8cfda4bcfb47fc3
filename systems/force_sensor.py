"""A sampled force sensor: the contact force plus Gaussian noise, sampled and held."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class ForceSensor(LeafSystem):
    """Samples ``contact_force`` every ``period`` and holds it (zero-order hold), adding zero-mean
    Gaussian noise of standard deviation ``noise`` (N). The noise of sample k comes from a generator
    seeded by (seed, k), so a run is repeatable and independent of how often the output is read.

    .. pydrake_system::

        name: ForceSensor
        input_ports:
        - contact_force
        output_ports:
        - measured_force

    Consumers with discrete updates at the sampling instants read, at t_k, the sample taken at
    t_(k-1) (Drake's simultaneous updates see pre-instant values): one period of delay, as a real
    sampled sensor feeding a controller on the same clock.
    """

    def __init__(self, period=0.004, noise=0.0, seed=0):
        super().__init__()
        if not np.isfinite(period) or period <= 0:
            raise ValueError(f"period must be positive, got {period}")
        if not np.isfinite(noise) or noise < 0:
            raise ValueError(f"noise must be non-negative, got {noise}")
        self.period = float(period)
        self.noise = float(noise)
        self.seed = int(seed)
        self._contact_force = self.DeclareVectorInputPort("contact_force", 1)
        self._sample = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self._measured_force = self.DeclareStateOutputPort("measured_force", self._sample)

    def get_contact_force_input_port(self):
        return self._contact_force

    def get_measured_force_output_port(self):
        return self._measured_force

    def _update(self, context, discrete_state):
        value = self._contact_force.Eval(context)[0]
        if self.noise > 0:
            index = int(round(context.get_time() / self.period))
            value += self.noise * np.random.default_rng([self.seed, index]).standard_normal()
        discrete_state.get_mutable_vector().SetAtIndex(0, value)
