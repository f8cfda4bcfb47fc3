"""The observer's model with the real cell's extra states (options beyond the paper): the force
sensor as a measurement in contact, through the model's contact law and a learned compliance
scale, and the camera's clock offset as a state.

The force sensor has no delay. In contact its reading ``f`` says where the box is: the
penetration ``delta = z3 - z1`` is that of the model's contact law for ``f``,
``delta = s Psi_m^-1(f)``, where ``s`` (a state, prior 1) scales the model's compliance to the
true one (the paper's model contact is 100 % too stiff: s near 2). So a reading is the measurement
``z3 = z1 + s Psi_m^-1(f) + v`` of the state, the tool's position ``z3`` known; ``v`` is the
contact model's error: an absolute part and a part relative to the penetration (a smoothed model
is not a scaled copy of the true law at every force). A reading of no contact while the estimate
presses says the box is farther than the estimate: ``z1 >= z3 - s Psi_m^-1(threshold)``, fused as
that equality when the estimate breaks it.

A clock that stamps every frame ``c`` late (``stamp = capture + c``) makes the frames
measurements of the box at ``stamp - c``. With ``c`` a state the filter fuses each frame at its
stamp less the estimate ``c_lin`` it had when the frame came, and keeps the remaining error in its
Jacobian: the frame sees the box at ``t_f + (c_lin - c)``, ``y = x_s + n (z1 + z2 (c_lin - c))``.
Before contact nothing separates the offset from the oscillation's phase (the prior holds it); in
contact the force sensor measures the same z1 with no delay, and the offset is observable, as a
camera-IMU time offset is in visual-inertial estimators.

Both extra states are constants with an optional random walk, appended after the base model's
state and held with its parameters (a push must not move them).
"""

from __future__ import annotations

import numpy as np

# The indices of z1 and z2 in every base model's state (after x_s).
Z1, Z2 = 3, 4


