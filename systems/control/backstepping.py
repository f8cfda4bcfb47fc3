"""The backstepping damping laws of Section III (full state) and Section IV-B (switched,
observer-based), as plain Python, and their parameters.

Physical units throughout: the environment obeys ``m dz2/dt = -k z1 - d z2 + Psi(delta)`` and the
energy-based Lyapunov function is ``V1 = k z1^2 / 2 + m z2^2 / 2``. The time derivatives below are
derived from the definitions of alpha1, eps3 and eps4, not transcribed from the paper (whose Eq. 27
multiplies ``K'(delta) delta + K(delta)`` by f3 where ``d delta / dt = z4 - z2`` belongs).

The parameter dataclasses (:class:`BacksteppingGains`, :class:`HoverParameters`,
:class:`FullStateParameters`, :class:`SwitchedDampingParameters`) hold the defaults the laws and
the controllers in :mod:`active_damping.systems.control.controllers` use, and their checks; a scenario's ``controller``
block embeds them.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

from active_damping.systems.plant.contact import ContactModel
from active_damping.systems.control.damping import DampingFunction
from active_damping.systems.parameters import (ParameterError, require_finite, require_non_negative,
                                require_optional_positive, require_positive)


def _at_once(model, together, separately, x):
    """The three floats ``model.<together>(x)`` gives, or, for a model without that method, its
    three ``separately`` methods at x."""
    terms = getattr(model, together, None)
    values = terms(x) if terms is not None else [getattr(model, name)(x) for name in separately]
    return tuple(float(value) for value in values)


def _contact_terms(contact_model, delta):
    """(K, K', Psi) at one penetration, at once where the model can (``scalar_terms``)."""
    return _at_once(contact_model, "scalar_terms", ("stiffness", "stiffness_derivative", "force"),
                    delta)


def _damping_terms(damping_function, v):
    """(h, h', h'') at one velocity, at once where the function can (``value_and_derivatives``)."""
    return _at_once(damping_function, "value_and_derivatives",
                    ("value", "derivative", "second_derivative"), v)


@dataclass
class BacksteppingGains:
    """The backstepping gains k3, k4 (1/s) and the weight p3 of eps3^2 in V2 (Eq. 22)."""

    k3: float = 20.0
    k4: float = 20.0
    p3: float = 40000.0

    def validate(self):
        for name in ("k3", "k4", "p3"):
            require_positive(name, getattr(self, name))
        return self


@dataclass
class HoverParameters:
    """The PD law that holds the tool at ``hover_z3`` (m) before a damping law starts:
    u = -hover_stiffness (z3 - hover_z3) - hover_damping z4 (1/s^2, 1/s)."""

    hover_z3: float = -0.05
    hover_stiffness: float = 400.0
    hover_damping: float = 40.0

    def validate(self):
        require_finite("hover_z3", self.hover_z3)
        require_positive("hover_stiffness", self.hover_stiffness)
        require_positive("hover_damping", self.hover_damping)
        return self


@dataclass
class FullStateParameters(BacksteppingGains):
    """The full-state law of Eq. (30): p4 (None: the smallest admissible p3 / (4 k3 k4)) and the
    time it starts (s; the hover law before)."""

    p4: Optional[float] = None
    start_time: float = 0.0

    def validate(self):
        BacksteppingGains.validate(self)
        require_non_negative("start_time", self.start_time)
        require_optional_positive("p4", self.p4)
        smallest = self.p3 / (4.0 * self.k3 * self.k4)
        if self.p4 is not None and self.p4 < smallest * (1.0 - 1e-12):
            raise ParameterError("p4", f"must be >= p3 / (4 k3 k4) = {smallest:.6g} for "
                                 f"dV3/dt <= 0, got {self.p4:.6g}")
        return self


@dataclass
class SwitchedDampingParameters(BacksteppingGains):
    """The switched law of Eqs. (55)-(56): the stationary contact force f_s (N, the paper's
    "additional constant term"), the sampling period (s), the start time (s; the hover law
    before) and, optionally, a limit on the approach speed (m/s; None: the paper's law)."""

    start_time: float = 2.0
    stationary_force: float = 15.0
    control_period: float = 0.004
    approach_speed: Optional[float] = None
    # Measured forces at or below this (N) count as no contact (None: the paper's step at 0 N).
    contact_threshold: Optional[float] = None
    # Use the observer's online estimate of (m, k, d) instead of the model's (an option beyond
    # the paper; needs an observer that estimates them).
    use_estimated_parameters: bool = False

    def validate(self):
        BacksteppingGains.validate(self)
        require_non_negative("start_time", self.start_time)
        require_non_negative("stationary_force", self.stationary_force)
        require_positive("control_period", self.control_period)
        require_optional_positive("approach_speed", self.approach_speed)
        require_optional_positive("contact_threshold", self.contact_threshold)
        return self


def _start_time(value):
    """A validated start time of a damping law; inf means never."""
    if np.isnan(value) or value < 0:
        raise ParameterError("start_time", f"must be non-negative (inf: never), got {value}")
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

    def _alpha1_second_derivative(self, z2, f2, h_prime, h_second, contact_slope, delta_rate,
                                  parameters=None):
        """d^2 alpha1 / dt^2 = f2 + h'' f2^2 + h' df2/dt with
        df2/dt = (-k z2 - d f2 + Psi'(delta) d delta/dt) / m (the corrected Eqs. 27 and 48);
        (m, k, d) are the model's unless ``parameters`` gives them."""
        m, k, d = parameters or (self.mass, self.stiffness, self.damping)
        f2_dot = (-k * z2 - d * f2 + contact_slope * delta_rate) / m
        return f2 + h_second * f2**2 + h_prime * f2_dot

    def __init__(self, mass, stiffness, damping, contact_model: ContactModel,
                 damping_function: DampingFunction, k3, k4, p3):
        self.mass = require_positive("mass", mass)
        self.stiffness = require_positive("stiffness", stiffness)
        self.damping = require_non_negative("damping", damping)
        self.contact_model = contact_model
        self.damping_function = damping_function
        self.k3 = require_positive("k3", k3)
        self.k4 = require_positive("k4", k4)
        self.p3 = require_positive("p3", p3)


class BacksteppingLaw(_DesignParameters):
    """The full-state backstepping law u(z) of Eq. (30) and its Lyapunov function V3 (Eq. 28).

    ``u`` is chosen so that d eps4/dt = -k4 eps4 exactly, which gives
    dV3/dt = -W - k3 p3 eps3^2 - k4 p4 eps4^2 + p3 eps3 eps4 <= 0 for p4 >= p3 / (4 k3 k4) (Eq. 31).
    """

    def __init__(self, mass, stiffness, damping, contact_model: ContactModel,
                 damping_function: DampingFunction, k3=BacksteppingGains.k3,
                 k4=BacksteppingGains.k4, p3=BacksteppingGains.p3, p4=FullStateParameters.p4):
        super().__init__(mass, stiffness, damping, contact_model, damping_function, k3, k4, p3)
        smallest_p4 = self.p3 / (4.0 * self.k3 * self.k4)
        if p4 is None:
            p4 = smallest_p4
        p4 = require_positive("p4", p4)
        if p4 < smallest_p4 * (1.0 - 1e-12):
            raise ParameterError("p4", f"must be >= p3 / (4 k3 k4) = {smallest_p4:.6g} for "
                                 f"dV3/dt <= 0, got {p4:.6g}")
        self.p4 = p4

    def environment_acceleration(self, z1, z2, delta):
        """dz2/dt of the model: (-k z1 - d z2 + Psi(delta)) / m."""
        force = float(self.contact_model.force(delta))
        return (-self.stiffness * z1 - self.damping * z2 + force) / self.mass

    def terms(self, z) -> BacksteppingTerms:
        z1, z2, z3, z4 = float(z[0]), float(z[1]), float(z[2]), float(z[3])
        delta = z3 - z1
        return self._terms_from((z1, z2, z3, z4), delta,
                                _contact_terms(self.contact_model, delta),
                                _damping_terms(self.damping_function, z2))

    def _terms_from(self, z, delta, contact_terms, damping_terms):
        # Plain arithmetic: floats here, or symbolic expressions for symbolic_control.
        z1, z2, z3, z4 = z
        K, K_prime, force = contact_terms
        h, h_prime, h_second = damping_terms
        # environment_acceleration, with the force computed with K.
        f2 = (-self.stiffness * z1 - self.damping * z2 + force) / self.mass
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
        return self._control_from(z, self.terms(z))

    def symbolic_control(self, z):
        """u of :meth:`control` as a Drake symbolic expression of z = [z1, z2, z3, z4] (symbolic
        Variables), the same formulas, for a law evaluated in C++; None when the contact model or
        the damping function has no symbolic form (``symbolic_terms``)."""
        delta = z[2] - z[0]
        contact_terms = getattr(self.contact_model, "symbolic_terms", lambda _: None)(delta)
        damping_terms = getattr(self.damping_function, "symbolic_terms", lambda _: None)(z[1])
        if contact_terms is None or damping_terms is None:
            return None
        z = tuple(z)
        return self._control_from(z, self._terms_from(z, delta, contact_terms, damping_terms))

    def _control_from(self, z, t: BacksteppingTerms):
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


# The terms of the switched law's u (Eq. 55), as SwitchedDampingLaw.control_terms gives them.
LAW_TERMS = ("velocity", "position", "feed_forward", "cross", "cross_rate")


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
    about ``approach_speed`` relative to the environment instead of in proportion to the gap (it
    lowers the closing speed at first contact and delays the contact).
    """

    def __init__(self, mass, stiffness, damping, contact_model: ContactModel,
                 damping_function: DampingFunction, k3=BacksteppingGains.k3,
                 k4=BacksteppingGains.k4, p3=BacksteppingGains.p3,
                 stationary_force=SwitchedDampingParameters.stationary_force,
                 approach_speed=SwitchedDampingParameters.approach_speed,
                 contact_threshold=SwitchedDampingParameters.contact_threshold):
        super().__init__(mass, stiffness, damping, contact_model, damping_function, k3, k4, p3)
        stationary_force = require_non_negative("stationary_force", stationary_force)
        if stationary_force >= damping_function.max_force:
            raise ParameterError("stationary_force", (
                f"must be below the damping function's max_force "
                f"({damping_function.max_force:g} N), got {stationary_force:g} N"))
        self.stationary_force = stationary_force
        self.stationary_penetration = float(contact_model.inverse(stationary_force))
        if approach_speed is None:
            self.largest_gap_error = np.inf
        else:
            approach_speed = require_positive("approach_speed", approach_speed)
            self.largest_gap_error = approach_speed * (self.k3 + self.k4) / (self.k3 * self.k4)
        self.approach_speed = approach_speed
        self.contact_threshold = require_optional_positive("contact_threshold", contact_threshold)

    def desired_force(self, z2_hat):
        """Psi(delta_d), the contact force the law asks for: delta_d = Psi^-1(f_s) + h(z2_hat),
        the penetration at which e_p of Eq. (56) vanishes in contact (N, model contact)."""
        penetration = self.stationary_penetration + float(self.damping_function.value(z2_hat))
        return float(self.contact_model.force(max(penetration, 0.0)))

    def position_error(self, z1_hat, z2_hat, z3, measured_force, measured_penetration=None):
        """e_p of Eq. (56), less the stationary penetration. ``measured_penetration`` is
        Psi^-1(measured_force), when the caller has it already."""
        if measured_penetration is None:
            measured_penetration = float(self.contact_model.inverse(measured_force))
        gap = max(z3 - z1_hat, -self.largest_gap_error) if z1_hat - z3 >= 0 else 0.0
        return (measured_penetration + gap - self.damping_function.value(z2_hat)
                - self.stationary_penetration)

    def contact_force(self, measured_force):
        """The measured force as the law reads it: 0 up to ``contact_threshold`` (out of
        contact), the force above it."""
        f_m = max(float(measured_force), 0.0)
        if self.contact_threshold is not None and f_m <= self.contact_threshold:
            return 0.0
        return f_m

    def control(self, z1_hat, z2_hat, z3, z4, measured_force, parameters=None):
        """u of Eq. (55) with e_p of Eq. (56); ``parameters`` (m, k, d), when given, replace the
        model's (an observer that learns them online)."""
        return sum(self.control_terms(z1_hat, z2_hat, z3, z4, measured_force, parameters))

    def control_terms(self, z1_hat, z2_hat, z3, z4, measured_force, parameters=None):
        """The five terms of u in Eq. (55), in ``LAW_TERMS``' order (m/s^2; their sum, in this
        order, is :meth:`control` to the last bit):

        - ``velocity``: -(k3 + k4) (z4 - alpha1_dot),
        - ``position``: -k3 k4 e_p (e_p of Eq. 56, the force and gap error),
        - ``feed_forward``: alpha1_ddot (the model's acceleration of alpha1, K' included),
        - ``cross``: -k4 K z2_hat / p3,
        - ``cross_rate``: -d/dt[K z2_hat] / p3 (K' included).
        """
        m, k, d = parameters or (self.mass, self.stiffness, self.damping)
        f_m = self.contact_force(measured_force)
        # The penetration: from the force in contact; out of contact the estimated gap, which is
        # never a penetration (an estimate that says "in contact" without force is wrong).
        measured_penetration = float(self.contact_model.inverse(f_m))
        delta = measured_penetration if f_m > 0 else min(z3 - z1_hat, 0.0)
        K, K_prime, _ = self.contact_model.scalar_terms(delta)
        K, K_prime = float(K), float(K_prime)
        contact_slope = K_prime * delta + K
        h = self.damping_function
        h_prime = h.derivative(z2_hat)
        f2 = (-k * z1_hat - d * z2_hat + f_m) / m
        delta_rate = z4 - z2_hat
        alpha1_dot = z2_hat + h_prime * f2
        alpha1_ddot = self._alpha1_second_derivative(
            z2_hat, f2, h_prime, h.second_derivative(z2_hat), contact_slope, delta_rate,
            (m, k, d))
        force_term_rate = K_prime * delta_rate * z2_hat + K * f2
        e_p = self.position_error(z1_hat, z2_hat, z3, f_m, measured_penetration)
        # a - b is a + (-b) in IEEE arithmetic: the sum of these is the law's expression bit for bit.
        return (-(self.k3 + self.k4) * (z4 - alpha1_dot), -(self.k3 * self.k4 * e_p), alpha1_ddot,
                -(self.k4 * K * z2_hat / self.p3), -(force_term_rate / self.p3))


class HoverLaw:
    """The approach law used before the damping controller starts: a PD hold of the tool at
    ``position`` (a z3 value), u = -stiffness (z3 - position) - damping z4 (per unit mass)."""

    def __init__(self, position=HoverParameters.hover_z3,
                 stiffness=HoverParameters.hover_stiffness, damping=HoverParameters.hover_damping):
        self.position = require_finite("hover_z3", position)
        self.stiffness = require_positive("hover_stiffness", stiffness)
        self.damping = require_positive("hover_damping", damping)

    @classmethod
    def from_parameters(cls, parameters: HoverParameters):
        return cls(parameters.hover_z3, parameters.hover_stiffness, parameters.hover_damping)

    def control(self, z3, z4):
        return -self.stiffness * (z3 - self.position) - self.damping * z4
