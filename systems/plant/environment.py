"""Passive lumped-mass environments excited by the contact force (paper Eqs. 2-3).

The environment's coordinates are displacements from the gravity-loaded rest position, measured along
``contact_normal``; a positive contact force pushes the contact mass along ``+contact_normal``.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.primitives import LinearSystem, MatrixGain

from active_damping.systems.parts import PartDiagram, Ports, named


def _positive_array(name, values, allow_zero=False):
    array = np.atleast_1d(np.asarray(values, dtype=float))
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"{name} must be a non-empty list of numbers")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    if allow_zero and np.any(array < 0):
        raise ValueError(f"{name} must be non-negative, got {array.tolist()}")
    if not allow_zero and np.any(array <= 0):
        raise ValueError(f"{name} must be positive, got {array.tolist()}")
    return array


class LumpedMassModel:
    """A chain of masses; the contact acts on the first, the last is tied to the ground.

    Mass i is joined to mass i+1 by a spring ``stiffnesses[i]`` and a damper ``dampings[i]``; the last
    mass is joined to the ground by the last spring and damper. With one mass this is the paper's
    ``m dz2/dt = -k z1 - d z2 + f_c``. The state is ``[x1, v1, x2, v2, ...]``, so its first two entries
    are the contact point's ``[z1, z2]``.
    """

    def __init__(self, masses, stiffnesses, dampings):
        self.masses = _positive_array("masses", masses)
        self.stiffnesses = _positive_array("stiffnesses", stiffnesses)
        self.dampings = _positive_array("dampings", dampings, allow_zero=True)
        n = self.masses.size
        if self.stiffnesses.size != n or self.dampings.size != n:
            raise ValueError(
                f"masses, stiffnesses and dampings must have the same length, got "
                f"{n}, {self.stiffnesses.size}, {self.dampings.size}")
        self.num_masses = n
        self.A, self.B = self._matrices()

    def _matrices(self):
        n = self.num_masses
        # Position-level stiffness and damping matrices of the chain (ground beyond the last mass).
        K = np.zeros((n, n))
        D = np.zeros((n, n))
        for i in range(n):
            for matrix, value in ((K, self.stiffnesses[i]), (D, self.dampings[i])):
                matrix[i, i] += value
                if i + 1 < n:
                    matrix[i + 1, i + 1] += value
                    matrix[i, i + 1] -= value
                    matrix[i + 1, i] -= value
        A = np.zeros((2 * n, 2 * n))
        B = np.zeros((2 * n, 1))
        inverse_mass = 1.0 / self.masses
        for i in range(n):
            A[2 * i, 2 * i + 1] = 1.0
            A[2 * i + 1, 0::2] = -inverse_mass[i] * K[i]
            A[2 * i + 1, 1::2] = -inverse_mass[i] * D[i]
        B[1, 0] = inverse_mass[0]
        return A, B

    @property
    def num_states(self):
        return 2 * self.num_masses

    def derivatives(self, state, contact_force):
        """Time derivative of the state under the scalar contact force."""
        state = np.asarray(state, dtype=float)
        return self.A @ state + self.B[:, 0] * float(contact_force)

    def energy(self, state):
        """Kinetic plus elastic energy (the paper's V1 for one mass, in physical units)."""
        x = np.asarray(state, dtype=float)[0::2]
        v = np.asarray(state, dtype=float)[1::2]
        stretch = x - np.append(x[1:], 0.0)
        return 0.5 * float(self.masses @ v**2) + 0.5 * float(self.stiffnesses @ stretch**2)

    def damper_power(self, state):
        """The power the dampers take out of the chain (W): d_i times the square of the relative
        speed across damper i, summed; with the contact force f_c, dE/dt = f_c v1 - this."""
        v = np.asarray(state, dtype=float)[1::2]
        relative = v - np.append(v[1:], 0.0)
        return float(self.dampings @ relative**2)


class LumpedMassEnvironment(PartDiagram):
    """A passive lumped-mass chain in continuous time, driven by the contact force on its first mass.

    Implements the paper's remark after Eq. (11): any passive lumped-multiple-mass environment.

    .. pydrake_system::

        name: LumpedMassEnvironment
        input_ports:
        - contact_force
        output_ports:
        - state
        - contact_point_state

    ``state`` is ``[x1, v1, x2, v2, ...]`` (m, m/s); ``contact_point_state`` is ``[z1, z2]``.
    The chain is linear, so it is built from Drake's C++ primitives: a ``LinearSystem``
    dx/dt = A x + B f_c, y = x (:class:`LumpedMassModel`'s A and B) and, for more than one mass,
    a ``MatrixGain`` that picks the contact point's state; nothing in it runs Python while it is
    simulated. :meth:`add_to` adds them to a builder.
    """

    def __init__(self, masses, stiffnesses, dampings):
        super().__init__(masses, stiffnesses, dampings)
        self.model = self.ports.model

    @staticmethod
    def add_to(builder, masses, stiffnesses, dampings, prefix=""):
        """Adds the chain to ``builder`` (the ``MatrixGain`` only for more than one mass: for one,
        the chain's state is the contact point's)."""
        model = LumpedMassModel(masses, stiffnesses, dampings)
        n = model.num_states
        chain = builder.AddNamedSystem(named(prefix, "chain"), LinearSystem(
            model.A, model.B, np.eye(n), np.zeros((n, 1))))
        contact_point = chain.get_output_port()
        if n > 2:
            pick = np.zeros((2, n))
            pick[0, 0] = pick[1, 1] = 1.0
            gain = builder.AddNamedSystem(named(prefix, "contact_point"), MatrixGain(pick))
            builder.Connect(chain.get_output_port(), gain.get_input_port())
            contact_point = gain.get_output_port()
        return Ports({"contact_force": [chain.get_input_port()]},
                     {"state": chain.get_output_port(), "contact_point_state": contact_point},
                     {"chain": chain}, model=model)

    def get_contact_force_input_port(self):
        return self.GetInputPort("contact_force")

    def get_state_output_port(self):
        return self.GetOutputPort("state")

    def get_contact_point_state_output_port(self):
        return self.GetOutputPort("contact_point_state")

    def set_initial_state(self, context, state):
        """Sets the continuous state in this system's context; a 2-vector sets [z1, z2] with the
        other masses at rest."""
        context.SetContinuousState(full_state(self.model, state))


def full_state(model, state):
    """The chain's whole state from ``state``: [z1, z2] (the other masses at rest) or the whole
    state itself."""
    state = np.asarray(state, dtype=float).ravel()
    full = np.zeros(model.num_states)
    if state.size == 2:
        full[:2] = state
    elif state.size == full.size:
        full[:] = state
    else:
        raise ValueError(
            f"initial state must have 2 or {full.size} entries, got {state.size}")
    return full


class MassSpringDamperEnvironment(LumpedMassEnvironment):
    """The paper's environment: ``m dz2/dt = -k z1 - d z2 + f_c`` (Eqs. 2-3 with the mass explicit).

    .. pydrake_system::

        name: MassSpringDamperEnvironment
        input_ports:
        - contact_force
        output_ports:
        - state
        - contact_point_state

    ``state`` and ``contact_point_state`` are both ``[z1, z2]``.
    """

    def __init__(self, mass=10.0, stiffness=2000.0, damping=3.0):
        for name, value in (("mass", mass), ("stiffness", stiffness)):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be positive, got {value}")
        if not np.isfinite(damping) or damping < 0:
            raise ValueError(f"damping must be non-negative, got {damping}")
        super().__init__([mass], [stiffness], [damping])
        self.mass = float(mass)
        self.stiffness = float(stiffness)
        self.damping = float(damping)
