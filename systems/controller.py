"""Backstepping damping controllers of Section III (full state) and Section IV-B (switched, observer-based).

Physical units throughout: the environment obeys ``m dz2/dt = -k z1 - d z2 + Psi(delta)`` and the
energy-based Lyapunov function is ``V1 = k z1^2 / 2 + m z2^2 / 2``. The time derivatives below are
derived from the definitions of alpha1, eps3 and eps4, not transcribed from the paper (whose Eq. 27
multiplies ``K'(delta) delta + K(delta)`` by f3 where ``d delta / dt = z4 - z2`` belongs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.contact import ContactModel, _require_positive
from systems.damping import DampingFunction


def _start_time(value):
    """A validated start time of a damping law; inf means never."""
    if np.isnan(value) or value < 0:
        raise ValueError(f"start_time must be non-negative (inf: never), got {value}")
    return float(value)


@dataclass(frozen=True)
class BacksteppingTerms:
    """The intermediate signals of the backstepping design at one state."""

    delta: float
    K: float
    K_prime: float
    f2: float          # dz2/dt from the model, Eq. (20)
    h: float
    h_prime: float
    h_second: float
    alpha1: float      # Eq. (13)
    alpha1_dot: float
    eps3: float        # Eq. (19)
    eps3_dot: float    # f3 of Eq. (25)
    eps4: float        # Eq. (24)


class _DesignParameters:
    """The controller's model of the environment and contact, and the backstepping gains."""

    def _alpha1_second_derivative(self, z2, f2, h_prime, h_second, contact_slope, delta_rate):
        """d^2 alpha1 / dt^2 = f2 + h'' f2^2 + h' df2/dt with
        df2/dt = (-k z2 - d f2 + Psi'(delta) d delta/dt) / m (the corrected Eqs. 27 and 48)."""
        f2_dot = (-self.stiffness * z2 - self.damping * f2 + contact_slope * delta_rate) / self.mass
        return f2 + h_second * f2**2 + h_prime * f2_dot

    def __init__(self, mass, stiffness, damping, contact_model: ContactModel,
                 damping_function: DampingFunction, k3, k4, p3):
        self.mass = _require_positive("mass", mass)
        self.stiffness = _require_positive("stiffness", stiffness)
        damping = float(damping)
        if not np.isfinite(damping) or damping < 0:
            raise ValueError(f"damping must be non-negative, got {damping}")
        self.damping = damping
        self.contact_model = contact_model
        self.damping_function = damping_function
        self.k3 = _require_positive("k3", k3)
        self.k4 = _require_positive("k4", k4)
        self.p3 = _require_positive("p3", p3)


