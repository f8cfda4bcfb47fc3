"""Multi-rate Kalman observer of the environment with delayed camera measurements (paper Sec. IV-A).

The observer estimates ``x = (x_s, z)``: the static nominal workpiece position ``x_s`` (3 states,
``dx_s/dt = 0``, Eq. 53's extension) and the environment's lumped-mass state ``z = [x1, v1, x2, v2, ...]``
(``[z1, z2] = z[:2]`` for the contact mass), driven by the measured contact force. The camera measures the
workpiece centre ``y = x_s + n z1 + v`` with a covariance supplied per frame (Eq. 54).

The maths lives in plain functions and classes so that it can be tested without Drake:

- :func:`discretize`: exact zero-order-hold discretisation and Van Loan's process noise;
- :func:`chi_square_quantile`: the threshold of the innovation gate;
- :func:`kalman_predict`, :func:`kalman_update`: one prediction, one (gated, Joseph-form) correction;
- :class:`ExtendedEnvironmentModel`: the continuous model ``dx/dt = F x + G f_c + w`` and ``y = H x + v``;
- :class:`DelayedKalmanFilter` and :class:`FilterState`: the multi-rate filter with a short history that
  fuses a delayed measurement exactly as one of the past state and re-propagates it to the present;
- :class:`MultiRateKalmanObserver`: the Drake LeafSystem that wraps them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from scipy.linalg import expm
from scipy.special import gammaincinv

from systems.environment import LumpedMassModel


def discretize(F, G, Qc, period):
    """Exact discretisation of ``dx/dt = F x + G u + w``, ``E[w w^T] = Qc delta(t)``, over ``period``.

    Returns ``(Phi, Gamma, Qd)``: ``Phi = e^{F h}``, ``Gamma = int_0^h e^{F s} ds G`` (zero-order hold on
    u, from the exponential of the augmented matrix ``[[F, G], [0, 0]] h``) and
    ``Qd = int_0^h e^{F s} Qc e^{F^T s} ds`` (Van Loan 1978: exponential of ``[[-F, Qc], [0, F^T]] h``).
    """
    F = np.asarray(F, dtype=float)
    G = np.asarray(G, dtype=float).reshape(F.shape[0], -1)
    Qc = np.asarray(Qc, dtype=float)
    n, m = G.shape
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = F
    augmented[:n, n:] = G
    exponential = expm(augmented * period)
    Phi = exponential[:n, :n]
    Gamma = exponential[:n, n:]
    van_loan = np.zeros((2 * n, 2 * n))
    van_loan[:n, :n] = -F
    van_loan[:n, n:] = Qc
    van_loan[n:, n:] = F.T
    exponential = expm(van_loan * period)
    Qd = Phi @ exponential[:n, n:]
    return Phi, Gamma, 0.5 * (Qd + Qd.T)


def chi_square_quantile(probability, dof):
    """The ``probability`` quantile of the chi-square distribution with ``dof`` degrees of freedom.

    The chi-square CDF is ``P(dof / 2, x / 2)``, P the regularised lower incomplete gamma function, so
    the quantile is ``2 P^-1(dof / 2, probability)``. (scipy.special rather than scipy.stats.chi2.ppf:
    the same value, and scipy.stats takes about half a second longer to import.)
    """
    if not 0.0 < probability < 1.0:
        raise ValueError(f"probability must be in (0, 1), got {probability}")
    if dof <= 0:
        raise ValueError(f"dof must be positive, got {dof}")
    return 2.0 * float(gammaincinv(0.5 * dof, probability))


def kalman_predict(mean, covariance, force, Phi, Gamma, Qd):
    """One prediction step ``x+ = Phi x + Gamma f``, ``P+ = Phi P Phi^T + Qd``."""
    mean = Phi @ mean + Gamma[:, 0] * float(force)
    covariance = Phi @ covariance @ Phi.T + Qd
    return mean, 0.5 * (covariance + covariance.T)


@dataclass(frozen=True)
class KalmanUpdate:
    """Result of :func:`kalman_update`; ``nis`` is the normalised innovation squared ``r^T S^-1 r``."""
    mean: np.ndarray
    covariance: np.ndarray
    innovation: np.ndarray
    innovation_covariance: np.ndarray
    nis: float
    accepted: bool


def kalman_update(mean, covariance, measurement, measurement_covariance, H, gate_threshold=None):
    """Correction with ``y = H x + v``, ``E[v v^T] = R``; rejected when ``nis > gate_threshold``.

    The covariance uses the Joseph form ``(I - K H) P (I - K H)^T + K R K^T``, which stays symmetric
    positive semi-definite in floating point. A rejected measurement returns the prior unchanged.
    """
    R = np.asarray(measurement_covariance, dtype=float)
    innovation = np.asarray(measurement, dtype=float) - H @ mean
    PHt = covariance @ H.T
    S = H @ PHt + R
    S = 0.5 * (S + S.T)
    cholesky = np.linalg.cholesky(S)
    whitened = np.linalg.solve(cholesky, innovation)
    nis = float(whitened @ whitened)
    if gate_threshold is not None and nis > gate_threshold:
        return KalmanUpdate(mean, covariance, innovation, S, nis, False)
    gain = np.linalg.solve(S, PHt.T).T
    posterior_mean = mean + gain @ innovation
    I_KH = np.eye(mean.size) - gain @ H
    posterior = I_KH @ covariance @ I_KH.T + gain @ R @ gain.T
    return KalmanUpdate(posterior_mean, 0.5 * (posterior + posterior.T), innovation, S, nis, True)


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
    from step ``k+1-d+i`` to the next. ``num_steps`` counts the updates done since initialisation.
    """
    means: np.ndarray
    covariances: np.ndarray
    forces: np.ndarray
    num_steps: int = 0
    accepted: int = 0
    rejected: int = 0
    missing: int = 0

    @property
    def mean(self):
        """The prediction for the next instant (the value the observer outputs)."""
        return self.means[-1]

    @property
    def covariance(self):
        return self.covariances[-1]

    @staticmethod
    def vector_size(num_states, delay_steps):
        return (delay_steps + 1) * (num_states + num_states**2) + delay_steps + 4

    def to_vector(self):
        return np.concatenate([self.means.ravel(), self.covariances.ravel(), self.forces,
                               [self.num_steps, self.accepted, self.rejected, self.missing]])

    @classmethod
    def from_vector(cls, vector, num_states, delay_steps):
        n, d = num_states, delay_steps
        vector = np.asarray(vector, dtype=float)
        i = (d + 1) * n
        j = i + (d + 1) * n * n
        means = vector[:i].reshape(d + 1, n).copy()
        covariances = vector[i:j].reshape(d + 1, n, n).copy()
        forces = vector[j:j + d].copy()
        counters = [int(round(value)) for value in vector[j + d:j + d + 4]]
        return cls(means, covariances, forces, *counters)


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
                 gate_threshold=None):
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
        means = state.means.copy()
        covariances = state.covariances.copy()
        accepted, rejected, missing = state.accepted, state.rejected, state.missing
        info = StepInfo(None)
        if measurement is not None:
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
                if update.accepted:
                    accepted += 1
                    means[0], covariances[0] = update.mean, update.covariance
                    for i in range(d):
                        means[i + 1], covariances[i + 1] = self.predict(
                            means[i], covariances[i], state.forces[i])
                else:
                    rejected += 1
                info = StepInfo("accepted" if update.accepted else "rejected", update)
        next_mean, next_covariance = self.predict(means[-1], covariances[-1], force)
        means = np.concatenate([means[1:], next_mean[None, :]])
        covariances = np.concatenate([covariances[1:], next_covariance[None, :, :]])
        forces = np.append(state.forces[1:], float(force)) if d > 0 else state.forces.copy()
        return FilterState(means, covariances, forces, state.num_steps + 1,
                           accepted, rejected, missing), info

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


