"""Contact models f_c = Psi(delta) = K(delta) delta (paper Eqs. 6-11) and the ContactForce system.

``delta = z3 - z1`` is the penetration of the tool into the environment along ``contact_normal``. Every
model satisfies properties (8)-(11): K >= 0, K = 0 for delta < 0, K bounded (Hertz: on any bounded
range of delta), and a force that increases with delta in contact, so Psi has an inverse there.
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import MakeVectorVariable, if_then_else
from pydrake.symbolic import max as symbolic_max
from pydrake.symbolic import min as symbolic_min
from pydrake.symbolic import pow as symbolic_pow
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import Adder, MatrixGain, Saturation

from active_damping.systems.parameters import ParameterError, require_positive
from active_damping.systems.parts import PartDiagram, Ports, named
from active_damping.systems.symbolic import add_state_function


class FloatOps:
    """The operations a contact law needs beyond arithmetic, on Python floats."""

    @staticmethod
    def where(condition, if_true, if_false):
        return if_true if condition else if_false

    @staticmethod
    def clip(x, low, high):
        return min(max(x, low), high)

    @staticmethod
    def at_least(x, low):
        return max(x, low)

    @staticmethod
    def pow(x, exponent):
        return x ** exponent


class ArrayOps:
    """The same on numpy arrays, element by element."""

    where = staticmethod(np.where)
    clip = staticmethod(np.clip)
    at_least = staticmethod(np.maximum)
    pow = staticmethod(np.power)


class SymbolicOps:
    """The same on Drake symbolic expressions, so that a law can be evaluated in C++."""

    where = staticmethod(if_then_else)
    at_least = staticmethod(symbolic_max)
    pow = staticmethod(symbolic_pow)

    @staticmethod
    def clip(x, low, high):
        return symbolic_min(symbolic_max(x, low), high)


class ContactModel:
    """Interface of a scalar contact law. ``delta`` may be a float or a numpy array.

    A law is written once, in :meth:`terms`: K, K' and Psi as formulas of ``delta`` in terms of
    ``ops`` (:class:`FloatOps`, :class:`ArrayOps` or :class:`SymbolicOps`), so that the floats a
    controller computes with, the arrays of a plot and the symbolic expressions evaluated in C++
    (:meth:`symbolic_terms`) are one definition. A law of one's own may instead define
    :meth:`stiffness` and :meth:`stiffness_derivative` alone; it then has no symbolic form and is
    evaluated in Python."""

    def terms(self, delta, ops):
        """(K, K', Psi) at ``delta`` with the operations ``ops``; None for a law that defines
        :meth:`stiffness` and :meth:`stiffness_derivative` instead."""
        return None

    def _written_once(self):
        return type(self).terms is not ContactModel.terms

    def _evaluate(self, delta):
        if isinstance(delta, (float, int)):
            return self.terms(float(delta), FloatOps)
        return self.terms(np.asarray(delta, dtype=float), ArrayOps)

    def stiffness(self, delta):
        """K(delta), in N/m."""
        return self._evaluate(delta)[0]

    def stiffness_derivative(self, delta):
        """K'(delta), in N/m^2."""
        return self._evaluate(delta)[1]

    def force(self, delta):
        """Psi(delta) = K(delta) delta, in N (zero out of contact)."""
        if self._written_once():
            return self._evaluate(delta)[2]
        # "+ 0.0" turns the -0.0 of a negative penetration times zero stiffness into 0.0.
        if isinstance(delta, (float, int)):
            return self.stiffness(delta) * float(delta) + 0.0
        return self.stiffness(delta) * np.asarray(delta, dtype=float) + 0.0

    def force_derivative(self, delta):
        """dPsi/ddelta = K'(delta) delta + K(delta), positive in contact by property (11)."""
        if isinstance(delta, (float, int)):
            return self.stiffness_derivative(delta) * float(delta) + self.stiffness(delta)
        delta = np.asarray(delta, dtype=float)
        return self.stiffness_derivative(delta) * delta + self.stiffness(delta)

    def inverse(self, force):
        """Psi^-1(force): the penetration that produces ``force``; 0 for force <= 0."""
        raise NotImplementedError

    def scalar_terms(self, delta):
        """(K, K', Psi) at one penetration (a float), at once."""
        delta = float(delta)
        if self._written_once():
            return self.terms(delta, FloatOps)
        return self.stiffness(delta), self.stiffness_derivative(delta), self.force(delta)

    def reference_stiffness(self):
        """One stiffness (N/m) that stands for the law, to turn forces into penetrations where a
        number is needed (the damping function's slope): the spring's stiffness."""
        raise NotImplementedError

    def symbolic_terms(self, delta):
        """(K, K', Psi) as Drake symbolic expressions of ``delta`` (a symbolic Variable or
        Expression): :meth:`terms` with :class:`SymbolicOps`; None when the law has no such
        form."""
        return self.terms(delta, SymbolicOps) if self._written_once() else None

    def symbolic_force(self, delta):
        """Psi(delta) as a symbolic expression (see :meth:`symbolic_terms`), or None; with it,
        :func:`contact_force_system` evaluates the law in C++, without it the Python
        :class:`ContactForce` does."""
        terms = self.symbolic_terms(delta)
        return None if terms is None else terms[2]


class LinearContact(ContactModel):
    """K(delta) = stiffness for delta > 0, else 0: the paper's true contact of Section V."""

    def __init__(self, stiffness):
        self.stiffness_value = require_positive("stiffness", stiffness)

    def terms(self, delta, ops):
        touching = delta > 0.0
        K = ops.where(touching, self.stiffness_value, 0.0)
        return K, 0.0 * delta + 0.0, ops.where(touching, K * delta, 0.0)

    def inverse(self, force):
        if isinstance(force, (float, int)):
            return max(float(force), 0.0) / self.stiffness_value
        return np.maximum(np.asarray(force, dtype=float), 0.0) / self.stiffness_value

    def reference_stiffness(self):
        return self.stiffness_value

    def __repr__(self):
        return f"LinearContact(stiffness={self.stiffness_value})"


class SmoothLinearContact(ContactModel):
    """A linear spring whose stiffness rises smoothly from 0 to ``stiffness`` over ``transition``.

    K(delta) = stiffness * s(delta / transition) with the quintic smootherstep
    s(x) = 6x^5 - 15x^4 + 10x^3 on [0, 1] (clamped outside), so K is twice continuously
    differentiable and K' >= 0: properties (8)-(11) hold with K-bar = stiffness.
    """

    def __init__(self, stiffness, transition):
        self.stiffness_value = require_positive("stiffness", stiffness)
        self.transition = require_positive("transition", transition)

    def terms(self, delta, ops):
        k, ratio = self.stiffness_value, delta / self.transition
        x = ops.clip(ratio, 0.0, 1.0)
        K = k * x**3 * (x * (6.0 * x - 15.0) + 10.0)
        K_prime = ops.where(ratio > 0.0, ops.where(
            ratio < 1.0, k / self.transition * 30.0 * ratio**2 * (ratio - 1.0) ** 2, 0.0), 0.0)
        return K, K_prime, ops.where(delta > 0.0, K * delta, 0.0)

    def _inverse_scalar(self, force):
        if force <= 0.0:
            return 0.0
        k, transition = self.stiffness_value, self.transition
        if force >= k * transition:
            return force / k
        # Psi is strictly increasing on (0, transition): Newton iterations kept inside a bracket.
        low, high = 0.0, transition
        delta = min(transition, (force / k * transition * transition) ** (1.0 / 3.0) * 0.9)
        for _ in range(60):
            # Psi and its slope K' delta + K from one evaluation of the law.
            K, K_prime, psi = self.terms(delta, FloatOps)
            residual = psi - force
            if abs(residual) <= 1e-13 * force:
                break
            if residual < 0:
                low = delta
            else:
                high = delta
            slope = K_prime * delta + K
            step = delta - residual / slope if slope > 0 else -1.0
            delta = step if low <= step <= high else 0.5 * (low + high)
        return delta

    def inverse(self, force):
        if isinstance(force, (float, int)):
            return self._inverse_scalar(float(force))
        force = np.asarray(force, dtype=float)
        result = np.maximum(force, 0.0) / self.stiffness_value
        inside = (force > 0) & (force < self.stiffness_value * self.transition)
        if np.any(inside):
            target = force[inside]
            # Psi is strictly increasing on (0, transition): bracketed Newton iterations.
            low = np.zeros_like(target)
            high = np.full_like(target, self.transition)
            delta = np.full_like(target, 0.5 * self.transition)
            for _ in range(60):
                residual = self.force(delta) - target
                low = np.where(residual < 0, delta, low)
                high = np.where(residual >= 0, delta, high)
                slope = self.force_derivative(delta)
                step = np.where(slope > 0, delta - residual / np.where(slope > 0, slope, 1.0), -1.0)
                bisect = 0.5 * (low + high)
                converged = np.abs(residual) <= 1e-13 * target
                if np.all(converged):
                    break
                newton_ok = (step >= low) & (step <= high)
                delta = np.where(converged, delta, np.where(newton_ok, step, bisect))
            result[inside] = delta
        return result

    def reference_stiffness(self):
        return self.stiffness_value

    def __repr__(self):
        return f"SmoothLinearContact(stiffness={self.stiffness_value}, transition={self.transition})"


def hertz_exponent(exponent):
    """A Hertz law's exponent, checked: at least 1 (property 11)."""
    exponent = float(exponent)
    if not np.isfinite(exponent) or exponent < 1.0:
        raise ParameterError("exponent", f"must be >= 1 (property 11), got {exponent:g}")
    return exponent


class HertzContact(ContactModel):
    """f_c = coefficient * delta^exponent for delta > 0 (elastic contact, exponent >= 1).

    K(delta) = coefficient * delta^(exponent - 1) is bounded on any bounded range of delta, which is
    the local sense in which the paper uses this model (Section II).
    """

    def __init__(self, coefficient, exponent):
        self.coefficient = require_positive("coefficient", coefficient)
        self.exponent = hertz_exponent(exponent)

    def terms(self, delta, ops):
        # K = c delta^(e - 1), K' = c (e - 1) delta^(e - 2), Psi = K delta, in contact.
        c, e = self.coefficient, self.exponent
        touching = delta > 0.0
        penetration = ops.at_least(delta, 1e-300)
        K = ops.where(touching, c * ops.pow(penetration, e - 1.0), 0.0)
        if e == 1.0:
            K_prime = 0.0 * delta + 0.0
        else:
            K_prime = ops.where(touching, c * (e - 1.0) * ops.pow(penetration, e - 2.0), 0.0)
        return K, K_prime, ops.where(touching, K * delta, 0.0)

    def inverse(self, force):
        if isinstance(force, (float, int)):
            return (max(float(force), 0.0) / self.coefficient) ** (1.0 / self.exponent)
        force = np.maximum(np.asarray(force, dtype=float), 0.0)
        return (force / self.coefficient) ** (1.0 / self.exponent)

    # The penetration at which reference_stiffness takes the secant.
    REFERENCE_PENETRATION = 1e-3

    def reference_stiffness(self):
        """The secant stiffness Psi(delta) / delta at 1 mm of penetration."""
        return self.coefficient * self.REFERENCE_PENETRATION ** (self.exponent - 1.0)

    def __repr__(self):
        return f"HertzContact(coefficient={self.coefficient}, exponent={self.exponent})"


class ContactForce(LeafSystem):
    """The scalar contact force f_c = Psi(z3 - z1) between the tool and the environment (Eq. 6).

    .. pydrake_system::

        name: ContactForce
        input_ports:
        - environment_state
        - tool_state
        output_ports:
        - contact_force

    ``environment_state`` is [z1, z2], ``tool_state`` is [z3, z4]; ``contact_force`` (N) pushes the
    environment along +contact_normal and the tool along -contact_normal.
    """

    def __init__(self, contact_model: ContactModel):
        super().__init__()
        self.contact_model = contact_model
        self._environment_state = self.DeclareVectorInputPort("environment_state", 2)
        self._tool_state = self.DeclareVectorInputPort("tool_state", 2)
        self._contact_force = self.DeclareVectorOutputPort(
            "contact_force", 1, self._calc_contact_force)

    def get_environment_state_input_port(self):
        return self._environment_state

    def get_tool_state_input_port(self):
        return self._tool_state

    def get_contact_force_output_port(self):
        return self._contact_force

    def _calc_contact_force(self, context, output: BasicVector):
        # Plain floats: the models' scalar paths are several times slower on numpy scalars.
        z1 = float(self._environment_state.Eval(context)[0])
        z3 = float(self._tool_state.Eval(context)[0])
        output.SetAtIndex(0, float(self.contact_model.force(z3 - z1)))


class _ContactForceDiagram(PartDiagram):
    """The ports of a contact force built as a Diagram, named as :class:`ContactForce`'s."""

    def get_environment_state_input_port(self):
        return self.GetInputPort("environment_state")

    def get_tool_state_input_port(self):
        return self.GetInputPort("tool_state")

    def get_contact_force_output_port(self):
        return self.GetOutputPort("contact_force")


class LinearContactForce(_ContactForceDiagram):
    """The contact force of a :class:`LinearContact`, f_c = K max(z3 - z1, 0), from Drake's C++
    primitives (two gains, an adder and a saturation): the same ports and values as
    ``ContactForce(LinearContact(K))``, with no Python in the loop.

    .. pydrake_system::

        name: LinearContactForce
        input_ports:
        - environment_state
        - tool_state
        output_ports:
        - contact_force
    """

    def __init__(self, contact_model: LinearContact):
        super().__init__(contact_model)
        self.contact_model = contact_model

    @staticmethod
    def add_to(builder, contact_model: LinearContact, prefix=""):
        stiffness = contact_model.stiffness_value
        environment = builder.AddNamedSystem(named(prefix, "environment_gain"), MatrixGain(
            np.array([[-stiffness, 0.0]])))
        tool = builder.AddNamedSystem(named(prefix, "tool_gain"), MatrixGain(
            np.array([[stiffness, 0.0]])))
        total = builder.AddNamedSystem(named(prefix, "spring"), Adder(2, 1))
        # Only compression pushes: the force is never negative.
        pushing = builder.AddNamedSystem(named(prefix, "compression_only"),
                                         Saturation([0.0], [np.inf]))
        builder.Connect(environment.get_output_port(), total.get_input_port(0))
        builder.Connect(tool.get_output_port(), total.get_input_port(1))
        builder.Connect(total.get_output_port(), pushing.get_input_port())
        return Ports({"environment_state": [environment.get_input_port()],
                      "tool_state": [tool.get_input_port()]},
                     {"contact_force": pushing.get_output_port()})


class SymbolicContactForce(_ContactForceDiagram):
    """The contact force of a model with a :meth:`ContactModel.symbolic_force`, f_c =
    Psi(z3 - z1) evaluated in C++ by a SymbolicVectorSystem: the same ports and values (to
    rounding) as ``ContactForce(contact_model)``, with no Python in the loop.

    .. pydrake_system::

        name: SymbolicContactForce
        input_ports:
        - environment_state
        - tool_state
        output_ports:
        - contact_force
    """

    def __init__(self, contact_model: ContactModel, law=None):
        super().__init__(contact_model, law)
        self.contact_model = contact_model

    @staticmethod
    def law(contact_model):
        """(z, f_c): the Variables [z1, z2, z3, z4] and the force as their expression (None
        when the law has no symbolic form)."""
        z = MakeVectorVariable(4, "z")
        return z, contact_model.symbolic_force(z[2] - z[0])

    @staticmethod
    def add_to(builder, contact_model: ContactModel, law=None, prefix=""):
        z, force = law or SymbolicContactForce.law(contact_model)
        if force is None:
            raise ValueError(f"{contact_model!r} has no symbolic form (symbolic_force)")
        return add_state_function(builder, z, [force], "contact_force", prefix=prefix)

    @classmethod
    def from_model(cls, contact_model: ContactModel):
        """The system for ``contact_model``, or None when the law has no symbolic form."""
        z, force = cls.law(contact_model)
        return None if force is None else cls(contact_model, (z, force))


def contact_force_system(contact_model: ContactModel):
    """The system that computes f_c = Psi(z3 - z1) for ``contact_model``: Drake's C++ primitives
    for a linear law, a SymbolicVectorSystem for a law with a symbolic form, the Python
    :class:`ContactForce` for the others."""
    if type(contact_model) is LinearContact:
        return LinearContactForce(contact_model)
    return SymbolicContactForce.from_model(contact_model) or ContactForce(contact_model)


def add_contact_force(builder, contact_model: ContactModel, prefix="contact") -> Ports:
    """Adds to ``builder`` what :func:`contact_force_system` would make, its systems in the
    builder itself; returns their ports (inputs ``environment_state`` and ``tool_state``,
    output ``contact_force``)."""
    if type(contact_model) is LinearContact:
        return LinearContactForce.add_to(builder, contact_model, prefix=prefix)
    law = SymbolicContactForce.law(contact_model)
    if law[1] is not None:
        return SymbolicContactForce.add_to(builder, contact_model, law, prefix=prefix)
    system = builder.AddNamedSystem(prefix, ContactForce(contact_model))
    return Ports({"environment_state": [system.GetInputPort("environment_state")],
                  "tool_state": [system.GetInputPort("tool_state")]},
                 {"contact_force": system.get_contact_force_output_port()}, {"system": system})