class BacksteppingLaw(_DesignParameters):
    """The full-state backstepping law u(z) of Eq. (30) and its Lyapunov function V3 (Eq. 28).

    ``u`` is chosen so that d eps4/dt = -k4 eps4 exactly, which gives
    dV3/dt = -W - k3 p3 eps3^2 - k4 p4 eps4^2 + p3 eps3 eps4 <= 0 for p4 >= p3 / (4 k3 k4) (Eq. 31).
    """

    def __init__(self, mass, stiffness, damping, contact_model: ContactModel,
                 damping_function: DampingFunction, k3=20.0, k4=20.0, p3=40000.0, p4=None):
        super().__init__(mass, stiffness, damping, contact_model, damping_function, k3, k4, p3)
        smallest_p4 = self.p3 / (4.0 * self.k3 * self.k4)
        if p4 is None:
            p4 = smallest_p4
        p4 = _require_positive("p4", p4)
        if p4 < smallest_p4 * (1.0 - 1e-12):
            raise ValueError(
                f"p4 must be >= p3 / (4 k3 k4) = {smallest_p4:.6g} for dV3/dt <= 0, got {p4:.6g}")
        self.p4 = p4

    def environment_acceleration(self, z1, z2, delta):
        """dz2/dt of the model: (-k z1 - d z2 + Psi(delta)) / m."""
        force = float(self.contact_model.force(delta))
        return (-self.stiffness * z1 - self.damping * z2 + force) / self.mass

    def terms(self, z) -> BacksteppingTerms:
        z1, z2, z3, z4 = (float(value) for value in z)
        delta = z3 - z1
        K = float(self.contact_model.stiffness(delta))
        K_prime = float(self.contact_model.stiffness_derivative(delta))
        f2 = self.environment_acceleration(z1, z2, delta)
        h = self.damping_function.value(z2)
        h_prime = self.damping_function.derivative(z2)
        h_second = self.damping_function.second_derivative(z2)
        alpha1 = z1 + h
        alpha1_dot = z2 + h_prime * f2
        eps3 = z3 - alpha1
        eps3_dot = z4 - alpha1_dot
        eps4 = eps3_dot + self.k3 * eps3 + K * z2 / self.p3
        return BacksteppingTerms(delta, K, K_prime, f2, h, h_prime, h_second, alpha1, alpha1_dot,
                                 eps3, eps3_dot, eps4)

    def delta_rate(self, z, t: BacksteppingTerms):
        """d delta / dt = z4 - z2, the factor of Psi'(delta) in the time derivative of f2."""
        return z[3] - z[1]

    def alpha1_second_derivative(self, z, t: BacksteppingTerms):
        """d^2 alpha1 / dt^2 = f2 + h'' f2^2 + h' df2/dt (the corrected Eq. 27), without the u term
        (alpha1 does not depend on z4, so its second derivative does not contain u)."""
        return self._alpha1_second_derivative(z[1], t.f2, t.h_prime, t.h_second,
                                              t.K_prime * t.delta + t.K, self.delta_rate(z, t))

    def control(self, z):
        """u of Eq. (30): d eps4/dt = u - alpha1'' + k3 eps3' + d(K z2)/dt / p3 = -k4 eps4."""
        z = np.asarray(z, dtype=float)
        t = self.terms(z)
        stiffness_rate = t.K_prime * self.delta_rate(z, t)
        force_term_rate = (stiffness_rate * z[1] + t.K * t.f2) / self.p3
        return (-self.k4 * t.eps4 + self.alpha1_second_derivative(z, t)
                - self.k3 * t.eps3_dot - force_term_rate)

    def lyapunov(self, z):
        """V3 = k z1^2/2 + m z2^2/2 + p3 eps3^2/2 + p4 eps4^2/2, in J."""
        t = self.terms(z)
        return (0.5 * self.stiffness * z[0] ** 2 + 0.5 * self.mass * z[1] ** 2
                + 0.5 * self.p3 * t.eps3**2 + 0.5 * self.p4 * t.eps4**2)

    def lyapunov_rate_bound(self, z):
        """The right-hand side of Eq. (31): -W - k3 p3 eps3^2 - k4 p4 eps4^2 + p3 eps3 eps4."""
        t = self.terms(z)
        W = self.damping * z[1] ** 2 - z[1] * t.K * t.h
        return (-W - self.k3 * self.p3 * t.eps3**2 - self.k4 * self.p4 * t.eps4**2
                + self.p3 * t.eps3 * t.eps4)


class HoverLaw:
    """The approach law used before the damping controller starts: a PD hold of the tool at
    ``position`` (a z3 value), u = -stiffness (z3 - position) - damping z4 (per unit mass)."""

    def __init__(self, position=-0.05, stiffness=400.0, damping=40.0):
        self.position = float(position)
        self.stiffness = _require_positive("hover stiffness", stiffness)
        self.damping = _require_positive("hover damping", damping)

    def control(self, z3, z4):
        return -self.stiffness * (z3 - self.position) - self.damping * z4


class FullStateBacksteppingController(LeafSystem):
    """The full-state backstepping damping controller of Section III-A (Eq. 30), continuous time.

    .. pydrake_system::

        name: FullStateBacksteppingController
        input_ports:
        - environment_state
        - tool_state
        output_ports:
        - tool_acceleration

    ``environment_state`` is [z1, z2], ``tool_state`` is [z3, z4]; ``tool_acceleration`` is u (m/s^2),
    with direct feedthrough. ``mass``, ``stiffness``, ``damping`` and ``contact_model`` are the
    controller's model of the environment, which may differ from the simulated one. Before
    ``start_time`` the output is the ``hover`` law (a :class:`HoverLaw`), from it on Eq. (30).
    """

    def __init__(self, mass, stiffness, damping, contact_model, damping_function,
                 k3=20.0, k4=20.0, p3=40000.0, p4=None, start_time=0.0, hover=None):
        super().__init__()
        self.law = BacksteppingLaw(mass, stiffness, damping, contact_model, damping_function,
                                   k3=k3, k4=k4, p3=p3, p4=p4)
        self.start_time = _start_time(start_time)
        self.hover = hover if hover is not None else HoverLaw()
        self._environment_state = self.DeclareVectorInputPort("environment_state", 2)
        self._tool_state = self.DeclareVectorInputPort("tool_state", 2)
        self._tool_acceleration = self.DeclareVectorOutputPort(
            "tool_acceleration", 1, self._calc_tool_acceleration)

    def get_environment_state_input_port(self):
        return self._environment_state

    def get_tool_state_input_port(self):
        return self._tool_state

    def get_tool_acceleration_output_port(self):
        return self._tool_acceleration

    @property
    def p4(self):
        return self.law.p4

    def lyapunov(self, z):
        """V3 at z = [z1, z2, z3, z4]."""
        return self.law.lyapunov(np.asarray(z, dtype=float))

    def _calc_tool_acceleration(self, context, output: BasicVector):
        tool = self._tool_state.Eval(context)
        if context.get_time() < self.start_time:
            output.SetAtIndex(0, self.hover.control(tool[0], tool[1]))
            return
        z = np.concatenate([self._environment_state.Eval(context), tool])
        output.SetAtIndex(0, self.law.control(z))


