"""The observer's parameters as one dataclass (a scenario's ``sensing.observer`` block and the
arguments of :class:`~active_damping.systems.estimation.observer.MultiRateKalmanObserver` of the
same names), with their defaults and checks."""

from dataclasses import dataclass, field
from functools import partial
from typing import Optional

import numpy as np

from active_damping.systems.parameters import (ParameterError, require_length, require_non_negative,
                                               require_positive)


@dataclass
class ObserverParameters:
    """The observer's sampling, noise model, prior and gate, with their defaults (the arguments of
    :class:`MultiRateKalmanObserver` of the same names; a scenario's ``sensing.observer`` block).
    Periods and the delay in s, densities in N^2 s (force) and m^2/s (drift), the velocity noise
    in N^2 s^3/m^2, prior standard deviations in m and m/s."""

    prediction_period: float = 0.004
    # The expected latency of a camera frame (s): when frames are expected (the tracker's search
    # prior is the estimate at t - measurement_delay) and the default history. Each frame is
    # fused at its own capture time, whatever its true latency.
    measurement_delay: float = 0.04
    # How old a frame's capture time may be and still be fused (s); older frames are counted and
    # dropped. None: measurement_delay + DEFAULT_LATENESS.
    history: Optional[float] = None
    force_noise_density: float = 0.03
    velocity_noise_density: float = 0.0
    position_random_walk_density: float = 1.0e-8
    initial_position_std: float = 0.01
    initial_displacement_std: float = 0.03
    initial_velocity_std: float = 0.3
    # Chi-square(3) gate on the normalised innovation; None: no gating.
    gate_probability: Optional[float] = 0.999
    # After this many gated frames in a row, fuse the next with an inflated covariance; None: off.
    reacquire_after: Optional[int] = None
    # With re-acquisition: a frame far from the estimate (NIS above 100) is re-acquired only if its
    # innovation points the way the last gated one did (the cosine of their angle at least this);
    # None: any frame.
    reacquire_alignment: Optional[float] = None
    # Learn (k/m, d/m, 1/m) online (active_damping.systems.estimation.adaptive_model); their prior relative deviations.
    estimate_parameters: bool = False
    parameter_std: list[float] = field(default_factory=partial(list, (0.3, 1.0, 0.2)))
    # With estimate_parameters and re-acquisition: a re-acquired frame far from the estimate (a
    # disturbance the model does not know, such as a push) and the next this many accepted
    # frames leave the learned parameters as they are, and after a steady track one along the
    # contact normal widens the box's motion alone; so that an unmodelled push cannot drag
    # them (see DelayedKalmanFilter). None: off.
    adaptation_hold: Optional[int] = None
    # The force sensor as a measurement in contact (an option beyond the paper,
    # active_damping.systems.estimation.augmented_model): a reading above contact_threshold (N)
    # measures the penetration through the model's contact law, scaled by a learned compliance
    # scale (prior 1, contact_scale_std), with the contact model's error as its noise
    # (contact_noise, m, and contact_error, relative to the penetration); a reading of no contact
    # while the estimate presses bounds the box. A reading outside the gate widens the box's
    # motion (and the disturbance_std below) and lets the camera's frames that agree with it in
    # at once.
    force_measurement: bool = False
    contact_threshold: float = 1.0
    contact_scale_std: float = 1.0
    contact_noise: float = 1.0e-4
    contact_error: float = 0.3
    # With the force as a measurement: a force on the box the model does not know (a push), a
    # state that is zero and certain until a force reading falls outside the gate, then
    # uncertain with this standard deviation (N) and decaying with disturbance_time (s). None:
    # no such state.
    disturbance_std: Optional[float] = None
    disturbance_time: float = 0.1
    # The camera's clock offset (stamp - capture, s) as a state: frames fused at their stamp
    # less its estimate. Prior 0 with clock_offset_std (s), random walk clock_offset_walk
    # (s^2/s), the estimate within +- clock_offset_limit (s).
    estimate_clock_offset: bool = False
    clock_offset_std: float = 0.02
    clock_offset_walk: float = 0.0
    clock_offset_limit: float = 0.05

    def history_length(self):
        """The history in s: ``history``, or the expected latency plus DEFAULT_LATENESS."""
        return self.measurement_delay + DEFAULT_LATENESS if self.history is None else self.history

    def validate(self):
        require_positive("prediction_period", self.prediction_period)
        require_non_negative("measurement_delay", self.measurement_delay)
        if integer_ratio(self.measurement_delay, self.prediction_period) is None:
            raise ParameterError("measurement_delay", (
                f"must be a multiple of prediction_period ({self.prediction_period:g} s), "
                f"got {self.measurement_delay:g} s"))
        if self.history is None:
            if integer_ratio(self.history_length(), self.prediction_period) is None:
                raise ParameterError("history", (
                    f"the default, measurement_delay + {DEFAULT_LATENESS:g} s, is not a multiple "
                    f"of prediction_period ({self.prediction_period:g} s): give one"))
        else:
            require_positive("history", self.history)
            if self.history > MAX_HISTORY:
                raise ParameterError("history", (
                    f"must be at most {MAX_HISTORY:g} s (the observer keeps a prediction and a "
                    f"covariance for every step of it, and no frame is that late), got "
                    f"{self.history:g} s"))
            if integer_ratio(self.history, self.prediction_period) is None:
                raise ParameterError("history", (
                    f"must be a multiple of prediction_period ({self.prediction_period:g} s), "
                    f"got {self.history:g} s"))
            if self.history < self.measurement_delay - 1e-12:
                raise ParameterError("history", (
                    f"must be at least measurement_delay ({self.measurement_delay:g} s), got "
                    f"{self.history:g} s"))
        if self.reacquire_alignment is not None:
            if self.reacquire_after is None:
                raise ParameterError("reacquire_alignment", "applies to re-acquisition: needs "
                                     "reacquire_after")
            if not -1.0 <= self.reacquire_alignment <= 1.0:
                raise ParameterError("reacquire_alignment", f"must be a cosine in [-1, 1], got "
                                     f"{self.reacquire_alignment:g}")
        if self.adaptation_hold is not None:
            if not (isinstance(self.adaptation_hold, int) and self.adaptation_hold >= 0):
                raise ParameterError("adaptation_hold", f"must be a non-negative integer or "
                                     f"None, got {self.adaptation_hold}")
            if not self.estimate_parameters:
                raise ParameterError("adaptation_hold", "holds learned parameters: needs "
                                     "estimate_parameters: true")
            if self.gate_probability is None or self.reacquire_after is None:
                raise ParameterError("adaptation_hold", "holds after a re-acquisition: needs a "
                                     "gate and reacquire_after")
        require_positive("force_noise_density", self.force_noise_density)
        for name in ("initial_position_std", "initial_displacement_std", "initial_velocity_std"):
            # One number, or (through the observer's keyword constructor) one per entry.
            value = getattr(self, name)
            if isinstance(value, (list, tuple, np.ndarray)):
                for index, entry in enumerate(value):
                    require_positive(f"{name}[{index}]", entry)
            else:
                require_positive(name, value)
        # 0: the paper's static nominal position (dx_s/dt = 0).
        require_non_negative("position_random_walk_density", self.position_random_walk_density)
        require_non_negative("velocity_noise_density", self.velocity_noise_density)
        if self.reacquire_after is not None and not (
                isinstance(self.reacquire_after, int) and self.reacquire_after >= 1):
            raise ParameterError("reacquire_after",
                                 f"must be a positive integer or None, got {self.reacquire_after}")
        std = require_length("parameter_std", self.parameter_std, 3)
        for index, value in enumerate(std):
            require_positive(f"parameter_std[{index}]", value)
        if self.estimate_parameters and self.velocity_noise_density:
            raise ParameterError("velocity_noise_density", "applies to the linear filter only "
                                 "(estimate_parameters: false)")
        if self.force_measurement:
            require_non_negative("contact_threshold", self.contact_threshold)
            require_positive("contact_scale_std", self.contact_scale_std)
            require_positive("contact_noise", self.contact_noise)
            require_non_negative("contact_error", self.contact_error)
            if self.disturbance_std is not None:
                require_positive("disturbance_std", self.disturbance_std)
            require_positive("disturbance_time", self.disturbance_time)
        elif self.disturbance_std is not None:
            raise ParameterError("disturbance_std", "is learned from the force readings: needs "
                                 "force_measurement: true")
        if self.estimate_clock_offset:
            require_positive("clock_offset_std", self.clock_offset_std)
            require_non_negative("clock_offset_walk", self.clock_offset_walk)
            require_positive("clock_offset_limit", self.clock_offset_limit)
            if not self.force_measurement:
                raise ParameterError("estimate_clock_offset", "is observable only through the "
                                     "force sensor in contact: needs force_measurement: true")
        if self.gate_probability is not None and not 0.0 < self.gate_probability < 1.0:
            raise ParameterError("gate_probability",
                                 f"must be in (0, 1) or None, got {self.gate_probability}")
        return self


# How much later than expected a frame may arrive by default (s): two of the paper's 40 ms camera
# periods (a frame one or two periods late). A longer true latency asks for a longer history.
DEFAULT_LATENESS = 0.08
# The longest history (s): seconds of late frames are a lost camera, not a late one.
MAX_HISTORY = 10.0


def integer_ratio(numerator, denominator):
    """numerator / denominator when it is an integer (to 1e-9 relative), else None."""
    ratio = numerator / denominator
    nearest = round(ratio)
    return int(nearest) if abs(ratio - nearest) <= 1e-9 * max(1.0, abs(ratio)) else None