class AugmentedEnvironmentModel:
    """A base model (:class:`~active_damping.systems.estimation.environment_model.ExtendedEnvironmentModel`
    or :class:`~active_damping.systems.estimation.adaptive_model.AdaptiveEnvironmentModel`) with
    the compliance scale ``s`` (when given ``contact_model``), the clock offset ``c`` (with
    ``clock_offset``) and the disturbance ``w`` (with ``disturbance_std``) appended to its state.

    Args:
        base: the model of the box.
        contact_model: the model's contact law (``inverse``, ``force_derivative``); None: no
            force measurement.
        contact_scale_std: the prior standard deviation of ``s`` (prior mean 1).
        contact_noise: the absolute error of the contact model's penetration (m, one sigma).
        contact_error: its error relative to the penetration (one sigma).
        force_noise: the force sensor's noise (N, one sigma).
        contact_threshold: readings above it are contact (N); at or below, no contact.
        clock_offset: estimate the camera's clock offset.
        clock_offset_std: its prior standard deviation (s; prior mean 0).
        clock_offset_walk: its random walk (s^2 per s).
        clock_offset_limit: the estimate is kept within +- this (s).
        disturbance_std: with a force reading, a force on the box the model does not know
            (N; the standard deviation a reading outside the gate gives it); None: no such
            state.
        disturbance_time: the disturbance's decay time (s).
        scale_bounds: ``s`` is kept within these.
    """

    def __init__(self, base, contact_model=None, contact_scale_std=1.0,
                 contact_noise=1e-4, contact_error=0.3, force_noise=0.0, contact_threshold=1.0,
                 clock_offset=False, clock_offset_std=0.02, clock_offset_walk=0.0,
                 clock_offset_limit=0.05, disturbance_std=None, disturbance_time=0.1,
                 scale_bounds=(0.2, 5.0)):
        self.base = base
        self.contact_model = contact_model
        # The environment's positions and velocities after x_s: a chain's, or the adaptive
        # model's z1 and z2.
        chain = getattr(base, "environment", None)
        self._motion_states = 2 if chain is None else chain.num_states
        nb = self.base_states = base.num_states
        index = nb
        self.scale_index = self.clock_index = None
        priors, walks = [], []
        if contact_model is not None:
            self.scale_index = index
            index += 1
            priors.append((1.0, contact_scale_std))
            walks.append(0.0)
        if clock_offset:
            self.clock_index = index
            index += 1
            priors.append((0.0, clock_offset_std))
            walks.append(clock_offset_walk)
        # A force on the box that the model does not know (N, the push of a person or a part),
        # zero and certain until a force reading says the estimate is wrong (widen_disturbance),
        # then learned, and decaying to zero with disturbance_time: a push is brief.
        self.disturbance_index = None
        if disturbance_std is not None:
            self.disturbance_index = index
            index += 1
            priors.append((0.0, 0.0))
            walks.append(0.0)
        self.disturbance_std = None if disturbance_std is None else float(disturbance_std)
        self.disturbance_time = float(disturbance_time)
        self._decay_period = self._decay_value = None
        # The model law's penetration and slope at the readings seen lately (a reading is fused
        # again at every re-propagation of the history).
        self._penetrations = {}
        self.num_states = index
        priors = np.array(priors, dtype=float).reshape(-1, 2)
        self._prior_mean, self._prior_variance = priors[:, 0], priors[:, 1] ** 2
        self._walks = np.diag(walks) if walks else np.zeros((0, 0))
        self._walking = bool(np.any(self._walks))
        self.contact_normal = base.contact_normal
        self.contact_noise = float(contact_noise)
        self.contact_error = float(contact_error)
        self.force_noise = float(force_noise)
        self.contact_threshold = float(contact_threshold)
        self.clock_offset_limit = float(clock_offset_limit)
        self.scale_bounds = tuple(map(float, scale_bounds))
        # The parameters an adaptation hold holds: the base's (m, k, d). The compliance scale and
        # the clock offset are learned in contact, where a force reading outside the gate is
        # also what a first contact with them still unknown gives: holding them then would
        # keep them unknown.
        self.parameter_states = base.parameter_states
        self.H = np.zeros((3, index))
        self.H[:, :nb] = base.H
        self._threshold_penetration = (None if contact_model is None else
                                       float(contact_model.inverse(self.contact_threshold)))
        if contact_model is not None:
            self._force_row = np.zeros(index)
            self._force_row[Z1] = 1.0
            self._lost_row = self._force_row.copy()

    @property
    def measures_force(self):
        return self.contact_model is not None

    @property
    def environment(self):
        return self.base.environment

    def workpiece_position(self, mean):
        return self.base.workpiece_position(mean)

    def initial_mean(self, position, environment):
        return np.concatenate([self.base.initial_mean(position, environment), self._prior_mean])

    def initial_covariance(self, covariance):
        nb = self.base_states
        P = np.zeros((self.num_states, self.num_states))
        P[:nb, :nb] = self.base.initial_covariance(covariance)
        P[nb:, nb:] = np.diag(self._prior_variance)
        return P

    def environment_parameters(self, mean):
        return self.base.environment_parameters(mean[:self.base_states])

    def constrain(self, means):
        nb = self.base_states
        means = np.array(means, dtype=float)
        means[..., :nb] = self.base.constrain(means[..., :nb])
        if means.ndim == 1:
            if self.scale_index is not None:
                low, high = self.scale_bounds
                means[self.scale_index] = min(max(means[self.scale_index], low), high)
            if self.clock_index is not None:
                limit = self.clock_offset_limit
                means[self.clock_index] = min(max(means[self.clock_index], -limit), limit)
            return means
        if self.scale_index is not None:
            means[..., self.scale_index] = np.clip(means[..., self.scale_index],
                                                   *self.scale_bounds)
        if self.clock_index is not None:
            limit = self.clock_offset_limit
            means[..., self.clock_index] = np.clip(means[..., self.clock_index], -limit, limit)
        return means

    def inflate_state(self, covariance, scale, motion_only=False):
        """The base's inflation of its state (the extra states, like its parameters, kept)."""
        nb = self.base_states
        root = np.ones(self.num_states)
        root[:nb] = np.sqrt(np.diag(self.base.inflate_state(np.eye(nb), scale, motion_only)))
        return covariance * np.outer(root, root)

    def widen_motion(self, covariance, scale):
        """The covariance with the box's motion widened by ``scale`` (D P D with D = sqrt(scale)
        on the environment's positions and velocities, 1 elsewhere): x_s, the parameters and the
        extra states kept, as a force reading outside the gate asks."""
        root = np.ones(self.num_states)
        root[Z1:Z1 + self._motion_states] = np.sqrt(scale)
        return covariance * np.outer(root, root)

    def predict(self, mean, covariance, force, period):
        """The base's prediction (driven by the force and the disturbance); the compliance scale
        and the clock offset constant (with their random walk), the disturbance decaying; their
        covariance with the base's state carried through its transition."""
        nb = self.base_states
        w = self.disturbance_index
        disturbance = 0.0 if w is None else float(mean[w])
        base_mean, base_covariance, cross, gamma = self.base.predict_with_cross(
            mean[:nb], covariance[:nb, :nb], float(force) + disturbance, period,
            covariance[:nb, nb:])
        new_mean = mean.copy()
        new_mean[:nb] = base_mean
        P = np.empty_like(covariance)
        extra = (covariance[nb:, nb:] + self._walks * period if self._walking
                 else covariance[nb:, nb:].copy())
        if w is not None and (disturbance or covariance[w].any()):
            # The transition's column of the disturbance: the force's input column, and the
            # decay on its own row. (A disturbance known to be zero, as until a reading falls
            # outside the gate, adds nothing: skipped.)
            j = w - nb
            column = cross[:, j].copy()
            gamma_column = gamma[:, None] * column[None, :]
            base_covariance = (base_covariance + gamma_column + gamma_column.T
                               + covariance[w, w] * (gamma[:, None] * gamma[None, :]))
            cross = cross + gamma[:, None] * covariance[w, nb:][None, :]
            decay = self._decay(period)
            new_mean[w] = disturbance * decay
            cross[:, j] *= decay
            extra[j, :] *= decay
            extra[:, j] *= decay
            base_covariance = 0.5 * (base_covariance + base_covariance.T)
        P[:nb, :nb] = base_covariance
        P[:nb, nb:] = cross
        P[nb:, :nb] = cross.T
        P[nb:, nb:] = extra
        return new_mean, P

    def _decay(self, period):
        if period != self._decay_period:
            self._decay_period, self._decay_value = period, np.exp(-period / self.disturbance_time)
        return self._decay_value

    def widen_disturbance(self, covariance):
        """The covariance with the disturbance uncertain again (disturbance_std, uncorrelated):
        a force reading has said the box is not where the estimate has it."""
        w = self.disturbance_index
        if w is None:
            return covariance
        covariance = covariance.copy()
        covariance[w, :] = 0.0
        covariance[:, w] = 0.0
        covariance[w, w] = self.disturbance_std ** 2
        return covariance

    def disturbance(self, mean):
        """The estimated disturbance (N; 0 when not estimated)."""
        return 0.0 if self.disturbance_index is None else float(mean[self.disturbance_index])

    def clock_offset(self, mean):
        """The estimated clock offset (s; 0 when not estimated)."""
        return 0.0 if self.clock_index is None else float(mean[self.clock_index])

    def contact_scale(self, mean):
        """The estimated compliance scale (1 when not estimated)."""
        return 1.0 if self.scale_index is None else float(mean[self.scale_index])

    def camera(self, mean, linearised_offset):
        """(H, predicted) of a frame fused at its stamp less ``linearised_offset``: the Jacobian
        and the predicted centre (None: ``H @ mean``, no clock state)."""
        if self.clock_index is None:
            return self.H, None
        normal = self.contact_normal
        lag = linearised_offset - mean[self.clock_index]
        H = self.H.copy()
        H[:, Z2] += normal * lag
        H[:, self.clock_index] = -normal * mean[Z2]
        predicted = mean[:3] + normal * (mean[Z1] + mean[Z2] * lag)
        return H, predicted

    def _penetration(self, force):
        """(Psi_m^-1(force), dPsi_m/ddelta there) of the model's law, remembered."""
        cached = self._penetrations.get(force)
        if cached is None:
            if len(self._penetrations) >= 512:
                self._penetrations.clear()
            model = self.contact_model
            penetration = float(model.inverse(force))
            cached = (penetration, float(model.force_derivative(penetration)) if self.force_noise
                      else None)
            self._penetrations[force] = cached
        return cached

    def motion_part(self, H):
        """A force reading's Jacobian without its compliance-scale entry: the reading's
        variance as if the scale were known."""
        H = H.copy()
        H[self.scale_index] = 0.0
        return H

    def force_measurement(self, mean, force, tool_position):
        """What a force reading says about the state: (H, predicted, measured, variance, kind),
        kind "contact" (a reading above the threshold) or "lost" (none, while the estimate
        presses), or None (no contact, and none estimated)."""
        s = float(mean[self.scale_index])
        z1 = float(mean[Z1])
        if force > self.contact_threshold:
            penetration, slope = self._penetration(force)
            H = self._force_row.copy()
            H[self.scale_index] = penetration
            variance = (self.contact_noise ** 2 + (self.contact_error * s * penetration) ** 2)
            if self.force_noise:
                variance += (s * self.force_noise / slope) ** 2
            return H, z1 + s * penetration, tool_position, variance, "contact"
        bound = tool_position - s * self._threshold_penetration
        if z1 >= bound:
            return None
        return self._lost_row, z1, bound, self.contact_noise ** 2, "lost"