class SwitchedDampingLaw(_DesignParameters):
    """The observer-based damping law of Eq. (55) with the position error replaced by e_p (Eq. 56).

    The environment enters through its estimate (z1_hat, z2_hat) and the measured contact force f_m;
    the tool through its measured state (z3, z4). The penetration is estimated as
    ``Psi^-1(f_m)`` in contact and ``z3 - z1_hat`` out of it. With

    - alpha1 = z1_hat + h(z2_hat), f2_hat = (-k z1_hat - d z2_hat + f_m) / m (the model's acceleration),
    - alpha1_dot = z2_hat + h'(z2_hat) f2_hat,
    - alpha1_ddot = f2_hat + h''(z2_hat) f2_hat^2 + h'(z2_hat) (-k z2_hat - d f2_hat
      + Psi'(delta) (z4 - z2_hat)) / m  (the corrected Eq. 48),
    - d/dt[K(delta) z2_hat] = K'(delta) (z4 - z2_hat) z2_hat + K(delta) f2_hat,

    u = -(k3 + k4)(z4 - alpha1_dot) - k3 k4 e_p + alpha1_ddot - k4 K z2_hat / p3
    - d/dt[K z2_hat] / p3, where e_p = theta(Psi^-1(f_m)) Psi^-1(f_m) + theta(z1_hat - z3)(z3 - z1_hat)
    - h(z2_hat) - Psi^-1(f_s). The last term is the constant that makes the stationary contact force
    f_s: at rest u = 0 requires e_p = 0, i.e. Psi^-1(f_m) = Psi^-1(f_s), whatever the model error in
    Psi, since the same model is used on both sides.

    ``approach_speed`` (m/s, optional) limits the vision-based gap term of e_p to
    -approach_speed (k3 + k4) / (k3 k4), so that far from the surface the tool closes in on it at
    about ``approach_speed`` relative to the environment instead of in proportion to the gap: the
    impact force grows with the speed at first contact (about speed * sqrt(K m)), and the paper's
    law leaves the approach speed to the initial gap.
    """

    def __init__(self, mass, stiffness, damping, contact_model: ContactModel,
                 damping_function: DampingFunction, k3=20.0, k4=20.0, p3=40000.0,
                 stationary_force=15.0, approach_speed=None):
        super().__init__(mass, stiffness, damping, contact_model, damping_function, k3, k4, p3)
        stationary_force = float(stationary_force)
        if not np.isfinite(stationary_force) or stationary_force < 0:
            raise ValueError(f"stationary_force must be non-negative, got {stationary_force}")
        if stationary_force >= damping_function.max_force:
            raise ValueError(
                f"stationary_force must be below the damping function's max_force "
                f"({damping_function.max_force}), got {stationary_force}")
        self.stationary_force = stationary_force
        self.stationary_penetration = float(contact_model.inverse(stationary_force))
        if approach_speed is None:
            self.largest_gap_error = np.inf
        else:
            approach_speed = _require_positive("approach_speed", approach_speed)
            self.largest_gap_error = approach_speed * (self.k3 + self.k4) / (self.k3 * self.k4)
        self.approach_speed = approach_speed

    def position_error(self, z1_hat, z2_hat, z3, measured_force, measured_penetration=None):
        """e_p of Eq. (56), less the stationary penetration. ``measured_penetration`` is
        Psi^-1(measured_force), when the caller has it already."""
        if measured_penetration is None:
            measured_penetration = float(self.contact_model.inverse(measured_force))
        gap = max(z3 - z1_hat, -self.largest_gap_error) if z1_hat - z3 >= 0 else 0.0
        return (measured_penetration + gap - self.damping_function.value(z2_hat)
                - self.stationary_penetration)

    def control(self, z1_hat, z2_hat, z3, z4, measured_force):
        f_m = max(float(measured_force), 0.0)
        # The penetration: from the force in contact; out of contact the estimated gap, which is
        # never a penetration (an estimate that says "in contact" without force is wrong).
        measured_penetration = float(self.contact_model.inverse(f_m))
        delta = measured_penetration if f_m > 0 else min(z3 - z1_hat, 0.0)
        K = float(self.contact_model.stiffness(delta))
        K_prime = float(self.contact_model.stiffness_derivative(delta))
        contact_slope = K_prime * delta + K
        h = self.damping_function
        h_prime = h.derivative(z2_hat)
        f2 = (-self.stiffness * z1_hat - self.damping * z2_hat + f_m) / self.mass
        delta_rate = z4 - z2_hat
        alpha1_dot = z2_hat + h_prime * f2
        alpha1_ddot = self._alpha1_second_derivative(
            z2_hat, f2, h_prime, h.second_derivative(z2_hat), contact_slope, delta_rate)
        force_term_rate = K_prime * delta_rate * z2_hat + K * f2
        e_p = self.position_error(z1_hat, z2_hat, z3, f_m, measured_penetration)
        return (-(self.k3 + self.k4) * (z4 - alpha1_dot) - self.k3 * self.k4 * e_p + alpha1_ddot
                - self.k4 * K * z2_hat / self.p3 - force_term_rate / self.p3)


