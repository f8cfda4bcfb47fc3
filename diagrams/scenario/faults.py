"""The ``faults`` block of a scenario: what goes wrong in a real cell, all off by default.

Every random draw comes from the scenario's seed (stream ``faults``). Where each acts, and the log
column that shows it:

| field | acts on | log |
|---|---|---|
| ``frame_drop_rate``, ``frame_drop_window`` | frames lost at random / all in [start, end] | ``measurement_fault`` = 1 |
| ``outlier_rate``, ``outlier_magnitude`` | frames displaced by the magnitude (m), random direction | ``measurement_fault`` = 2, ``z1_measured`` |
| ``late_frame_rate``, ``late_frame_delay`` | frames that arrive that much later (s; one camera period by default), in order, stamped truly | ``measurement_fault`` = 3 |
| ``out_of_order_rate`` | frames that arrive one period (and a step) late, after the next frame, stamped truly | ``measurement_fault`` = 4 |
| ``latency_jitter`` | every frame up to that much later (s, uniform), in order, stamped truly | ``measurement_time`` |
| ``camera_delay`` | the true capture-to-observer latency (s), stamped truly (the observer expects ``sensing.observer.measurement_delay``) | ``measurement_time`` |
| ``timestamp_offset`` | every frame's stamp wrong by this (s): the one a stamp cannot fix | ``measurement_time`` |
| ``force_bias``, ``force_drift``, ``force_scale_error`` | the force sensor: (1 + scale) f + bias + drift t | ``measured_force`` |
| ``calibration_translation``, ``calibration_rotation`` | the tracker's camera pose (m, world; rad, roll-pitch-yaw about the camera) | ``z1_measured`` |
| ``occlusion_window``, ``occlusion_fraction`` | a plate in front of the box, covering about that fraction of it | ``occluded`` |
| ``push_force``, ``push_time``, ``push_duration`` | a force on the workpiece along the contact normal (N) | ``push_force`` |
| ``torque_limits`` | the arm's joint torques, saturated (N m per joint) | ``tau1``-``tau3`` |
"""

from dataclasses import dataclass, field
from functools import partial
from typing import Optional

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from active_damping.systems.parameters import (ParameterError, require_finite, require_length,
                                require_non_negative, require_optional_positive,
                                require_positive)


# Each field's unit and what it does, for `active-damping list`.
FAULT_FIELDS = {
    "frame_drop_rate": ("fraction", "frames lost at random"),
    "frame_drop_window": ("s, [start, end]", "every frame lost in the window"),
    "outlier_rate": ("fraction", "frames displaced by outlier_magnitude"),
    "outlier_magnitude": ("m", "an outlier's displacement, in a random direction"),
    "late_frame_rate": ("fraction", "frames that arrive late, in order, stamped truly"),
    "late_frame_delay": ("s", "how late (default: one camera period)"),
    "out_of_order_rate": ("fraction", "frames that arrive after the next one"),
    "latency_jitter": ("s", "every frame up to this much later (uniform)"),
    "camera_delay": ("s", "the true capture-to-observer latency (default: the one expected)"),
    "timestamp_offset": ("s", "every stamp wrong by this: the fault a stamp cannot fix"),
    "force_bias": ("N", "the force sensor's offset"),
    "force_drift": ("N/s", "the force sensor's drift"),
    "force_scale_error": ("fraction", "the force sensor's scale error"),
    "calibration_translation": ("m, world", "the tracker's camera pose off by this"),
    "calibration_rotation": ("rad, roll-pitch-yaw", "the tracker's camera orientation off"),
    "occlusion_window": ("s, [start, end]", "a plate in front of the box (rendered only)"),
    "occlusion_fraction": ("fraction", "how much of the box the plate covers"),
    "push_force": ("N, along the normal", "a push on the workpiece"),
    "push_time": ("s", "when the push starts"),
    "push_duration": ("s", "how long it lasts"),
    "torque_limits": ("N m, per joint", "the arm's joint torques saturated (arm only)"),
}


@dataclass
class FaultsConfig:
    frame_drop_rate: float = 0.0
    frame_drop_window: list[float] = field(default_factory=list)
    outlier_rate: float = 0.0
    outlier_magnitude: float = 0.02
    late_frame_rate: float = 0.0
    late_frame_delay: Optional[float] = None
    out_of_order_rate: float = 0.0
    latency_jitter: float = 0.0
    camera_delay: Optional[float] = None
    timestamp_offset: float = 0.0
    force_bias: float = 0.0
    force_drift: float = 0.0
    force_scale_error: float = 0.0
    calibration_translation: list[float] = field(default_factory=partial(list, (0.0, 0.0, 0.0)))
    calibration_rotation: list[float] = field(default_factory=partial(list, (0.0, 0.0, 0.0)))
    occlusion_window: list[float] = field(default_factory=list)
    occlusion_fraction: float = 0.5
    push_force: float = 0.0
    push_time: float = 4.0
    push_duration: float = 0.1
    torque_limits: list[float] = field(default_factory=list)

    def validate(self):
        for name in ("frame_drop_rate", "outlier_rate", "late_frame_rate", "out_of_order_rate",
                     "occlusion_fraction"):
            value = require_non_negative(name, getattr(self, name))
            if value > 1.0:
                raise ParameterError(name, f"must be a fraction in [0, 1], got {value:g}")
        for name in ("frame_drop_window", "occlusion_window"):
            window = getattr(self, name)
            if window and (len(window) != 2 or not window[0] < window[1]):
                raise ParameterError(name, f"must be [start, end] with start < end, or empty; "
                                     f"got {window}")
        require_non_negative("outlier_magnitude", self.outlier_magnitude)
        require_optional_positive("camera_delay", self.camera_delay)
        require_optional_positive("late_frame_delay", self.late_frame_delay)
        require_non_negative("latency_jitter", self.latency_jitter)
        for name in ("force_bias", "force_drift", "force_scale_error", "push_force",
                     "timestamp_offset"):
            require_finite(name, getattr(self, name))
        if self.force_scale_error <= -1.0:
            raise ParameterError("force_scale_error", "must be above -1 (a sensor that reads "
                                 "something)")
        require_length("calibration_translation", self.calibration_translation, 3)
        require_length("calibration_rotation", self.calibration_rotation, 3)
        require_non_negative("push_time", self.push_time)
        require_positive("push_duration", self.push_duration)
        if self.torque_limits:
            for index, value in enumerate(require_length("torque_limits", self.torque_limits, 3)):
                require_positive(f"torque_limits[{index}]", value)
        return self

    @property
    def measurement_faults(self) -> bool:
        """Whether a fault acts on the frames between the measurement and the observer."""
        return bool(self.frame_drop_rate or self.frame_drop_window or self.outlier_rate
                    or self.late_frame_rate or self.out_of_order_rate or self.latency_jitter
                    or self.timestamp_offset)

    @property
    def calibrated(self) -> bool:
        return not (any(self.calibration_translation) or any(self.calibration_rotation))

    def tracker_camera_pose(self, X_WC: RigidTransform) -> RigidTransform:
        """The camera pose the tracker believes: rotated about the camera's own axes by
        ``calibration_rotation``, moved by ``calibration_translation`` in the world."""
        R = X_WC.rotation().multiply(RotationMatrix(RollPitchYaw(self.calibration_rotation)))
        return RigidTransform(R, X_WC.translation() + np.asarray(self.calibration_translation))
