"""The damping function h(z2) of the virtual control alpha1 = z1 + h(z2) (paper Eqs. 12-16)."""

from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.symbolic import if_then_else

from active_damping.systems.parameters import (ParameterError, require_non_negative, require_optional_positive,
                                require_positive)


LIMITS = ("desired_force", "damping_force")


@dataclass
class DampingParameters:
    """The damping function's parameters, as a scenario's ``damping`` block states them.

    ``active_damping`` (N s/m): the damping K h adds for small speeds; ``max_force`` (N): the
    force limit; ``limit`` says what it limits: ``desired_force``, the whole desired contact force
    of a law with a stationary force f_s (f_s plus the damping term: Psi(Psi^-1(f_s) + h) <=
    max_force, the paper's Section V), or ``damping_force``, K h alone (f_s comes on top).
    ``smoothing_velocity`` (m/s): the quadratic piece near 0 of a one-sided h;
    ``saturation_blend`` (m/s): the speed range over which the slope falls to 0;
    ``two_sided`` with ``release_force`` (N): damping in both directions, see DampingFunction.
    """

    active_damping: float = 200.0
    max_force: float = 35.0
    limit: str = "desired_force"
    smoothing_velocity: float = 0.01
    saturation_blend: float = 0.04
    two_sided: bool = False
    # Two-sided only: the largest force reduction while the environment moves away (N).
    release_force: Optional[float] = None

    def validate(self):
        """Raises ParameterError naming the first invalid field."""
        for name in ("active_damping", "max_force", "saturation_blend"):
            require_positive(name, getattr(self, name))
        require_non_negative("smoothing_velocity", self.smoothing_velocity)
        if self.limit not in LIMITS:
            raise ParameterError("limit", f"must be one of {', '.join(LIMITS)}, got {self.limit!r}")
        if not self.two_sided and self.smoothing_velocity == 0:
            raise ParameterError("smoothing_velocity", "must be positive for a one-sided damping "
                                 "function (h' must be continuous at 0)")
        require_optional_positive("release_force", self.release_force)
        if self.release_force is not None and not self.two_sided:
            raise ParameterError("release_force", "applies to a two-sided damping function only "
                                 "(two_sided: true)")
        return self


class _Branch:
    """One side of h as a function of the speed w >= 0: piecewise second-order polynomials.

    - 0 < w <= smoothing: h = a w^2 / (2 smoothing) (absent when smoothing is 0);
    - then linear with slope a, continuing the first piece;
    - over ``blend`` the slope falls linearly to 0, and beyond it h stays at ``saturation``.
    h and dh/dw are continuous; d2h/dw2 is piecewise constant.
    """

    def __init__(self, slope, saturation, smoothing, blend, name):
        a = slope
        linear_end = saturation / a + 0.5 * smoothing - 0.5 * blend
        if linear_end < smoothing:
            raise ParameterError("saturation_blend", (
                f"{name}: smoothing_velocity + saturation_blend must be <= 2 * force / "
                f"active_damping = {2 * saturation / a:.4g} m/s, got {smoothing + blend:.4g}"))
        joints = []
        coefficients = []
        if smoothing > 0:
            joints.append(0.0)
            coefficients.append((0.0, 0.0, a / (2 * smoothing)))
        joints.append(smoothing)
        coefficients.append((a * smoothing / 2, a, 0.0))
        joints.append(linear_end)
        coefficients.append((a * (linear_end - smoothing / 2), a, -a / (2 * blend)))
        joints.append(linear_end + blend)
        coefficients.append((saturation, 0.0, 0.0))
        self.joints = np.array(joints)
        self.coefficients = np.array(coefficients)
        self._joint_list = list(map(float, joints))
        self._coefficient_list = list(map(tuple, self.coefficients.astype(float).tolist()))

    def evaluate(self, w, order):
        """d^order h / dw^order at speeds w >= 0 (array)."""
        index = np.clip(np.searchsorted(self.joints, w, side="right") - 1, 0, len(self.joints) - 1)
        c = self.coefficients[index]
        s = w - self.joints[index]
        if order == 0:
            return c[..., 0] + s * (c[..., 1] + s * c[..., 2])
        if order == 1:
            return c[..., 1] + 2 * s * c[..., 2]
        return 2 * c[..., 2]

    @staticmethod
    def _piece(coefficients, s):
        # (h, dh/dw, d2h/dw2) of a piece c0 + c1 s + c2 s^2 at s = w - its joint.
        c0, c1, c2 = coefficients
        return c0 + s * (c1 + s * c2), c1 + 2.0 * s * c2, 2.0 * c2

    def symbolic_all(self, w):
        """(h, dh/dw, d2h/dw2) as symbolic expressions of ``w`` (the pieces of
        :meth:`evaluate_all_scalar` chosen by nested if-then-else on the same joints)."""
        pieces = []
        for joint, coefficients in zip(self._joint_list, self._coefficient_list):
            h, h_prime, h_second = self._piece(coefficients, w - joint)
            pieces.append((h, h_prime, h_second + 0.0 * w))
        h, h_prime, h_second = pieces[-1]
        for index in range(len(pieces) - 2, -1, -1):
            beyond = w >= self._joint_list[index + 1]
            value, slope, curvature = pieces[index]
            h = if_then_else(beyond, h, value)
            h_prime = if_then_else(beyond, h_prime, slope)
            h_second = if_then_else(beyond, h_second, curvature)
        return h, h_prime, h_second

    def evaluate_all_scalar(self, w):
        """(h, dh/dw, d2h/dw2) at one speed w >= 0, from one search for its piece."""
        index = 0
        last = len(self._joint_list) - 1
        while index < last and w >= self._joint_list[index + 1]:
            index += 1
        return self._piece(self._coefficient_list[index], w - self._joint_list[index])


