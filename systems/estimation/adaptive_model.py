"""The observer's model with the environment's parameters as states: an extended Kalman filter that
learns the oscillation's natural frequency, damping and mass online (an option beyond the paper).

State ``x = [x_s (3), z1, z2, a_k, a_d, b]`` with ``a_k = k/m`` (the squared natural frequency,
1/s^2), ``a_d = d/m`` (1/s) and ``b = 1/m`` (1/kg)::

    dz1/dt = z2,   dz2/dt = -a_k z1 - a_d z2 + b (f_c + w_f),   d(a_k, a_d, b)/dt = 0,

the parameters constant unknowns with a prior at the model's values. What makes them observable:
a_k and a_d from the free oscillation the camera sees (the frequency and the decay), b only under a
force, that is in contact, where the statics f_c = k z1 tie k = a_k / b to the force. Once they
are learned the filter's force noise only has to cover the force sensor: a model 20 % off in m or
k, which a constant noise cannot cover without letting the camera noise in (the paper's filter
with a wrong model drifts out of phase and is gated out), is tracked within a fraction of a
millimetre.

Propagation is an EKF step: the mean exactly (zero-order hold on the force for the current
parameters), the covariance through the Jacobian, both from the matrix exponential (Van Loan for
the noise). The parameters are kept inside ``parameter_bounds`` times the model's values.
"""

import numpy as np

from scipy.linalg import expm

# Indices of the parts of the state.
POSITION, Z1, Z2, A_K, A_D, B = slice(0, 3), 3, 4, 5, 6, 7