def _integer_ratio(numerator, denominator):
    """numerator / denominator when it is an integer (to 1e-9 relative), else None."""
    ratio = numerator / denominator
    nearest = round(ratio)
    return int(nearest) if abs(ratio - nearest) <= 1e-9 * max(1.0, abs(ratio)) else None


def _std_vector(name, value, size):
    array = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    if array.size == 1:
        array = np.full(size, array[0])
    if array.size != size or not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise ValueError(f"{name} must be a positive number or {size} positive numbers")
    return array


class MultiRateKalmanObserver(LeafSystem):
    """Multi-rate Kalman observer of the workpiece and its environment mode (paper Eqs. 53-54).

    The model (Sec. IV-A) extends the environment ``m dz2/dt = -k z1 - d z2 + f_c`` (or a lumped-mass
    chain) with the static nominal workpiece position ``x_s``; the camera measures the workpiece centre
    ``x_s + contact_normal * z1`` with the covariance it reports (Eq. 54). The environment parameters
    are those the controller believes (they may be wrong); model errors are covered by the process
    noise: a white force disturbance on the contact mass (``force_noise_density``, N^2 s) and a slow
    random walk of ``x_s`` (``position_random_walk_density``, m^2/s per axis). The discretisation is
    exact for the linear model (zero-order hold on the force, matrix exponential; Van Loan for the noise).

    .. pydrake_system::

        name: MultiRateKalmanObserver
        input_ports:
        - measured_force
        - position_measurement
        - measurement_covariance
        - measurement_valid
        output_ports:
        - environment_state
        - workpiece_position
        - estimated_state
        - measurement_counts
        - capture_position_prediction

    Timing (one periodic discrete update every ``prediction_period``, at t_k = k * prediction_period):

    - At the instants that are integer multiples of ``measurement_period`` the update first reads
      ``position_measurement`` (3, m), ``measurement_covariance`` (9, the row-major 3x3 covariance, m^2)
      and ``measurement_valid`` (1). The sample read at t is the measurement of the workpiece centre at
      ``t - measurement_delay``: it is fused with the estimate kept for that instant and the estimate is
      re-propagated to t through the forces applied since (exact delayed fusion). It is skipped when
      ``measurement_valid < 0.5``, when the covariance is not finite and positive definite, or when the
      capture instant precedes the observer's first update (counted as missing); it is rejected when its
      normalised innovation squared exceeds the chi-square(3) ``gate_probability`` quantile (counted as
      rejected). Rejected measurements do not shrink the covariance, so the gate widens during a run of
      rejections.
    - Then every update predicts one step ahead with the ``measured_force`` (1, N) read at t, held over
      the step.
    - The outputs held over [t_k, t_{k+1}) are the PREDICTION for t_{k+1}: a controller whose discrete
      update also runs at t_{k+1} (and, as Drake's simultaneous updates do, reads the values from before
      the instant) sees the estimate for its own instant. ``environment_state`` is the estimated
      ``[z1, z2]``, ``workpiece_position`` is ``x_s + contact_normal * z1``, ``estimated_state`` the
      whole mean ``[x_s, x1, v1, ...]`` and ``measurement_counts`` ``[accepted, rejected, missing]``.
    - ``capture_position_prediction`` is the predicted workpiece centre at ``t_{k+1} -
      measurement_delay``, given every frame captured before that instant: at a measurement instant
      it is the prior for the frame being read (the capture instant): the search prior for an
      edge tracker that runs just before the measurement instant. A tracker that runs just after
      the capture wants ``workpiece_position`` instead (the prediction for its next step).

    A camera that is sampled and held every ``measurement_period`` (a ZeroOrderHold, RgbdSensorDiscrete)
    and read by this observer at the same instants is seen one measurement period after its capture,
    because the observer reads the value from before the instant: with the paper's 40 ms camera period
    that is a 40 ms delay, ``measurement_delay = measurement_period``.

    Everything (the mean and covariance of the last ``measurement_delay / prediction_period + 1``
    instants, the forces applied since, the counters) lives in the discrete state vector, so contexts
    copy and simulations are deterministic.

    Args:
        mass, stiffness, damping: the environment as modelled: scalars, or equal-length sequences for a
            chain (see :class:`~systems.environment.LumpedMassModel`).
        initial_position: the nominal workpiece centre, the prior mean of ``x_s`` (m).
        contact_normal: unit vector from the tool into the environment (normalised here).
        prediction_period, measurement_period, measurement_delay: s; the measurement period and the
            delay must be integer multiples of the prediction period (the delay may be zero).
        force_noise_density: spectral density of the unmodelled force on the contact mass (N^2 s);
            the default 0.03 minimises the z1 error of the paper's oscillation with d 100% too high
            and 0.2 mm camera noise (a force-sensor noise sigma_f sampled every h adds sigma_f^2 h).
        position_random_walk_density: spectral density of the drift of ``x_s`` (m^2/s per axis).
        velocity_noise_density: adds ``velocity_noise_density * v1^2`` to the force noise density,
            v1 the estimated contact-mass velocity (N^2 s^3 / m^2): an unmodelled damping error
            acts through the velocity, so the filter can trust the model in slow motion (in
            contact) and not in fast motion. 0 keeps the filter linear and time-invariant.
        initial_environment_state: prior mean of the environment state ([z1, z2] or the chain's full
            state; default at rest).
        initial_position_std, initial_displacement_std, initial_velocity_std: prior standard
            deviations of ``x_s`` (per axis, m), of the masses' displacements (m) and velocities (m/s);
            scalars or one value per entry.
        initial_covariance: a full prior covariance that replaces the standard deviations.
        gate_probability: probability of the chi-square(3) gate on the normalised innovation squared
            (0.999: threshold 16.27); None disables gating.
    """

    def __init__(self, mass, stiffness, damping, initial_position, contact_normal=(0.0, 0.0, -1.0),
                 prediction_period=0.004, measurement_period=0.04, measurement_delay=0.04,
                 force_noise_density=0.03, position_random_walk_density=1e-8,
                 velocity_noise_density=0.0, initial_environment_state=None, initial_position_std=0.01,
                 initial_displacement_std=0.03, initial_velocity_std=0.3, initial_covariance=None,
                 gate_probability=0.999):
        super().__init__()
        for name, value in (("prediction_period", prediction_period),
                            ("measurement_period", measurement_period)):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be positive, got {value}")
        if not np.isfinite(measurement_delay) or measurement_delay < 0:
            raise ValueError(f"measurement_delay must be non-negative, got {measurement_delay}")
        measurement_steps = _integer_ratio(measurement_period, prediction_period)
        if measurement_steps is None or measurement_steps < 1:
            raise ValueError(f"measurement_period must be an integer multiple of prediction_period, "
                             f"got {measurement_period} and {prediction_period}")
        delay_steps = _integer_ratio(measurement_delay, prediction_period)
        if delay_steps is None:
            raise ValueError(f"measurement_delay must be an integer multiple of prediction_period, "
                             f"got {measurement_delay} and {prediction_period}")
        if gate_probability is None:
            gate_threshold = None
        elif not 0.0 < gate_probability < 1.0:
            raise ValueError(f"gate_probability must be in (0, 1) or None, got {gate_probability}")
        else:
            gate_threshold = chi_square_quantile(gate_probability, 3)
        position = np.asarray(initial_position, dtype=float).ravel()
        if position.size != 3 or not np.all(np.isfinite(position)):
            raise ValueError(f"initial_position must be a finite 3-vector, got {position.tolist()}")
        model = ExtendedEnvironmentModel(mass, stiffness, damping, contact_normal,
                                         force_noise_density, position_random_walk_density,
                                         velocity_noise_density)
        self._filter = DelayedKalmanFilter(model, prediction_period, delay_steps, gate_threshold)
        self._prediction_period = float(prediction_period)
        self._measurement_steps = measurement_steps
        n = model.num_states
        n_environment = model.environment.num_states

        environment = np.zeros(n_environment)
        if initial_environment_state is not None:
            given = np.asarray(initial_environment_state, dtype=float).ravel()
            if given.size not in (2, n_environment) or not np.all(np.isfinite(given)):
                raise ValueError(f"initial_environment_state must have 2 or {n_environment} finite "
                                 f"entries, got {given.tolist()}")
            environment[:given.size] = given
        mean = np.concatenate([position, environment])
        if initial_covariance is None:
            displacement = _std_vector("initial_displacement_std", initial_displacement_std,
                                       n_environment // 2)
            velocity = _std_vector("initial_velocity_std", initial_velocity_std, n_environment // 2)
            std = np.concatenate([_std_vector("initial_position_std", initial_position_std, 3),
                                  np.column_stack([displacement, velocity]).ravel()])
            covariance = np.diag(std**2)
        else:
            covariance = np.asarray(initial_covariance, dtype=float)
            if covariance.shape != (n, n) or not np.all(np.isfinite(covariance)):
                raise ValueError(f"initial_covariance must be a finite {n}x{n} matrix")
            if not np.allclose(covariance, covariance.T) or np.any(np.linalg.eigvalsh(covariance) <= 0):
                raise ValueError("initial_covariance must be symmetric positive definite")
        self._initial = self._filter.initial_state(mean, covariance)

        self._state_index = self.DeclareDiscreteState(self._initial.to_vector())
        self.DeclarePeriodicDiscreteUpdateEvent(self._prediction_period, 0.0, self._update)
        self._measured_force = self.DeclareVectorInputPort("measured_force", 1)
        self._position_measurement = self.DeclareVectorInputPort("position_measurement", 3)
        self._measurement_covariance = self.DeclareVectorInputPort("measurement_covariance", 9)
        self._measurement_valid = self.DeclareVectorInputPort("measurement_valid", 1)
        state_only = {self.xd_ticket()}
        self._environment_state = self.DeclareVectorOutputPort(
            "environment_state", 2, self._calc_environment_state, prerequisites_of_calc=state_only)
        self._workpiece_position = self.DeclareVectorOutputPort(
            "workpiece_position", 3, self._calc_workpiece_position, prerequisites_of_calc=state_only)
        self._estimated_state = self.DeclareVectorOutputPort(
            "estimated_state", n, self._calc_estimated_state, prerequisites_of_calc=state_only)
        self._measurement_counts = self.DeclareVectorOutputPort(
            "measurement_counts", 3, self._calc_measurement_counts, prerequisites_of_calc=state_only)
        self._capture_position_prediction = self.DeclareVectorOutputPort(
            "capture_position_prediction", 3, self._calc_capture_position_prediction,
            prerequisites_of_calc=state_only)

    # Ports.
    def get_measured_force_input_port(self):
        return self._measured_force

    def get_position_measurement_input_port(self):
        return self._position_measurement

    def get_measurement_covariance_input_port(self):
        return self._measurement_covariance

    def get_measurement_valid_input_port(self):
        return self._measurement_valid

    def get_environment_state_output_port(self):
        return self._environment_state

    def get_workpiece_position_output_port(self):
        return self._workpiece_position

    def get_estimated_state_output_port(self):
        return self._estimated_state

    def get_measurement_counts_output_port(self):
        return self._measurement_counts

    def get_capture_position_prediction_output_port(self):
        return self._capture_position_prediction

    # Plain-Python pieces and context accessors.
    @property
    def filter(self) -> DelayedKalmanFilter:
        return self._filter

    @property
    def model(self) -> ExtendedEnvironmentModel:
        return self._filter.model

    def filter_state(self, context) -> FilterState:
        vector = context.get_discrete_state(self._state_index).get_value()
        return FilterState.from_vector(vector, self._filter.num_states, self._filter.delay_steps)

    def estimate(self, context):
        """(mean, covariance) of the held prediction, state ``[x_s, x1, v1, ...]``."""
        state = self.filter_state(context)
        return state.mean.copy(), state.covariance.copy()

    def accepted_measurements(self, context):
        return self.filter_state(context).accepted

    def rejected_measurements(self, context):
        return self.filter_state(context).rejected

    def missing_measurements(self, context):
        return self.filter_state(context).missing

    def set_initial_estimate(self, context, mean, covariance=None):
        """Restarts the filter in ``context`` from a prior (full state ``[x_s, x1, v1, ...]``); the
        covariance defaults to the constructor's prior. Clears the history and the counters."""
        if covariance is None:
            covariance = self._initial.covariance
        state = self._filter.initial_state(mean, covariance)
        context.SetDiscreteState(self._state_index, state.to_vector())

    def _update(self, context, discrete_state):
        state = self.filter_state(context)
        step = int(round(context.get_time() / self._prediction_period))
        measurement = None
        if step % self._measurement_steps == 0:
            measurement = Measurement(
                self._position_measurement.Eval(context),
                self._measurement_covariance.Eval(context),
                bool(self._measurement_valid.Eval(context)[0] >= 0.5))
        force = self._measured_force.Eval(context)[0]
        state, _ = self._filter.step(state, force, measurement)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(state.to_vector())
        return EventStatus.Succeeded()

    def _calc_environment_state(self, context, output: BasicVector):
        vector = context.get_discrete_state(self._state_index).get_value()
        n, d = self._filter.num_states, self._filter.delay_steps
        output.SetFromVector(vector[d * n + 3:d * n + 5])

    def _calc_workpiece_position(self, context, output: BasicVector):
        vector = context.get_discrete_state(self._state_index).get_value()
        n, d = self._filter.num_states, self._filter.delay_steps
        output.SetFromVector(self.model.workpiece_position(vector[d * n:(d + 1) * n]))

    def _calc_estimated_state(self, context, output: BasicVector):
        vector = context.get_discrete_state(self._state_index).get_value()
        n, d = self._filter.num_states, self._filter.delay_steps
        output.SetFromVector(vector[d * n:(d + 1) * n])

    def _calc_measurement_counts(self, context, output: BasicVector):
        vector = context.get_discrete_state(self._state_index).get_value()
        output.SetFromVector(vector[-3:])

    def _calc_capture_position_prediction(self, context, output: BasicVector):
        vector = context.get_discrete_state(self._state_index).get_value()
        n = self._filter.num_states
        output.SetFromVector(self.model.workpiece_position(vector[:n]))