class DampingFunction:
    """h(v), a penetration (m) that makes the contact force oppose the environment's velocity v = z2.

    Through the contact stiffness K, ``K h`` is the extra force the controller asks for: about
    ``active_damping`` N s/m times the speed, saturating at ``max_force``. Built from piecewise
    second-order polynomials in the speed w = -v:

    - one-sided (the default): h = 0 for v >= 0 (property 15, no force while the environment moves
      away from the tool); for v < 0, h = a w^2 / (2 smoothing_velocity) up to ``smoothing_velocity``
      (so h' is continuous at 0), then linear with slope a = active_damping / contact_stiffness, then
      over ``saturation_blend`` the slope falls linearly to 0 and h stays at max_force /
      contact_stiffness. Properties (14)-(16) hold with h-bar = a.
    - ``two_sided=True``: h is linear through 0 (no smoothing needed, h'(0) = -a on both sides) and
      for v > 0 it is negative, saturating at -release_force / contact_stiffness. This violates
      (14)-(15), as the paper's discussion suggests, to damp small oscillations in both directions
      around a stationary contact force; ``release_force`` must stay below that stationary force so
      the contact is kept. z2 h(z2) <= 0 still holds, so W >= 0 in Eq. (18).

    h and h' are continuous everywhere and h'' is piecewise constant. ``saturation`` (m), when
    given, is the value h saturates at instead of max_force / contact_stiffness (see
    :func:`damping_function_for`).
    """

    def __init__(self, contact_stiffness, active_damping=DampingParameters.active_damping,
                 max_force=DampingParameters.max_force,
                 smoothing_velocity=DampingParameters.smoothing_velocity,
                 saturation_blend=DampingParameters.saturation_blend,
                 two_sided=DampingParameters.two_sided, release_force=DampingParameters.release_force,
                 saturation=None):
        parameters = DampingParameters(
            active_damping=active_damping, max_force=max_force,
            smoothing_velocity=smoothing_velocity, saturation_blend=saturation_blend,
            two_sided=two_sided, release_force=release_force)
        parameters.validate()
        self.parameters = parameters
        self.contact_stiffness = require_positive("contact_stiffness", contact_stiffness)
        self.active_damping = float(active_damping)
        self.max_force = float(max_force)
        self.two_sided = bool(two_sided)
        self.slope = self.active_damping / self.contact_stiffness
        self.saturation = (self.max_force / self.contact_stiffness if saturation is None
                           else require_positive("saturation", saturation))
        self.smoothing_velocity = float(smoothing_velocity) if not two_sided else 0.0
        self.saturation_blend = float(saturation_blend)
        self._push = _Branch(self.slope, self.saturation, self.smoothing_velocity,
                             self.saturation_blend, "push side")
        self.release_force = None
        self._release = None
        if self.two_sided:
            self.release_force = self.max_force if release_force is None else float(release_force)
            self._release = _Branch(self.slope, self.release_force / self.contact_stiffness, 0.0,
                                    self.saturation_blend, "release side")

    @property
    def joints(self):
        """The speeds (m/s, w = -v >= 0) where the push side's polynomial pieces meet."""
        return self._push.joints

    @property
    def all_joints(self):
        """Every velocity v where two polynomial pieces of h meet."""
        joints = -self._push.joints
        if self._release is not None:
            joints = np.concatenate([joints, self._release.joints])
        return np.unique(joints)

    def _evaluate(self, v, order):
        if isinstance(v, (float, int)):
            return self.value_and_derivatives(v)[order]
        v = np.asarray(v, dtype=float)
        push = self._push.evaluate(np.maximum(-v, 0.0), order) * (-1.0 if order == 1 else 1.0)
        if self._release is None:
            release = np.zeros_like(v)
        else:
            release = -self._release.evaluate(np.maximum(v, 0.0), order)
        return np.where(v > 0, release, push)

    def value(self, v):
        """h(v), in m."""
        return self._evaluate(v, 0)

    def symbolic_terms(self, v):
        """(h, dh/dv, d2h/dv2) as Drake symbolic expressions of ``v`` (a symbolic Variable or
        Expression): the formulas of :meth:`value_and_derivatives`, for a law evaluated in C++."""
        push = self._push.symbolic_all(-v)
        push = (push[0], -push[1], push[2])
        if self._release is None:
            release = (0.0 * v, 0.0 * v, 0.0 * v)
        else:
            release = tuple(-term for term in self._release.symbolic_all(v))
        moving_away = v > 0.0
        return tuple(if_then_else(moving_away, r, p) for r, p in zip(release, push))

    def value_and_derivatives(self, v):
        """(h, dh/dv, d2h/dv2) at one velocity v (a float), from one search for its piece: what
        :meth:`value`, :meth:`derivative` and :meth:`second_derivative` give, together."""
        v = float(v)
        if v > 0:
            if self._release is None:
                return 0.0, 0.0, 0.0
            # h(v) = -h_r(v) for v > 0: every derivative changes sign too.
            h, h_prime, h_second = self._release.evaluate_all_scalar(v)
            return -h, -h_prime, -h_second
        # d/dv = -d/dw on the push side (v = -w).
        h, h_prime, h_second = self._push.evaluate_all_scalar(-v)
        return h, -h_prime, h_second

    def derivative(self, v):
        """dh/dv, in s."""
        return self._evaluate(v, 1)

    def second_derivative(self, v):
        """d^2h/dv^2, in s^2/m."""
        return self._evaluate(v, 2)

    def __repr__(self):
        return (f"DampingFunction(contact_stiffness={self.contact_stiffness}, "
                f"active_damping={self.active_damping}, max_force={self.max_force}, "
                f"two_sided={self.two_sided}, release_force={self.release_force})")


