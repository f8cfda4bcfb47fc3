"""How :class:`~active_damping.systems.estimation.delayed_filter.DelayedKalmanFilter` takes the
camera back after a run of gated frames (a mixin of it): which far frames it may take (along the
contact normal, pointing the way the last gated one did) and the covariance inflation that lets
a frame through the gate (of the box's state alone, or of its motion alone, with the adaptation
hold)."""

from __future__ import annotations

import numpy as np

from active_damping.systems.estimation.kalman import kalman_update


class Reacquisition:
    """The re-acquisition part of the filter: it uses the filter's ``model``, ``gate_threshold``,
    ``adaptation_hold``, ``reacquire_alignment`` and ``model_camera`` (set in its constructor)."""

    def along_normal(self, innovation):
        """Whether an innovation lies within about 15 degrees of the contact normal (its part
        across the normal at most a quarter of it): the box moved, as a push moves it; a tracker
        outlier points anywhere (3 % of random directions pass)."""
        normal = self.model.contact_normal
        along = float(innovation @ normal)
        across = np.linalg.norm(innovation - along * normal)
        return bool(across <= 0.25 * abs(along))

    def aligned_with(self, innovation, previous):
        """Whether a re-acquisition may take a frame far from the estimate (NIS above FAR):
        always, or with ``reacquire_alignment`` only when its innovation points the way the last
        gated one did (the cosine of the angle between them at least that), as the frames after
        a push do, and random outliers rarely (5 % of pairs at 0.9)."""
        if self.reacquire_alignment is None:
            return True
        if not np.all(np.isfinite(previous)):
            return False
        norms = np.linalg.norm(innovation) * np.linalg.norm(previous)
        return bool(norms > 0.0 and float(innovation @ previous) >= self.reacquire_alignment
                    * norms)

    def _inflated(self, covariance, scale, motion=False, held=True):
        if self.adaptation_hold is not None and held:
            return self.model.inflate_state(covariance, scale, motion)
        return covariance * scale

    def _reacquire(self, mean, covariance, position, R, held=None, motion=False,
                   offset_estimate=0.0, teaches=True):
        """After ``reacquire_after`` gated measurements in a row: the prior covariance doubled
        until the measurement passes the gate, then fused (covariance inflation), so the gate can
        reject outliers but cannot lock the camera out of an estimate that has drifted. With the
        adaptation hold only the state's uncertainty is inflated and the parameters are held;
        with ``motion``, only the box's motion, or, when that cannot explain the frame within a
        2^16-fold variance, its rest position too. Returns the (accepted) update, the inflation
        and whether it was the motion's alone."""
        H, predicted = self.model_camera(mean, offset_estimate, teaches)
        scale = 1.0
        while scale < 1e8:
            scale *= 2.0
            if motion and scale > 2.0 ** 16:
                # The box's motion cannot explain the frame (it is off across the normal): its
                # rest position may, as for any re-acquisition.
                return self._reacquire(mean, covariance, position, R, held, False,
                                       offset_estimate, teaches)
            update = kalman_update(mean, self._inflated(covariance, scale, motion,
                                                        held is not None), position, R,
                                   H, self.gate_threshold, self._frozen(held, teaches), predicted)
            if update.accepted:
                return update, scale, motion
        return kalman_update(mean, self._inflated(covariance, scale, motion, held is not None),
                             position, R, H, None, self._frozen(held, teaches), predicted), scale, motion