class SwitchedDampingController(LeafSystem):
    """The switched force/vision damping controller of Section IV-B (Eqs. 55-56), sampled.

    .. pydrake_system::

        name: SwitchedDampingController
        input_ports:
        - estimated_environment_state
        - tool_state
        - measured_force
        output_ports:
        - tool_acceleration

    A periodic discrete update every ``control_period`` samples the inputs and computes u, which the
    output holds until the next update (zero-order hold; the output depends on the state only).
    Before ``start_time`` the ``hover`` law holds the tool clear of the surface; from it on, the law
    of :class:`SwitchedDampingLaw`. Sampled at the same instants as an observer whose held output is
    its prediction for the next instant, the estimate read at t_k is the one for t_k. Connect
    ``measured_force`` to a sample taken at the same instants (ForceSensor's ``force_sample``); a
    held sample on the same clock would be read one period late (Drake's simultaneous updates see
    pre-instant values).
    """

    def __init__(self, mass, stiffness, damping, contact_model, damping_function,
                 k3=20.0, k4=20.0, p3=40000.0, stationary_force=15.0, control_period=0.004,
                 start_time=2.0, hover=None, approach_speed=None):
        super().__init__()
        self.law = SwitchedDampingLaw(mass, stiffness, damping, contact_model, damping_function,
                                      k3=k3, k4=k4, p3=p3, stationary_force=stationary_force,
                                      approach_speed=approach_speed)
        self.control_period = _require_positive("control_period", control_period)
        self.start_time = _start_time(start_time)
        self.hover = hover if hover is not None else HoverLaw()
        self._estimated_environment_state = self.DeclareVectorInputPort(
            "estimated_environment_state", 2)
        self._tool_state = self.DeclareVectorInputPort("tool_state", 2)
        self._measured_force = self.DeclareVectorInputPort("measured_force", 1)
        self._command = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(self.control_period, 0.0, self._update)
        self._tool_acceleration = self.DeclareStateOutputPort("tool_acceleration", self._command)

    def get_estimated_environment_state_input_port(self):
        return self._estimated_environment_state

    def get_tool_state_input_port(self):
        return self._tool_state

    def get_measured_force_input_port(self):
        return self._measured_force

    def get_tool_acceleration_output_port(self):
        return self._tool_acceleration

    def command(self, context, time):
        """The u this controller computes at ``time`` from the inputs in ``context``."""
        z3, z4 = self._tool_state.Eval(context)
        # A small tolerance so that the update at exactly start_time already runs the damping law.
        if time < self.start_time - 1e-9:
            return self.hover.control(z3, z4)
        z1_hat, z2_hat = self._estimated_environment_state.Eval(context)
        force = self._measured_force.Eval(context)[0]
        return self.law.control(z1_hat, z2_hat, z3, z4, force)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector().SetAtIndex(0, self.command(context, context.get_time()))
