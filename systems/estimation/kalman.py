"""Linear Kalman filter numerics of the observer (paper Sec. IV-A), numpy and scipy only:

- :func:`discretize`: exact zero-order-hold discretisation and Van Loan's process noise;
- :func:`kalman_predict`, :func:`kalman_update`: one prediction, one (gated, Joseph-form) correction;
- :func:`chi_square_quantile`: the threshold of the innovation gate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.special import gammaincinv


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


def kalman_update(mean, covariance, measurement, measurement_covariance, H, gate_threshold=None,
                  frozen=None, predicted=None):
    """Correction with ``y = H x + v``, ``E[v v^T] = R``; rejected when ``nis > gate_threshold``.
    ``predicted`` (default ``H @ mean``) is the measurement predicted at the mean, for a
    measurement function linearised there (an extended Kalman filter's ``h(x)``, ``H`` its
    Jacobian).

    The covariance uses the Joseph form ``(I - K H) P (I - K H)^T + K R K^T``, which stays symmetric
    positive semi-definite in floating point, and is right for any gain. ``frozen`` (an index or a
    slice of the state) zeroes those rows of the gain: the states it names keep their mean and the
    covariance stays consistent (a "consider" update). A rejected measurement returns the prior
    unchanged (so is one whose innovation covariance is not positive definite: NIS infinite).
    """
    R = np.asarray(measurement_covariance, dtype=float)
    innovation = np.asarray(measurement, dtype=float) - (H @ mean if predicted is None
                                                         else predicted)
    PHt = covariance @ H.T
    S = H @ PHt + R
    S = 0.5 * (S + S.T)
    try:
        cholesky = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        # A prior that has lost its positive definiteness to rounding: no test is possible, so
        # the measurement is not fused.
        return KalmanUpdate(mean, covariance, innovation, S, float("inf"), False)
    whitened = np.linalg.solve(cholesky, innovation)
    nis = float(whitened @ whitened)
    if gate_threshold is not None and not nis <= gate_threshold:     # NaN too
        return KalmanUpdate(mean, covariance, innovation, S, nis, False)
    gain = np.linalg.solve(S, PHt.T).T
    if frozen is not None:
        gain[frozen] = 0.0
    posterior_mean = mean + gain @ innovation
    I_KH = np.eye(mean.size) - gain @ H
    posterior = I_KH @ covariance @ I_KH.T + gain @ R @ gain.T
    return KalmanUpdate(posterior_mean, 0.5 * (posterior + posterior.T), innovation, S, nis, True)


def scalar_update(mean, covariance, measurement, predicted, H, variance, frozen=None):
    """Correction with one scalar measurement ``y = h(x) + v``, ``E[v^2] = variance``, ``h``
    linearised at the mean (``predicted`` = h(mean), ``H`` its gradient), in the Joseph form
    (``P - K (P H)^T - (P H) K^T + S K K^T``, right for any gain, so for ``frozen`` rows of the
    gain zeroed too). Returns (mean, covariance, innovation, nis); no gate."""
    PH = covariance @ H
    S = float(H @ PH) + variance
    innovation = float(measurement) - float(predicted)
    gain = PH / S
    if frozen is not None:
        gain[frozen] = 0.0
    mean = mean + gain * innovation
    covariance = (covariance - np.outer(gain, PH) - np.outer(PH, gain)
                  + S * np.outer(gain, gain))
    return mean, 0.5 * (covariance + covariance.T), innovation, innovation * innovation / S
