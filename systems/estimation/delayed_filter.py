"""The observer's multi-rate filter with time-stamped camera measurements (paper Sec. IV-A), plain
Python, so that it can be tested without Drake: :class:`DelayedKalmanFilter` keeps a history of
predictions and fuses each measurement exactly at its capture time (its stamp), whatever its
latency or order of arrival, then re-propagates the estimate to the present. Its model is an
:class:`~active_damping.systems.estimation.environment_model.ExtendedEnvironmentModel` (or the
adaptive one), its state a :class:`~active_damping.systems.estimation.filter_state.FilterState`;
the prediction and correction steps are those of :mod:`active_damping.systems.estimation.kalman`.
"""

from __future__ import annotations

import numpy as np

from active_damping.systems.estimation.environment_model import ExtendedEnvironmentModel
from active_damping.systems.estimation.force_readings import ALARM_WINDOW, ForceReadings
from active_damping.systems.estimation.filter_state import (
    _FUSED_WIDTH, _NO_MEASUREMENT, NIS_HISTORY, FilterState, Measurement, StepInfo, _insert,
    _Tally)
from active_damping.systems.estimation.reacquisition import Reacquisition
from active_damping.systems.estimation.kalman import (
    chi_square_quantile, discretize, kalman_predict, kalman_update)

# Offsets inside a prediction step closer than this fraction of the step to its start are its start.
_SNAP = 1e-9
# A frame this far from the estimate (its NIS; ten standard deviations) is more than the filter's
# over-confidence: it is a disturbance, or an outlier.
FAR = 100.0
# A re-acquisition after this many frames accepted since the last one (1 s of the paper's camera)
# comes from a disturbance of a box that was tracked; sooner (a start, a calibration error being
# absorbed) the model itself may be what is still wrong.
STEADY = 25


