"""The force sensor's readings as measurements in :class:`~active_damping.systems.estimation.
delayed_filter.DelayedKalmanFilter` (a mixin of it): each step's reading read, checked against
the gate and kept with the tool's state in the history, fused at its step's instant wherever the
history is propagated, the alarm a reading outside the gate raises for the camera's frames, and
the camera's frames with the clock offset the readings make observable. The measurement models
are the
:class:`~active_damping.systems.estimation.augmented_model.AugmentedEnvironmentModel`'s."""

from __future__ import annotations

import numpy as np

from active_damping.systems.estimation.kalman import scalar_update

# How long a force reading's evidence that the estimate is wrong lets the camera's frames that
# agree with it in at once (s): a push's swing, five of the paper's frames.
ALARM_WINDOW = 0.2


class ForceReadings:
    """The force readings' part of the filter: it uses the filter's ``model``,
    ``prediction_period``, ``history_steps``, ``adaptation_hold``, ``measures_force``,
    ``force_measurement_start``, ``estimates_clock``, ``num_states`` and force gates (set in its
    constructor)."""

    def _contacts(self, state, contact):
        """The history's tool states and force inflations, with this step's."""
        if contact is None or self.history_steps == 0:
            return state.tool_states, state.force_scales
        return tuple(np.concatenate((old[1:], [value])) for old, value in zip(
            (state.tool_states, state.force_scales), contact))

    def _read_force(self, state, new, force, tool, k):
        """This step's force reading as a measurement: (tool state, inflation). A
        reading outside the gate, or the last three together outside theirs (the box is not where
        the estimate has it, as after a push: the force sensor, unlike a tracker, has no
        outliers), widens the box's motion and the disturbance, holds the
        learned parameters (with the adaptation hold) and raises the alarm that lets the
        camera's frames that agree with it in at once."""
        mean, covariance = state.means[-1], state.covariances[-1]
        if k * self.prediction_period < self.force_measurement_start - 1e-9:
            return tool, 0.0                  # no measurement yet (an inflation of 0)
        terms = self.model.force_measurement(mean, force, tool[0])
        if terms is not None and terms[4] == "contact":
            now = k * self.prediction_period
            if not now - new.contact_time <= 1.5 * self.prediction_period:   # NaN too
                new.contact_start = now       # a contact begins
            new.contact_time = now
        previous, before = new.force_nis, new.previous_force_nis
        new.force_nis, new.previous_force_nis = 0.0, previous
        if terms is None or self._force_gate is None:
            return tool, 1.0
        H, predicted, measured, variance, _ = terms
        innovation = measured - predicted
        # Judged as if the compliance scale were known: a scale free to follow the contact
        # law's shape would otherwise take the force of a push for a softer contact.
        H = self.model.motion_part(H)
        S = float(H @ covariance @ H) + variance
        nis = innovation * innovation / S
        new.force_nis = nis
        if nis <= self._force_gate and nis + previous + before <= self._force_gate_3:
            return tool, 1.0
        new.force_nis = new.previous_force_nis = 0.0
        new.alarm_time, new.alarm_sign = k * self.prediction_period, float(np.sign(innovation))
        if self.adaptation_hold is not None:
            new.hold = self.adaptation_hold
        scale = 1.0
        while scale < 1e8:
            scale *= 2.0
            widened = self.model.widen_disturbance(self.model.widen_motion(covariance, scale))
            if innovation * innovation <= float(H @ widened @ H) + variance:
                break
        return tool, scale

    def _fuse_force(self, mean, covariance, force, contact):
        """The force reading of a step fused into the estimate at its instant, with the
        inflation it was read with."""
        tool, scale = contact
        if scale == 0.0:
            return mean, covariance           # before the readings are measurements
        terms = self.model.force_measurement(mean, force, tool[0])
        if terms is None:
            return mean, covariance
        H, predicted, measured, variance, _ = terms
        if scale != 1.0:
            # The step of an alarm: the box's motion and the disturbance widened as decided when
            # the reading came, wherever the reading is fused again.
            covariance = self.model.widen_disturbance(self.model.widen_motion(covariance, scale))
        # The readings correct the box's state, the compliance scale, the clock offset and the
        # disturbance; the learned (m, k, d) learn from the camera alone, as without them (a
        # reading is also the model's input: through it they would learn from their own force).
        frozen = self.model.parameter_states
        mean, covariance, _, _ = scalar_update(mean, covariance, measured, predicted, H,
                                               variance, frozen)
        return self.model.constrain(mean), covariance

    def _contact_at(self, state, index, current):
        """The force reading's (tool state, inflation) of history index ``index`` of
        ``state`` (``current``, this step's, at index H); None without force measurements."""
        if current is None:
            return None
        if index < self.history_steps:
            return state.tool_states[index], state.force_scales[index]
        return current

    def force_alarm(self, new, k, innovation):
        """Whether a gated frame is taken at once on the force sensor's word: a force reading
        said the estimate was wrong within ALARM_WINDOW, and the frame's innovation along the
        normal points the way that reading did."""
        if not (self.measures_force and new.alarm_time == new.alarm_time):
            return False
        if k * self.prediction_period - new.alarm_time > ALARM_WINDOW + 1e-9:
            return False
        along = float(np.asarray(innovation) @ self.model.contact_normal)
        return along * new.alarm_sign > 0.0

    def _frozen(self, held, teaches):
        """The states a camera frame leaves as they are: the held parameters, and the clock
        offset when the frame does not teach it (an index list, or None)."""
        if not self.estimates_clock or teaches:
            return held
        clock = self.model.clock_index
        if held is None:
            return [clock]
        return list(range(self.num_states))[held] + [clock]

    def model_camera(self, mean, offset_estimate, teaches=True):
        """(H, predicted) of a camera frame at ``mean``: the model's, with the clock offset it
        was fused with where the model estimates one (predicted None: ``H @ mean``). A frame
        that does not teach the offset takes it as known: no column for it."""
        if self.estimates_clock:
            H, predicted = self.model.camera(mean, offset_estimate)
            if not teaches:
                H[:, self.model.clock_index] = 0.0
            return H, predicted
        return self.model.H, None
