"""What the observer's filter (:mod:`.delayed_filter`) keeps and hands back, plain Python: its
state (the history of predictions, the forces, the fused frames, the recent NIS and the counts),
packed into one vector for a Drake discrete state; a camera sample offered to it; and what became
of that sample."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from active_damping.systems.estimation.kalman import KalmanUpdate

# A fused measurement as the filter keeps it for re-fusion: the time it was fused at (its stamp
# less the clock offset estimated then), position (3), the 3x3 covariance (9), the inflation of
# the prior it was fused with (1: none), whether the parameters were held (0 or 1), whether the
# inflation was of the motion alone (0 or 1), the clock offset it was fused with (s), its
# stamp and whether it taught the clock offset (0 or 1).
_FUSED_WIDTH = 19
# How many normalised innovations squared the state keeps (the last frames that reached the gate).
NIS_HISTORY = 16

@dataclass
class FilterState:
    """Everything the multi-rate filter remembers; packs into one flat vector for a Drake context.

    After the update at step k, ``means[i]``, ``covariances[i]`` (i = 0..H) are the estimates at the
    instants of steps ``k+1-H+i`` given every measurement fused so far whose capture time lies
    before that instant: the last one is the prediction for the next instant, the earlier ones the
    history kept for measurements that arrive late (H = the history in prediction steps).
    ``forces[i]`` is the force applied from step ``k+1-H+i`` to the next. ``fused`` holds the
    measurements fused with capture times inside the history, sorted by time (rows of capture
    time, position, covariance, prior inflation, parameters held, motion alone inflated; unused
    rows NaN), so that one
    that arrives later but was captured earlier can be fused before them.

    ``num_steps`` counts the updates done since initialisation; ``accepted``, ``rejected``
    (gated), ``missing`` (invalid, malformed or captured before the first update) and ``outside``
    (captured before the history starts, or after the next instant) count the measurements;
    ``consecutive_rejected`` the gated ones since the last accepted, ``reacquired`` those fused
    after re-acquisition, ``hold`` the accepted measurements still to be fused with the
    parameters held. ``nis`` is the normalised innovation squared of the last measurement that
    reached the gate (NaN before the first) and ``recent_nis`` those of the last NIS_HISTORY,
    newest first (NaN-padded); ``last_rejection`` the innovation (m, world) of the last gated
    measurement (NaN before the first). ``last_time`` and ``last_valid`` are the capture time and the
    validity of the last measurement offered (a frame offered again is not taken twice) and
    ``last_fusion_time`` the capture time of the newest accepted one; ``steady`` the frames
    accepted since the last re-acquisition (or the start).
    """
    means: np.ndarray
    covariances: np.ndarray
    forces: np.ndarray
    fused: np.ndarray
    recent_nis: np.ndarray
    last_rejection: np.ndarray
    # Per step of the history, with the force as a measurement: the tool's state along the
    # normal read with the force ([z3, z4], m and m/s; H x 2) and the inflation of the motion's
    # covariance before that reading was fused (1: none; 0: no measurement yet).
    tool_states: np.ndarray = None
    force_scales: np.ndarray = None
    num_steps: int = 0
    accepted: int = 0
    rejected: int = 0
    missing: int = 0
    outside: int = 0
    consecutive_rejected: int = 0
    reacquired: int = 0
    hold: int = 0
    nis: float = float("nan")
    last_time: float = float("nan")
    last_valid: int = 0
    last_fusion_time: float = float("nan")
    steady: int = 0
    # The instant of the last force reading that said the estimate was wrong (NaN: none), and
    # which way along the normal the box was from the estimate (+1: farther).
    alarm_time: float = float("nan")
    alarm_sign: float = 0.0
    # The instant of the last force reading of contact (NaN: none yet), and the normalised
    # innovations squared of the last two readings (0: none).
    contact_time: float = float("nan")
    # The instant the current contact began (NaN: none yet).
    contact_start: float = float("nan")
    force_nis: float = 0.0
    previous_force_nis: float = 0.0

    @property
    def mean(self):
        """The prediction for the next instant (the value the observer outputs)."""
        return self.means[-1]

    @property
    def covariance(self):
        return self.covariances[-1]

    # Packed after the history, the fused measurements, the recent NIS and the last rejection, in
    # this order; the last four are the counts.
    _SCALARS = ("force_nis", "previous_force_nis", "contact_start", "contact_time", "alarm_time", "alarm_sign", "steady", "last_valid", "hold", "last_fusion_time", "last_time", "nis",
                "consecutive_rejected", "reacquired", "num_steps", "accepted", "rejected", "missing",
                "outside")

    @staticmethod
    def vector_size(num_states, history_steps, measurement_slots):
        return ((history_steps + 1) * (num_states + num_states**2) + 4 * history_steps
                + measurement_slots * _FUSED_WIDTH + NIS_HISTORY + 3 + len(FilterState._SCALARS))

    def scalars(self):
        """The values of ``_SCALARS``, in that order."""
        return [self.force_nis, self.previous_force_nis, self.contact_start, self.contact_time, self.alarm_time, self.alarm_sign, self.steady, self.last_valid, self.hold, self.last_fusion_time, self.last_time,
                self.nis,
                self.consecutive_rejected, self.reacquired, self.num_steps, self.accepted,
                self.rejected, self.missing, self.outside]

    def to_vector(self):
        return np.concatenate((self.means.ravel(), self.covariances.ravel(), self.forces,
                               self.tool_states.ravel(), self.force_scales,
                               self.fused.ravel(), self.recent_nis, self.last_rejection,
                               self.scalars()))

    @staticmethod
    def packed_mean(vector, num_states, history_steps, index=-1):
        """``means[index]`` (the prediction by default; 0: the oldest in the history) read from a
        :meth:`to_vector` vector without unpacking the rest (for output ports)."""
        row = index % (history_steps + 1)
        return vector[row * num_states:(row + 1) * num_states]

    @staticmethod
    def _packed(vector, name):
        return vector[FilterState._SCALARS.index(name) - len(FilterState._SCALARS)]

    @staticmethod
    def packed_nis(vector):
        """``nis`` read from a :meth:`to_vector` vector."""
        return FilterState._packed(vector, "nis")

    @staticmethod
    def packed_last_time(vector):
        """``last_time`` read from a :meth:`to_vector` vector."""
        return FilterState._packed(vector, "last_time")

    @staticmethod
    def packed_last_fusion_time(vector):
        """``last_fusion_time`` read from a :meth:`to_vector` vector."""
        return FilterState._packed(vector, "last_fusion_time")

    @staticmethod
    def packed_recent_nis(vector):
        """``recent_nis`` read from a :meth:`to_vector` vector."""
        end = len(vector) - len(FilterState._SCALARS) - 3
        return vector[end - NIS_HISTORY:end]

    @staticmethod
    def packed_counts(vector):
        """[accepted, rejected, missing, outside] read from a :meth:`to_vector` vector."""
        return vector[-4:]

    @classmethod
    def from_vector(cls, vector, num_states, history_steps):
        n, H = num_states, history_steps
        vector = np.asarray(vector, dtype=float)
        i = (H + 1) * n
        j = i + (H + 1) * n * n
        means = vector[:i].reshape(H + 1, n).copy()
        covariances = vector[i:j].reshape(H + 1, n, n).copy()
        forces = vector[j:j + H].copy()
        tool_states = vector[j + H:j + 3 * H].reshape(H, 2).copy()
        force_scales = vector[j + 3 * H:j + 4 * H].copy()
        j += 3 * H
        tail = len(FilterState._SCALARS)
        slots = (vector.size - (j + H) - NIS_HISTORY - 3 - tail) // _FUSED_WIDTH
        fused_end = j + H + slots * _FUSED_WIDTH
        fused = vector[j + H:fused_end].reshape(slots, _FUSED_WIDTH).copy()
        recent = vector[fused_end:fused_end + NIS_HISTORY].copy()
        rejection = vector[fused_end + NIS_HISTORY:fused_end + NIS_HISTORY + 3].copy()
        values = dict(zip(FilterState._SCALARS, vector[-tail:].tolist()))
        for name in FilterState._SCALARS:
            if name not in ("nis", "last_time", "last_fusion_time", "alarm_time", "alarm_sign",
                            "contact_time", "contact_start", "force_nis",
                            "previous_force_nis"):
                values[name] = int(round(values[name]))
        return cls(means, covariances, forces, fused, recent, rejection, tool_states,
                   force_scales, **values)


@dataclass(frozen=True)
class Measurement:
    """A camera sample: the workpiece centre position, its 3x3 covariance, the validity flag and
    the capture time (s, the image's stamp; None: captured ``delay_steps`` prediction steps before
    the step it is offered at)."""
    position: np.ndarray
    covariance: np.ndarray
    valid: bool = True
    time: float | None = None


@dataclass(frozen=True)
class StepInfo:
    """What happened to the measurement offered to :meth:`DelayedKalmanFilter.step`.

    ``status`` is None (no measurement offered, or one already fused offered again), "accepted",
    "rejected" (gated), "missing" (invalid, malformed, or captured before the filter's first
    update) or "outside" (captured before the history starts or after the next instant: dropped).
    ``update`` holds the innovation for accepted and rejected measurements.
    """
    status: str | None
    update: KalmanUpdate | None = None


_NO_MEASUREMENT = StepInfo(None)


class _Tally:
    """The scalar parts of a FilterState (and the fused measurements and recent NIS) while a step
    changes them."""

    def __init__(self, state: FilterState):
        self.__dict__.update(state.__dict__)

    def state(self, means, covariances, forces, fused, contacts):
        values = dict(self.__dict__)
        values.update(means=means, covariances=covariances, forces=forces, fused=fused,
                      tool_states=contacts[0], force_scales=contacts[1],
                      num_steps=self.num_steps + 1)
        return FilterState(**values)


def _insert(fused, row):
    """The fused rows with ``row`` inserted in time order (the oldest forgotten when full)."""
    times = fused[:, 0]
    used = int(np.count_nonzero(times == times))
    if used < fused.shape[0] and (used == 0 or row[0] > times[used - 1]):
        out = fused.copy()
        out[used] = row
        return out
    rows = np.vstack([fused[:used], row[None, :]])
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    out = np.full_like(fused, np.nan)
    if rows.shape[0] > fused.shape[0]:
        rows = rows[1:]
    out[:rows.shape[0]] = rows
    return out