def damping_function_for(parameters: DampingParameters, contact_model, stationary_force=0.0):
    """The DampingFunction a law with the model contact ``contact_model`` and the stationary
    force ``stationary_force`` uses. Its slope comes from the model's reference stiffness. With
    ``limit: desired_force`` h saturates at Psi^-1(max_force) - Psi^-1(stationary_force), so that
    the desired contact force Psi(Psi^-1(f_s) + h) never exceeds max_force; with
    ``limit: damping_force`` at max_force / K (K h <= max_force, f_s on top)."""
    parameters.validate()
    saturation = None
    if parameters.limit == "desired_force":
        if not stationary_force < parameters.max_force:
            raise ParameterError("max_force", (
                f"the desired-force limit {parameters.max_force:g} N must exceed the stationary "
                f"force {stationary_force:g} N"))
        saturation = float(contact_model.inverse(parameters.max_force)
                           - contact_model.inverse(stationary_force))
    return DampingFunction(
        contact_model.reference_stiffness(), active_damping=parameters.active_damping,
        max_force=parameters.max_force, smoothing_velocity=parameters.smoothing_velocity,
        saturation_blend=parameters.saturation_blend, two_sided=parameters.two_sided,
        release_force=parameters.release_force, saturation=saturation)


class NoDamping:
    """h = 0: no active damping (a force-regulation law with the same structure). ``max_force``
    (N) is kept for the laws that check their stationary force against it."""

    def __init__(self, max_force=DampingParameters.max_force):
        self.max_force = require_positive("max_force", max_force)
        self.two_sided = False

    def value(self, v):
        return 0.0 * np.asarray(v, dtype=float) if np.ndim(v) else 0.0

    derivative = value
    second_derivative = value

    def value_and_derivatives(self, v):
        return 0.0, 0.0, 0.0

    def symbolic_terms(self, v):
        return 0.0 * v, 0.0 * v, 0.0 * v

    def __repr__(self):
        return f"NoDamping(max_force={self.max_force})"
