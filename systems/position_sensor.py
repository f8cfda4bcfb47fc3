"""A camera stand-in: the workpiece centre sampled with Gaussian noise, for diagrams without rendering."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem


class SampledPositionSensor(LeafSystem):
    """Measures the workpiece centre ``nominal_position + contact_normal * z1`` every ``period``,
    with zero-mean Gaussian noise of per-axis standard deviations ``noise_std`` (world frame, m), and
    reports the covariance of that noise: the same ports as the vision pipeline's tracker.

    .. pydrake_system::

        name: SampledPositionSensor
        input_ports:
        - environment_state
        output_ports:
        - position_measurement
        - measurement_covariance
        - measurement_valid

    A periodic discrete update at t_k samples the position and holds it; an observer updating at the
    same instants reads it at t_(k+1), one period after capture (Drake's simultaneous updates read
    pre-instant values), which is the camera's ``measurement_delay`` of one period. The noise of
    sample k comes from a generator seeded by (seed, k). Before the first sample the output is
    marked invalid. With ``offset`` the samples are taken at ``offset + k * period``; with a
    ``latency`` each is shown only that long after it is taken (as a tracker's result is), so a
    reader at the multiples of the period sees it one period later than the capture if
    ``offset + latency`` reaches past the next multiple: a longer capture-to-reader delay.
    """

    def __init__(self, nominal_position, contact_normal=(0.0, 0.0, -1.0), period=0.04,
                 noise_std=(0.0005, 0.0005, 0.0002), seed=0, offset=0.0, latency=0.0):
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
        self.seed = int(seed)
        if not (np.isfinite(offset) and 0.0 <= offset < self.period):
            raise ValueError(f"offset must be in [0, period), got {offset}")
        if not (np.isfinite(latency) and 0.0 <= latency < self.period):
            raise ValueError(f"latency must be in [0, period), got {latency}")
        self.offset, self.latency = float(offset), float(latency)
        self._environment_state = self.DeclareVectorInputPort("environment_state", 2)
        # [position (3), valid (1)]: what the outputs show; with a latency, also the sample taken
        # at the last capture and not yet shown.
        self._sample = self.DeclareDiscreteState(np.zeros(4))
        if self.latency == 0.0:
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.offset, self._update)
        else:
            self._pending = self.DeclareDiscreteState(np.zeros(4))
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.offset, self._capture)
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.offset + self.latency,
                                                    self._release)
        ticket = {self.xd_ticket()}
        self._position = self.DeclareVectorOutputPort(
            "position_measurement", 3,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._sample).value()[:3]),
            prerequisites_of_calc=ticket)
        covariance = np.diag(self.noise_std**2).ravel()
        self._covariance = self.DeclareVectorOutputPort(
            "measurement_covariance", 9, lambda context, output: output.SetFromVector(covariance),
            prerequisites_of_calc={self.nothing_ticket()})
        self._valid = self.DeclareVectorOutputPort(
            "measurement_valid", 1,
            lambda context, output: output.SetAtIndex(
                0, context.get_discrete_state(self._sample).value()[3]),
            prerequisites_of_calc=ticket)

    def get_environment_state_input_port(self):
        return self._environment_state

    def get_position_measurement_output_port(self):
        return self._position

    def get_measurement_covariance_output_port(self):
        return self._covariance

    def get_measurement_valid_output_port(self):
        return self._valid

    def _measure(self, context):
        z1 = self._environment_state.Eval(context)[0]
        index = int(round((context.get_time() - self.offset) / self.period))
        noise = self.noise_std * np.random.default_rng([self.seed, index]).standard_normal(3)
        return np.append(self.nominal_position + self.contact_normal * z1 + noise, 1.0)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._sample).SetFromVector(self._measure(context))

    def _capture(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._pending).SetFromVector(self._measure(context))

    def _release(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._sample).SetFromVector(
            context.get_discrete_state(self._pending).get_value())