class AdaptiveEnvironmentModel:
    """The single-mass environment with (k/m, d/m, 1/m) as augmented states.

    Args:
        mass, stiffness, damping: the model's values (kg, N/m, N s/m), the prior means.
        contact_normal: unit vector from the tool into the environment (normalised here).
        force_noise_density: the unmodelled force on the mass (N^2 s).
        position_random_walk_density: drift of x_s (m^2/s per axis); 0 for the static x_s.
        parameter_std: prior standard deviations of (a_k, a_d, b), relative to the model's values
            (a_d's relative to at least 1 N s/m): 0.3, 1.0, 0.2 for a model 20 % off in m and k
            (sqrt(0.2^2 + 0.2^2) for k/m) and 100 % in d.
        parameter_bounds: the parameters are kept within these multiples of the model's values.
    """

    num_states = 8
    # The parameters (a_k, a_d, b): the states an update can hold (DelayedKalmanFilter's
    # adaptation hold).
    parameter_states = slice(A_K, B + 1)

    def __init__(self, mass, stiffness, damping, contact_normal=(0.0, 0.0, -1.0),
                 force_noise_density=4e-5, position_random_walk_density=0.0,
                 parameter_std=(0.3, 1.0, 0.2), parameter_bounds=(0.2, 5.0)):
        self.mass, self.stiffness, self.damping = float(mass), float(stiffness), float(damping)
        if not (self.mass > 0 and self.stiffness > 0 and self.damping >= 0):
            raise ValueError("mass and stiffness must be positive and damping non-negative")
        for name, value in (("force_noise_density", force_noise_density),
                            ("position_random_walk_density", position_random_walk_density)):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be finite and non-negative, got {value}")
        normal = np.asarray(contact_normal, dtype=float).ravel()
        self.contact_normal = normal / np.linalg.norm(normal)
        self.force_noise_density = float(force_noise_density)
        self.position_random_walk_density = float(position_random_walk_density)
        std = np.asarray(parameter_std, dtype=float).ravel()
        if std.size != 3 or not np.all(np.isfinite(std)) or np.any(std <= 0):
            raise ValueError(f"parameter_std must be 3 positive numbers, got {std.tolist()}")
        self.nominal_parameters = np.array([self.stiffness, self.damping, 1.0]) / self.mass
        scale = self.nominal_parameters.copy()
        # d/m may be (nearly) zero in the model: its uncertainty is relative to 1 N s/m.
        scale[1] = max(scale[1], 1.0 / self.mass)
        self.parameter_prior_std = std * scale
        low, high = parameter_bounds
        self.lower = self.nominal_parameters * low
        self.lower[1] = 0.0
        self.upper = scale * high
        self.H = np.zeros((3, self.num_states))
        self.H[:, POSITION] = np.eye(3)
        self.H[:, Z1] = self.contact_normal
        # The joint matrix of each step's discretisation (predict_with_cross): -A, Qc, A^T, B^T
        # with A's and B's constant entries.
        self._joint = np.zeros((11, 11))
        self._joint[0, 1] = -1.0
        self._joint[6, 5] = 1.0

    def workpiece_position(self, mean):
        """``x_s + n z1`` for a state (mean) vector."""
        return mean[:3] + self.contact_normal * mean[Z1]

    def initial_mean(self, position, environment):
        """The prior mean for the workpiece at ``position`` and ``environment`` = [z1, z2]."""
        return np.concatenate([position, environment[:2], self.nominal_parameters])

    def initial_covariance(self, covariance):
        """The prior: ``covariance`` (5x5, over x_s, z1, z2) and the parameters' prior."""
        P = np.zeros((self.num_states, self.num_states))
        P[:5, :5] = covariance
        P[5:, 5:] = np.diag(self.parameter_prior_std ** 2)
        return P

    def inflate_state(self, covariance, scale, motion_only=False):
        """The covariance with the uncertainty of the state scaled by ``scale`` and that of the
        parameters kept (D P D with D = sqrt(scale) on the state, 1 on the parameters: still
        positive definite). The state is x_s, z1 and z2, or with ``motion_only`` the box's
        motion z1 and z2 alone: a push moves the box, not its rest position."""
        root = np.ones(self.num_states)
        root[Z1 if motion_only else 0:A_K] = np.sqrt(scale)
        return covariance * np.outer(root, root)

    def constrain(self, means):
        """The means (one or a stack) with the parameters kept inside the bounds."""
        means = np.array(means, dtype=float)
        means[..., A_K:] = np.clip(means[..., A_K:], self.lower, self.upper)
        return means

    def environment_parameters(self, mean):
        """(m, k, d) of a state mean."""
        a_k, a_d, b = np.clip(mean[A_K:], self.lower, self.upper)
        return np.array([1.0 / b, a_k / b, a_d / b])

    def predict(self, mean, covariance, force, period):
        """One EKF prediction over ``period`` with the force ``force`` held."""
        return self.predict_with_cross(mean, covariance, force, period)[:2]

    def predict_with_cross(self, mean, covariance, force, period, cross=None):
        """:meth:`predict`, and with a covariance ``cross`` (8 x m) between this state and states
        appended to it (the
        :class:`~active_damping.systems.estimation.augmented_model.AugmentedEnvironmentModel`'s)
        also ``Phi @ cross`` and the force's input column of the transition."""
        z1, z2 = float(mean[Z1]), float(mean[Z2])
        a_k, a_d, b = (min(max(float(value), low), high) for value, low, high in
                       zip(mean[A_K:], self.lower, self.upper))
        f = float(force)
        # The Jacobian A of (z1, z2, a_k, a_d, b), B and Qc discretised by one matrix
        # exponential instead of discretize's two: that of [[-A, Qc, 0], [0, A^T, 0],
        # [0, B^T, 0]] h holds Phi^T (the middle diagonal block), Van Loan's Phi^-1 Qd (above it)
        # and Gamma^T (below it), the last two rows of blocks being driven by the middle one
        # alone (the same values to rounding: tests/test_kalman.py). The 11 x 11 matrix is
        # filled in place: only its state-dependent entries change. x_s is decoupled (identity
        # plus its drift).
        joint = self._joint
        joint[1, 0], joint[1, 1] = a_k, a_d
        joint[1, 2], joint[1, 3], joint[1, 4] = z1, z2, -f
        joint[1, 6] = self.force_noise_density * b * b
        joint[5, 6], joint[6, 6] = -a_k, -a_d
        joint[7, 6], joint[8, 6], joint[9, 6] = -z1, -z2, f
        joint[10, 6] = b
        result = expm(joint * period)
        Phi = result[5:10, 5:10].T
        Gamma = result[10:, 5:10].T
        Qd = Phi @ result[:5, 5:10]
        Qd = 0.5 * (Qd + Qd.T)
        new_mean = mean.copy()
        # The parameters are constant, so the environment block of Phi is the exact transition.
        new_mean[Z1:Z2 + 1] = Phi[:2, :2] @ mean[Z1:Z2 + 1] + Gamma[:2, 0] * f
        new_mean[A_K:] = (a_k, a_d, b)
        P = covariance.copy()
        P[3:, 3:] = Phi @ covariance[3:, 3:] @ Phi.T + Qd
        P[3:, :3] = Phi @ covariance[3:, :3]
        P[:3, 3:] = P[3:, :3].T
        P[:3, :3] = covariance[:3, :3] + self.position_random_walk_density * period * np.eye(3)
        if cross is None:
            return new_mean, 0.5 * (P + P.T), None
        cross = np.array(cross, dtype=float)
        cross[3:] = Phi @ cross[3:]
        # The force's input column of the transition (the mean's sensitivity to the force).
        gamma = np.zeros(self.num_states)
        gamma[Z1:] = Gamma[:, 0]
        return new_mean, 0.5 * (P + P.T), cross, gamma
