"""The observer's model of the environment (paper Sec. IV-A), plain Python: the static nominal
workpiece position ``x_s`` (3 states, ``dx_s/dt = 0``, Eq. 53's extension) and the environment's
lumped-mass state ``z = [x1, v1, x2, v2, ...]`` (``[z1, z2] = z[:2]`` for the contact mass), driven
by the measured contact force; the camera measures the workpiece centre ``y = x_s + n z1 + v``
with a covariance supplied per frame (Eq. 54)."""

from __future__ import annotations

import numpy as np

from active_damping.systems.estimation.kalman import discretize, kalman_predict
from active_damping.systems.plant.environment import LumpedMassModel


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

    # No state of this model is a parameter (the adaptive model's are).
    parameter_states = None

    def constrain(self, means):
        return means

    def inflate_state(self, covariance, scale, motion_only=False):
        """The covariance with the uncertainty of the state (not of parameters; with
        ``motion_only`` of the environment's motion, not of x_s) scaled by ``scale``: all of it
        here, which has no parameters."""
        return covariance * scale

    def environment_parameters(self, mean):
        """(m, k, d) of the contact mass: the model's, which this filter does not learn."""
        model = self.environment
        return np.array([model.masses[0], model.stiffnesses[0], model.dampings[0]])

    def force_noise_at(self, mean):
        """The force noise density (N^2 s) at a state estimate: the constant part plus the
        velocity-dependent one."""
        return self.force_noise_density + self.velocity_noise_density * float(mean[4]) ** 2

    def predict_with_cross(self, mean, covariance, force, period, cross=None):
        """One prediction over ``period`` with the force held (exact, as the filter's own), and
        with a covariance ``cross`` (n x m) between this state and states appended to it also
        ``Phi @ cross`` and the force's input column of the transition."""
        key = round(period, 15)
        transitions = self.__dict__.setdefault("_transitions", {})
        if key not in transitions:
            if len(transitions) >= 256:        # stamps off the camera's grid: keep it bounded
                transitions.clear()
            transitions[key] = (discretize(self.F, self.G, self.Qc, period),
                                discretize(self.F, self.G, self.Qc_force, period)[2],
                                discretize(self.F, self.G, self.Qc_walk, period)[2])
        (Phi, Gamma, Qd), Qd_force, Qd_walk = transitions[key]
        if self.velocity_noise_density != 0.0:
            Qd = self.force_noise_at(mean) * Qd_force + Qd_walk
        mean, covariance = kalman_predict(mean, covariance, force, Phi, Gamma, Qd)
        if cross is None:
            return mean, covariance, None
        return mean, covariance, Phi @ cross, Gamma[:, 0]