class DelayedKalmanFilter(ForceReadings, Reacquisition):
    """Kalman filter predicted every ``prediction_period`` with the applied force, corrected by
    camera measurements at their capture times.

    Each measurement carries its capture time (:class:`Measurement`); one without is taken as
    captured ``delay_steps`` steps before the step it is offered at. The filter keeps the
    estimates of the last ``history_steps`` instants, the forces applied since and the
    measurements it fused in that window. A measurement captured inside the window is fused as a
    measurement of the state at its capture time, exactly: the estimate is propagated from the
    instant before the capture to it (the force held, through the fused measurements captured in
    between), gated and fused there, and re-propagated to the present through the stored forces
    and the later-captured measurements, which overwrites the history. So the result equals, to
    rounding, a Kalman filter that had every measurement that has arrived at its capture time,
    whatever the latency, the lateness or the order of arrival. A measurement captured before the
    window (or after the next instant) is counted and dropped.

    With a model that reads the force (an
    :class:`~active_damping.systems.estimation.augmented_model.AugmentedEnvironmentModel`), every
    step's reading is a measurement too, fused at the step's instant before the camera's and
    kept with the tool's state for the re-propagation, so the equality above holds with the
    readings (tests/test_force_measurement.py). With its clock offset a frame is fused at its
    stamp less the offset estimated when it arrives, so a frame that arrives later may be fused
    elsewhere: the equality then holds only approximately.

    Args:
        model: :class:`ExtendedEnvironmentModel` or a model that propagates itself (``predict``).
        prediction_period: s.
        delay_steps: the expected capture-to-arrival latency in steps (for measurements without a
            capture time, and the default history).
        gate_threshold: the NIS above which a measurement is rejected; None: no gate.
        reacquire_after: after this many gated measurements in a row, fuse the next with the prior
            inflated until it passes the gate; None: off.
        history_steps: the window in steps (at least ``delay_steps``; default ``delay_steps``).
        measurement_slots: how many fused measurements the window can hold (default one a step);
            when full the oldest is forgotten for re-fusion (its effect stays in the history).
        adaptation_hold: for a model with parameters among its states (the adaptive one): a
            re-acquired measurement (the sign of a disturbance the model does not know, such as a
            push: ``reacquire_after`` gated ones in a row) inflates the state's uncertainty, not
            the parameters', and it and the next this many accepted measurements are fused with
            the parameters held (their rows of the gain zero); so an unmodelled disturbance
            cannot drag the learned parameters; this for a frame far from the estimate (NIS
            above FAR), while a re-acquisition nearer it widens everything, parameters too (the
            filter catching up with what it is still learning). A far frame after a steady track
            (STEADY frames accepted since the last re-acquisition, or within a hold), along the
            contact normal, widens the box's motion alone: a push moved the box, not its rest
            position. None: off.
        reacquire_alignment: with re-acquisition, take a frame far from the estimate (NIS above
            FAR) only if its innovation points the way the last gated one did (a cosine at least
            this): a disturbance moves the box one way for several frames, outliers scatter;
            frames nearer are re-acquired as without it. None: any frame.
    """

    def __init__(self, model: ExtendedEnvironmentModel, prediction_period, delay_steps=0,
                 gate_threshold=None, reacquire_after=None, history_steps=None,
                 measurement_slots=None, adaptation_hold=None, reacquire_alignment=None,
                 force_measurement_start=0.0):
        if not np.isfinite(prediction_period) or prediction_period <= 0:
            raise ValueError(f"prediction_period must be positive, got {prediction_period}")
        if int(delay_steps) != delay_steps or delay_steps < 0:
            raise ValueError(f"delay_steps must be a non-negative integer, got {delay_steps}")
        if gate_threshold is not None and not gate_threshold > 0:
            raise ValueError(f"gate_threshold must be positive or None, got {gate_threshold}")
        self.model = model
        self.prediction_period = float(prediction_period)
        self.delay_steps = int(delay_steps)
        self.gate_threshold = None if gate_threshold is None else float(gate_threshold)
        if reacquire_after is not None and (int(reacquire_after) != reacquire_after
                                            or reacquire_after < 1):
            raise ValueError(f"reacquire_after must be a positive integer or None, got "
                             f"{reacquire_after}")
        self.reacquire_after = None if reacquire_after is None else int(reacquire_after)
        history_steps = self.delay_steps if history_steps is None else history_steps
        if int(history_steps) != history_steps or history_steps < self.delay_steps:
            raise ValueError(f"history_steps must be an integer >= delay_steps "
                             f"({self.delay_steps}), got {history_steps}")
        self.history_steps = int(history_steps)
        slots = self.history_steps + 1 if measurement_slots is None else measurement_slots
        if int(slots) != slots or slots < 1:
            raise ValueError(f"measurement_slots must be a positive integer, got {slots}")
        self.measurement_slots = int(slots)
        if adaptation_hold is not None:
            if int(adaptation_hold) != adaptation_hold or adaptation_hold < 0:
                raise ValueError(f"adaptation_hold must be a non-negative integer or None, got "
                                 f"{adaptation_hold}")
            if getattr(model, "parameter_states", None) is None:
                raise ValueError("adaptation_hold needs a model that estimates parameters")
            if self.gate_threshold is None or self.reacquire_after is None:
                raise ValueError("adaptation_hold needs a gate and re-acquisition (it holds "
                                 "after a re-acquisition)")
        self.adaptation_hold = None if adaptation_hold is None else int(adaptation_hold)
        if reacquire_alignment is not None and not -1.0 <= reacquire_alignment <= 1.0:
            raise ValueError(f"reacquire_alignment must be a cosine in [-1, 1] or None, got "
                             f"{reacquire_alignment}")
        self.reacquire_alignment = (None if reacquire_alignment is None
                                    else float(reacquire_alignment))
        self._held_states = model.parameter_states if adaptation_hold is not None else None
        self._partial = {}
        # The force sensor as a measurement (a model that says what a reading measures) and the
        # camera's clock offset (a model with that state).
        self.measures_force = bool(getattr(model, "measures_force", False))
        # The readings are measurements from this time on (s): before it the sensor may still be
        # being tared, its readings not yet the contact force.
        self.force_measurement_start = float(force_measurement_start)
        self.estimates_clock = getattr(model, "clock_index", None) is not None
        # The gates of one force reading (a scalar) and of the last three together: the same
        # probability as the camera's.
        self._force_gate = self._force_gate_3 = None
        if gate_threshold is not None:
            probability = _probability_of(gate_threshold, 3)
            self._force_gate = chi_square_quantile(probability, 1)
            self._force_gate_3 = chi_square_quantile(probability, 3)
        # A model that propagates itself (the adaptive one) needs no precomputed transition.
        self._model_predicts = hasattr(model, "predict")
        if self._model_predicts:
            return
        self.Phi, self.Gamma, self.Qd = discretize(model.F, model.G, model.Qc, self.prediction_period)
        # The discrete noise is linear in the continuous one: a unit force density and the drift.
        self._Qd_force = discretize(model.F, model.G, model.Qc_force, self.prediction_period)[2]
        self._Qd_walk = discretize(model.F, model.G, model.Qc_walk, self.prediction_period)[2]

    @property
    def num_states(self):
        return self.model.num_states

    def initial_state(self, mean, covariance):
        """A FilterState whose prediction for the first instant is (mean, covariance)."""
        n, H = self.num_states, self.history_steps
        mean = np.asarray(mean, dtype=float).ravel()
        covariance = np.asarray(covariance, dtype=float)
        if mean.shape != (n,):
            raise ValueError(f"mean must have {n} entries, got {mean.size}")
        if covariance.shape != (n, n):
            raise ValueError(f"covariance must be {n}x{n}, got shape {covariance.shape}")
        return FilterState(np.tile(mean, (H + 1, 1)), np.tile(covariance, (H + 1, 1, 1)),
                           np.zeros(H), np.full((self.measurement_slots, _FUSED_WIDTH), np.nan),
                           np.full(NIS_HISTORY, np.nan), np.full(3, np.nan), np.zeros((H, 2)),
                           np.ones(H))

    def predict(self, mean, covariance, force):
        """One prediction step with the force held."""
        if self._model_predicts:
            return self.model.predict(mean, covariance, force, self.prediction_period)
        if self.model.velocity_noise_density == 0.0:
            Qd = self.Qd
        else:
            Qd = self.model.force_noise_at(mean) * self._Qd_force + self._Qd_walk
        return kalman_predict(mean, covariance, force, self.Phi, self.Gamma, Qd)

    def predict_over(self, mean, covariance, force, duration):
        """A prediction over ``duration`` (s, up to a step) with the force held: the step's
        own for a whole step."""
        h = self.prediction_period
        if abs(duration - h) <= _SNAP * h:
            return self.predict(mean, covariance, force)
        if self._model_predicts:
            return self.model.predict(mean, covariance, force, duration)
        key = round(duration / h, 12)
        if key not in self._partial:
            if len(self._partial) >= 256:        # stamps off the camera's grid: keep it bounded
                self._partial.clear()
            model = self.model
            self._partial[key] = (discretize(model.F, model.G, model.Qc, duration),
                                  discretize(model.F, model.G, model.Qc_force, duration)[2],
                                  discretize(model.F, model.G, model.Qc_walk, duration)[2])
        (Phi, Gamma, Qd), Qd_force, Qd_walk = self._partial[key]
        if self.model.velocity_noise_density != 0.0:
            Qd = self.model.force_noise_at(mean) * Qd_force + Qd_walk
        return kalman_predict(mean, covariance, force, Phi, Gamma, Qd)

    def locate(self, time):
        """(j, offset): the prediction step ``j`` whose interval [j h, (j + 1) h) holds ``time``
        and the offset into it (s)."""
        h = self.prediction_period
        j = int(np.floor(time / h + _SNAP))
        offset = time - j * h
        return j, (0.0 if offset < _SNAP * h else offset)

    def step(self, state: FilterState, force, measurement: Measurement | None = None, step=None,
             tool_state=None):
        """One prediction period at step ``step`` (default: ``state.num_steps``, a filter started
        at step 0): with the force as a measurement, the reading ``force`` fused with the tool's
        state ``tool_state`` ([z3, z4] along the normal, m and m/s), then the camera's
        measurement if one is offered, then the prediction with ``force``. Returns the new FilterState (the input is
        not modified) and a StepInfo."""
        H, h = self.history_steps, self.prediction_period
        k = state.num_steps if step is None else int(step)
        force = float(force)
        if force != force:
            raise ValueError(f"the force at step {k} is not a number")
        if measurement is not None:
            stamped = measurement.time is not None
            stamp = float(measurement.time) if stamped else (k - self.delay_steps) * h
            # A frame offered again (the same capture time and validity) was taken already.
            if (stamped and stamp == state.last_time
                    and int(measurement.valid) == state.last_valid):
                measurement = None
        forces = np.concatenate((state.forces[1:], (force,))) if H > 0 else state.forces.copy()
        new = contact = None
        if self.measures_force:
            tool = (np.full(2, np.nan) if tool_state is None
                    else np.asarray(tool_state, dtype=float).ravel())
            if tool.size != 2 or not np.all(np.isfinite(tool)):
                raise ValueError(f"the force as a measurement needs the tool's state [z3, z4] at "
                                 f"step {k}, got {tool_state}")
            new = _Tally(state)
            contact = self._read_force(state, new, force, tool, k)
        if measurement is None and new is None:
            # Only the newest prediction is new: the history is not copied.
            next_mean, next_covariance = self.predict(state.means[-1], state.covariances[-1],
                                                      force)
            means = np.concatenate((state.means[1:], next_mean[None, :]))
            covariances = np.concatenate((state.covariances[1:], next_covariance[None, :, :]))
            return FilterState(
                means, covariances, forces, self._forget_before(state.fused, (k + 1 - H) * h),
                state.recent_nis, state.last_rejection, state.tool_states, state.force_scales,
                state.num_steps + 1, state.accepted, state.rejected,
                state.missing, state.outside, state.consecutive_rejected, state.reacquired,
                state.hold, state.nis, state.last_time, state.last_valid,
                state.last_fusion_time, state.steady, state.alarm_time,
                state.alarm_sign, state.contact_time, state.contact_start, state.force_nis,
                state.previous_force_nis), _NO_MEASUREMENT
        if new is None:
            new = _Tally(state)
        if measurement is not None and stamped:
            new.last_time, new.last_valid = stamp, int(measurement.valid)
        info, history = (_NO_MEASUREMENT, None) if measurement is None else self._offer(
            state, new, force, k, measurement, stamp, contact)
        if history is None:
            mean, covariance = state.means[-1], state.covariances[-1]
            if contact is not None:
                mean, covariance = self._fuse_force(mean, covariance, force, contact)
            next_mean, next_covariance = self.predict(mean, covariance, force)
            means = np.concatenate((state.means[1:], next_mean[None, :]))
            covariances = np.concatenate((state.covariances[1:], next_covariance[None, :, :]))
        else:
            means, covariances = history
        fused = self._forget_before(new.fused, (k + 1 - H) * h)
        return new.state(means, covariances, forces, fused,
                         self._contacts(state, contact)), info

    def _offer(self, state, new, force, k, measurement, stamp, contact=None):
        """The measurement captured at ``stamp``: checked, located in the history (at its stamp
        less the estimated clock offset), gated against the estimate there and, when accepted,
        fused there. Returns the StepInfo and, when it was fused, the re-propagated history
        (means, covariances), else None."""
        H = self.history_steps
        R = _checked_covariance(measurement.covariance)
        position = np.asarray(measurement.position, dtype=float).ravel()
        usable = (measurement.valid and R is not None and position.size == 3
                  and np.all(np.isfinite(position)) and np.isfinite(stamp))
        # The frame is fused at its stamp less the estimated clock offset rounded to whole
        # steps (the rest of it, under half a step, left to the frame's Jacobian: a first-order
        # correction, within 1/2 a (h/2)^2, 8 um at the box's 4 m/s^2), so that an offset adds
        # no fractional steps.
        offset_estimate = 0.0
        if self.estimates_clock:
            h = self.prediction_period
            offset_estimate = round(self.model.clock_offset(state.means[-1]) / h) * h
        fusion_time = stamp - offset_estimate
        if offset_estimate and fusion_time > k * self.prediction_period:
            # An estimate that puts the capture after the present: fused now, the rest of the
            # offset left to its Jacobian.
            fusion_time = k * self.prediction_period
            offset_estimate = stamp - fusion_time
        # The clock offset learns from a frame only while the force sensor pins the box (a
        # contact reading within ALARM_WINDOW, and the frame fused after the contact began):
        # elsewhere the offset and the oscillation's phase are one, and a frame would only make
        # the filter sure of it by its linearisation; such a frame takes the offset as its
        # estimate.
        teaches = bool(self.estimates_clock and new.contact_time == new.contact_time
                       and k * self.prediction_period - new.contact_time <= ALARM_WINDOW + 1e-9
                       and fusion_time >= new.contact_start - 1e-9)
        j, offset = self.locate(fusion_time) if usable else (None, None)
        if not usable or j < k - state.num_steps:
            new.missing += 1
            return StepInfo("missing"), None
        if j < k - H or j > k:
            new.outside += 1
            return StepInfo("outside"), None
        if np.any(new.fused[:, 17] == stamp):
            return _NO_MEASUREMENT, None      # the same capture, fused already
        # The fused measurements of the capture's step and later (usually none: frames in order).
        rows = self._rows_by_step(new.fused, j)
        i = j - (k - H)                       # the history index of the instant before the capture
        step_force = state.forces[i] if i < H else force
        here = rows.get(j, [])
        before = [row for row in here if row[0] <= offset]
        after = [row for row in here if row[0] > offset]
        mean, covariance = self._advance(state.means[i], state.covariances[i], step_force, before,
                                         0.0, offset, self._contact_at(state, i, contact))
        held = self._held_states if new.hold > 0 else None
        H_camera, predicted = self.model_camera(mean, offset_estimate, teaches)
        update = kalman_update(mean, covariance, position, R, H_camera, self.gate_threshold,
                               self._frozen(held, teaches), predicted)
        new.nis = update.nis
        new.recent_nis = np.concatenate(([update.nis], new.recent_nis[:-1]))
        scale, motion = 1.0, False
        alarmed = (not update.accepted and self.reacquire_after is not None
                   and self.force_alarm(new, k, update.innovation))
        if (not update.accepted and self.reacquire_after is not None
                and (alarmed or (new.consecutive_rejected >= self.reacquire_after
                                 and (update.nis <= FAR
                                      or self.aligned_with(update.innovation,
                                                           new.last_rejection))))):
            # Far from the estimate: a disturbance the model does not know (or an outlier pair),
            # which must not move the learned parameters; after a steady track and along the
            # contact normal it moved the box (a push), not its rest position. A re-acquisition
            # nearer the estimate is the filter catching up with what it is still learning: the
            # parameters learn from it as from any frame. A frame the force sensor's alarm
            # agrees with is taken at once: the box has moved.
            far = self.adaptation_hold is not None and update.nis > FAR
            steady = new.steady >= STEADY or new.hold > 0 or alarmed
            # The parameters stay held for a far frame, and for one the force's alarm lets in
            # while it holds them (the push it detected is at work).
            held = self._held_states if far or (alarmed and new.hold > 0) else None
            motion = far and steady and self.along_normal(update.innovation)
            update, scale, motion = self._reacquire(mean, covariance, position, R, held, motion,
                                                    offset_estimate, teaches)
            new.reacquired += 1
        if not update.accepted:
            new.rejected += 1
            new.consecutive_rejected += 1
            new.last_rejection = np.array(update.innovation, dtype=float)
            return StepInfo("rejected", update), None
        new.accepted += 1
        new.steady = 0 if scale != 1.0 else new.steady + 1
        new.consecutive_rejected = 0
        if held is not None and scale == 1.0:
            new.hold = max(new.hold - 1, 0)
        elif scale != 1.0 and held is not None:
            new.hold = self.adaptation_hold
        new.last_fusion_time = max(stamp, state.last_fusion_time) if np.isfinite(
            state.last_fusion_time) else stamp
        new.fused = _insert(new.fused, np.concatenate(
            ([fusion_time], position, R.ravel(),
             [scale, 0.0 if held is None else 1.0, 1.0 if scale != 1.0 and motion else 0.0,
              offset_estimate, stamp, 1.0 if teaches else 0.0])))
        # Re-propagation: the rest of the capture's step, then every later step of the history.
        n = self.num_states
        means = np.empty((H + 2, n))
        covariances = np.empty((H + 2, n, n))
        means[:i + 1] = state.means[:i + 1]
        covariances[:i + 1] = state.covariances[:i + 1]
        means[i + 1], covariances[i + 1] = self._advance(
            self.model.constrain(update.mean), update.covariance, step_force, after, offset,
            self.prediction_period)
        for index in range(i + 1, H + 1):
            step_force = state.forces[index] if index < H else force
            later = rows.get(k - H + index)
            reading = self._contact_at(state, index, contact)
            if later is None:
                mean, covariance = means[index], covariances[index]
                if reading is not None:
                    mean, covariance = self._fuse_force(mean, covariance, step_force, reading)
                means[index + 1], covariances[index + 1] = self.predict(mean, covariance,
                                                                        step_force)
            else:
                means[index + 1], covariances[index + 1] = self._advance(
                    means[index], covariances[index], step_force, later, 0.0,
                    self.prediction_period, reading)
        return StepInfo("accepted", update), (means[1:], covariances[1:])

    def _rows_by_step(self, fused, first):
        """The fused measurements captured in step ``first`` or later, by the step whose interval
        holds their capture time: {step: [row with its capture time replaced by the offset into
        the step, ...]} in time order."""
        rows = {}
        limit = (first - _SNAP) * self.prediction_period
        for row in fused[::-1]:
            if not row[0] >= limit:         # earlier, or an unused slot (NaN)
                if row[0] == row[0]:
                    break
                continue
            j, offset = self.locate(row[0])
            entry = row.copy()
            entry[0] = offset
            rows.setdefault(j, []).insert(0, entry)
        return rows

    def _forget_before(self, fused, time):
        """The fused measurements without those captured before ``time`` (an instant)."""
        first = float(fused[0, 0])
        limit = time - _SNAP * self.prediction_period
        if not first >= limit:          # also when there is none (NaN)
            if first != first:
                return fused
        else:
            return fused
        keep = [row for row in fused if row[0] >= limit]
        out = np.full_like(fused, np.nan)
        if keep:
            out[:len(keep)] = keep
        return out

    def _advance(self, mean, covariance, force, rows, begin, end, reading=None):
        """(mean, covariance) propagated from the offset ``begin`` to ``end`` inside one step (s)
        with ``force`` held, fusing on the way the stored ``rows`` (offsets in [begin, end),
        in order); ``reading``, the step's force reading, fused first (at the step's instant:
        ``begin`` 0)."""
        if reading is not None:
            mean, covariance = self._fuse_force(mean, covariance, force, reading)
        at = begin
        for row in rows:
            if row[0] > at:
                mean, covariance = self.predict_over(mean, covariance, force, row[0] - at)
            mean, covariance = self._fuse_again(mean, covariance, row)
            at = row[0]
        if end > at:
            mean, covariance = self.predict_over(mean, covariance, force, end - at)
        return mean, covariance

    def _fuse_again(self, mean, covariance, row):
        """A stored measurement fused again (no gate: it passed when it arrived), with the prior
        inflation and the parameters' hold it was fused with."""
        scale = row[13]
        held = self.model.parameter_states if row[14] else None
        if scale != 1.0:
            covariance = self._inflated(covariance, scale, bool(row[15]), held is not None)
        H, predicted = self.model_camera(mean, row[16], bool(row[18]))
        update = kalman_update(mean, covariance, row[1:4], row[4:13].reshape(3, 3), H, None,
                               self._frozen(held, bool(row[18])), predicted)
        return self.model.constrain(update.mean), update.covariance

    def run(self, state: FilterState, forces, measurements, tool_states=None):
        """:meth:`step` over a sequence: ``forces[k]`` and ``measurements[k]`` (None: no frame)
        at step k (and ``tool_states[k]``, [z3, z4], for the force as a measurement). Returns
        the predictions' means (K x n) and covariances (K x n x n), the StepInfos and the final
        FilterState."""
        means, covariances, infos = [], [], []
        if tool_states is None:
            tool_states = [None] * len(forces)
        for force, measurement, tool in zip(forces, measurements, tool_states):
            state, info = self.step(state, force, measurement, tool_state=tool)
            means.append(state.mean)
            covariances.append(state.covariance)
            infos.append(info)
        return np.array(means), np.array(covariances), infos, state


def _probability_of(threshold, dof):
    """The probability of the chi-square(dof) quantile ``threshold``."""
    from scipy.special import gammainc
    return float(gammainc(0.5 * dof, 0.5 * threshold))


def _checked_covariance(covariance):
    """The symmetrised 3x3 covariance, or None when it is not finite and positive definite."""
    R = np.asarray(covariance, dtype=float)
    if R.size != 9 or not np.all(np.isfinite(R)):
        return None
    R = R.reshape(3, 3)
    R = 0.5 * (R + R.T)
    try:
        np.linalg.cholesky(R)
    except np.linalg.LinAlgError:
        return None
    return R
