"""The observer's model and its multi-rate filter with delayed camera measurements (paper Sec. IV-A).

The observer estimates ``x = (x_s, z)``: the static nominal workpiece position ``x_s`` (3 states,
``dx_s/dt = 0``, Eq. 53's extension) and the environment's lumped-mass state ``z = [x1, v1, x2, v2, ...]``
(``[z1, z2] = z[:2]`` for the contact mass), driven by the measured contact force. The camera measures the
workpiece centre ``y = x_s + n z1 + v`` with a covariance supplied per frame (Eq. 54).

Plain Python, so that it can be tested without Drake:

- :class:`ExtendedEnvironmentModel`: the continuous model ``dx/dt = F x + G f_c + w`` and ``y = H x + v``;
- :class:`DelayedKalmanFilter` and :class:`FilterState`: the multi-rate filter with a short history that
  fuses a delayed measurement exactly as one of the past state and re-propagates it to the present;
- :class:`Measurement`, :class:`StepInfo`: a camera sample offered to the filter and what became of it.

The prediction and correction steps themselves are those of :mod:`systems.kalman`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from systems.environment import LumpedMassModel
from systems.kalman import KalmanUpdate, discretize, kalman_predict, kalman_update


def _as_parameter_array(name, value):
    array = np.atleast_1d(np.asarray(value, dtype=float))
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"{name} must be a number or a non-empty sequence of numbers")
    return array


class ExtendedEnvironmentModel:
    """The observer's continuous model: static workpiece position plus a lumped-mass environment.

    State ``x = [x_s (3), x1, v1, x2, v2, ...]``; ``dx/dt = F x + G (f_c + w_f) + [w_s; 0]`` with
    ``E[w_f w_f^T] = (force_noise_density + velocity_noise_density v1^2) delta(t)`` (N^2 s, an
    unmodelled force on the contact mass; the velocity-dependent part stands for an error in the
    modelled damping, whose force grows with the speed) and
    ``E[w_s w_s^T] = position_random_walk_density I_3 delta(t)`` (m^2/s, a slow drift of ``x_s``).
    The camera sees ``y = H x = x_s + n x1``. ``mass``, ``stiffness`` and ``damping`` are scalars (the
    paper's single mass) or equal-length sequences (a :class:`LumpedMassModel` chain).
    """

    def __init__(self, mass, stiffness, damping, contact_normal=(0.0, 0.0, -1.0),
                 force_noise_density=0.03, position_random_walk_density=1e-8,
                 velocity_noise_density=0.0):
        masses = _as_parameter_array("mass", mass)
        stiffnesses = _as_parameter_array("stiffness", stiffness)
        dampings = _as_parameter_array("damping", damping)
        for name, array, allow_zero in (("mass", masses, False), ("stiffness", stiffnesses, False),
                                        ("damping", dampings, True)):
            if not np.all(np.isfinite(array)) or np.any(array < 0) or (
                    not allow_zero and np.any(array == 0)):
                kind = "non-negative" if allow_zero else "positive"
                raise ValueError(f"{name} must be finite and {kind}, got {array.tolist()}")
        if not masses.size == stiffnesses.size == dampings.size:
            raise ValueError(f"mass, stiffness and damping must have the same length, got "
                             f"{masses.size}, {stiffnesses.size}, {dampings.size}")
        normal = np.asarray(contact_normal, dtype=float).ravel()
        if normal.size != 3 or not np.all(np.isfinite(normal)) or np.linalg.norm(normal) < 1e-9:
            raise ValueError(f"contact_normal must be a non-zero 3-vector, got {normal.tolist()}")
        for name, value in (("force_noise_density", force_noise_density),
                            ("position_random_walk_density", position_random_walk_density),
                            ("velocity_noise_density", velocity_noise_density)):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be finite and non-negative, got {value}")
        self.environment = LumpedMassModel(masses, stiffnesses, dampings)
        self.contact_normal = normal / np.linalg.norm(normal)
        self.force_noise_density = float(force_noise_density)
        self.position_random_walk_density = float(position_random_walk_density)
        self.velocity_noise_density = float(velocity_noise_density)
        n = self.num_states
        self.F = np.zeros((n, n))
        self.F[3:, 3:] = self.environment.A
        self.G = np.zeros((n, 1))
        self.G[3:, :] = self.environment.B
        self.Qc_force = self.G @ self.G.T
        self.Qc_walk = np.zeros((n, n))
        self.Qc_walk[:3, :3] = self.position_random_walk_density * np.eye(3)
        self.Qc = self.force_noise_density * self.Qc_force + self.Qc_walk
        self.H = np.zeros((3, n))
        self.H[:, :3] = np.eye(3)
        self.H[:, 3] = self.contact_normal

    @property
    def num_states(self):
        return 3 + self.environment.num_states

    def workpiece_position(self, mean):
        """``x_s + n z1`` for a state (mean) vector."""
        return mean[:3] + self.contact_normal * mean[3]

    def initial_mean(self, position, environment):
        """The prior mean for the workpiece at ``position`` and the environment state."""
        return np.concatenate([position, environment])

    def initial_covariance(self, covariance):
        return covariance

    def constrain(self, means):
        return means

    def environment_parameters(self, mean):
        """(m, k, d) of the contact mass: the model's, which this filter does not learn."""
        model = self.environment
        return np.array([model.masses[0], model.stiffnesses[0], model.dampings[0]])

    def force_noise_at(self, mean):
        """The force noise density (N^2 s) at a state estimate: the constant part plus the
        velocity-dependent one."""
        return self.force_noise_density + self.velocity_noise_density * float(mean[4]) ** 2


@dataclass
class FilterState:
    """Everything the multi-rate filter remembers; packs into one flat vector for a Drake context.

    ``means[i]``, ``covariances[i]`` (i = 0..d) are the estimates of the steps ``k+1-d+i`` after the
    update at step k: the last one is the prediction for the next instant, the earlier ones the history
    kept for the delayed measurements (d = delay in prediction steps). ``forces[i]`` is the force applied
    from step ``k+1-d+i`` to the next. ``num_steps`` counts the updates done since initialisation;
    ``consecutive_rejected`` the gated measurements since the last accepted one, ``reacquired`` the
    measurements fused after re-acquisition, ``nis`` the normalised innovation squared of the last
    measurement that reached the gate (NaN before the first).
    """
    means: np.ndarray
    covariances: np.ndarray
    forces: np.ndarray
    num_steps: int = 0
    accepted: int = 0
    rejected: int = 0
    missing: int = 0
    consecutive_rejected: int = 0
    reacquired: int = 0
    nis: float = float("nan")

    @property
    def mean(self):
        """The prediction for the next instant (the value the observer outputs)."""
        return self.means[-1]

    @property
    def covariance(self):
        return self.covariances[-1]

    # Packed after the forces; the last three are the accepted, rejected and missing counts.
    _SCALARS = 7

    @staticmethod
    def vector_size(num_states, delay_steps):
        return (delay_steps + 1) * (num_states + num_states**2) + delay_steps + FilterState._SCALARS

    def to_vector(self):
        return np.concatenate([self.means.ravel(), self.covariances.ravel(), self.forces,
                               [self.nis, self.consecutive_rejected, self.reacquired,
                                self.num_steps, self.accepted, self.rejected, self.missing]])

    @staticmethod
    def packed_mean(vector, num_states, delay_steps, index=-1):
        """``means[index]`` (the prediction by default; 0: the oldest in the history) read from a
        :meth:`to_vector` vector without unpacking the rest (for output ports)."""
        row = index % (delay_steps + 1)
        return vector[row * num_states:(row + 1) * num_states]

    @staticmethod
    def packed_nis(vector):
        """``nis`` read from a :meth:`to_vector` vector."""
        return vector[-FilterState._SCALARS]

    @staticmethod
    def packed_counts(vector):
        """[accepted, rejected, missing] read from a :meth:`to_vector` vector."""
        return vector[-3:]

    @classmethod
    def from_vector(cls, vector, num_states, delay_steps):
        n, d = num_states, delay_steps
        vector = np.asarray(vector, dtype=float)
        i = (d + 1) * n
        j = i + (d + 1) * n * n
        means = vector[:i].reshape(d + 1, n).copy()
        covariances = vector[i:j].reshape(d + 1, n, n).copy()
        forces = vector[j:j + d].copy()
        nis, consecutive, reacquired, *counters = vector[j + d:j + d + FilterState._SCALARS]
        counters = [int(round(value)) for value in counters]
        return cls(means, covariances, forces, *counters, int(round(consecutive)),
                   int(round(reacquired)), float(nis))


@dataclass(frozen=True)
class Measurement:
    """A camera sample: the workpiece centre position, its 3x3 covariance and the validity flag."""
    position: np.ndarray
    covariance: np.ndarray
    valid: bool = True


@dataclass(frozen=True)
class StepInfo:
    """What happened to the measurement offered to :meth:`DelayedKalmanFilter.step`.

    ``status`` is None (no measurement offered), "accepted", "rejected" (gated) or "missing" (invalid,
    malformed, or captured before the filter's history starts). ``update`` holds the innovation for
    accepted and rejected measurements.
    """
    status: str | None
    update: KalmanUpdate | None = None


_NO_MEASUREMENT = StepInfo(None)


class DelayedKalmanFilter:
    """Kalman filter predicted every ``prediction_period`` with the applied force, corrected by
    measurements that arrive ``delay_steps`` prediction steps after their capture.

    A measurement offered at step k is one of the state at step ``k - delay_steps``. It is fused with
    the estimate kept for that step (which already contains every earlier-captured measurement) and the
    estimate is re-propagated through the stored forces to step k, overwriting the history so that the
    next delayed measurement again meets an estimate that contains all earlier captures. The result
    equals, to rounding, a Kalman filter that had each measurement at its capture time and only the
    measurements that had arrived.
    """

    def __init__(self, model: ExtendedEnvironmentModel, prediction_period, delay_steps=0,
                 gate_threshold=None, reacquire_after=None):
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
        n, d = self.num_states, self.delay_steps
        mean = np.asarray(mean, dtype=float).ravel()
        covariance = np.asarray(covariance, dtype=float)
        if mean.shape != (n,):
            raise ValueError(f"mean must have {n} entries, got {mean.size}")
        if covariance.shape != (n, n):
            raise ValueError(f"covariance must be {n}x{n}, got shape {covariance.shape}")
        return FilterState(np.tile(mean, (d + 1, 1)), np.tile(covariance, (d + 1, 1, 1)),
                           np.zeros(d))

    def predict(self, mean, covariance, force):
        if self._model_predicts:
            return self.model.predict(mean, covariance, force, self.prediction_period)
        if self.model.velocity_noise_density == 0.0:
            Qd = self.Qd
        else:
            Qd = self.model.force_noise_at(mean) * self._Qd_force + self._Qd_walk
        return kalman_predict(mean, covariance, force, self.Phi, self.Gamma, Qd)

    def step(self, state: FilterState, force, measurement: Measurement | None = None):
        """One prediction period: the (delayed) measurement update if one is offered, then the
        prediction with ``force``. Returns the new FilterState (the input is not modified) and a
        StepInfo."""
        d = self.delay_steps
        # Without a measurement only the newest prediction is new: the history is not copied.
        means, covariances = state.means, state.covariances
        accepted, rejected, missing = state.accepted, state.rejected, state.missing
        consecutive, reacquired, nis = state.consecutive_rejected, state.reacquired, state.nis
        info = _NO_MEASUREMENT
        if measurement is not None:
            means = means.copy()
            covariances = covariances.copy()
            R = _checked_covariance(measurement.covariance)
            position = np.asarray(measurement.position, dtype=float).ravel()
            usable = (measurement.valid and R is not None and position.size == 3
                      and np.all(np.isfinite(position)) and state.num_steps >= d)
            if not usable:
                missing += 1
                info = StepInfo("missing")
            else:
                update = kalman_update(means[0], covariances[0], position, R, self.model.H,
                                       self.gate_threshold)
                nis = update.nis
                if (not update.accepted and self.reacquire_after is not None
                        and consecutive >= self.reacquire_after):
                    update = self._reacquire(means[0], covariances[0], position, R)
                    reacquired += 1
                if update.accepted:
                    accepted += 1
                    consecutive = 0
                    means[0] = self.model.constrain(update.mean)
                    covariances[0] = update.covariance
                    for i in range(d):
                        means[i + 1], covariances[i + 1] = self.predict(
                            means[i], covariances[i], state.forces[i])
                else:
                    rejected += 1
                    consecutive += 1
                info = StepInfo("accepted" if update.accepted else "rejected", update)
        next_mean, next_covariance = self.predict(means[-1], covariances[-1], force)
        means = np.concatenate((means[1:], next_mean[None, :]))
        covariances = np.concatenate((covariances[1:], next_covariance[None, :, :]))
        forces = (np.concatenate((state.forces[1:], (float(force),))) if d > 0
                  else state.forces.copy())
        return FilterState(means, covariances, forces, state.num_steps + 1, accepted, rejected,
                           missing, consecutive, reacquired, nis), info

    def _reacquire(self, mean, covariance, position, R):
        """After ``reacquire_after`` gated measurements in a row: the prior covariance doubled
        until the measurement passes the gate, then fused (covariance inflation), so the gate can
        reject outliers but cannot lock the camera out of an estimate that has drifted. Returns
        the (accepted) update."""
        scale = 1.0
        while scale < 1e8:
            scale *= 2.0
            update = kalman_update(mean, covariance * scale, position, R, self.model.H,
                                   self.gate_threshold)
            if update.accepted:
                return update
        return kalman_update(mean, covariance * scale, position, R, self.model.H, None)

    def run(self, state: FilterState, forces, measurements):
        """:meth:`step` over a sequence: ``forces[k]`` and ``measurements[k]`` (None: no frame)
        at step k. Returns the predictions' means (K x n) and covariances (K x n x n), the
        StepInfos and the final FilterState."""
        means, covariances, infos = [], [], []
        for force, measurement in zip(forces, measurements):
            state, info = self.step(state, force, measurement)
            means.append(state.mean)
            covariances.append(state.covariance)
            infos.append(info)
        return np.array(means), np.array(covariances), infos, state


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
