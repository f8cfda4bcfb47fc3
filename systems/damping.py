"""The damping function h(z2) of the virtual control alpha1 = z1 + h(z2) (paper Eqs. 12-16)."""

from __future__ import annotations

import numpy as np


class DampingFunction:
    """h(v), a penetration (m) that makes the contact force oppose the environment's velocity v = z2.

    Built from piecewise second-order polynomials in w = -v (the speed along -contact_normal):

    - w <= 0: h = 0 (property 15: no force while the environment moves away from the tool);
    - 0 < w <= smoothing_velocity: h = a w^2 / (2 smoothing_velocity), so h' is continuous at 0;
    - up to the start of the saturation blend: h = a (w - smoothing_velocity / 2), a = active_damping /
      contact_stiffness, i.e. about ``active_damping`` N s/m of extra damping through K h;
    - over ``saturation_blend`` (m/s) the slope falls linearly to 0, and beyond it h stays at
      max_force / contact_stiffness, so the commanded force K h never exceeds ``max_force``.

    h and h' are continuous everywhere, h'' is piecewise constant, 0 <= h <= max_force / stiffness and
    |h'| <= a (properties 14-16). With ``two_sided=True`` the function is extended as an odd function,
    h(v) = -h(-v) for v > 0: it violates (14)-(15), as the paper's discussion suggests, to damp small
    oscillations in both directions around a stationary contact force; z2 h(z2) <= 0 still holds.
    """

    def __init__(self, contact_stiffness, active_damping=200.0, max_force=35.0,
                 smoothing_velocity=0.005, saturation_blend=0.05, two_sided=False):
        for name, value in (("contact_stiffness", contact_stiffness),
                            ("active_damping", active_damping), ("max_force", max_force),
                            ("smoothing_velocity", smoothing_velocity),
                            ("saturation_blend", saturation_blend)):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be positive, got {value}")
        self.contact_stiffness = float(contact_stiffness)
        self.active_damping = float(active_damping)
        self.max_force = float(max_force)
        self.two_sided = bool(two_sided)
        self.slope = self.active_damping / self.contact_stiffness
        self.saturation = self.max_force / self.contact_stiffness
        self.smoothing_velocity = float(smoothing_velocity)
        self.saturation_blend = float(saturation_blend)
        # Where the linear piece ends: the three pieces add up to the saturation level.
        linear_end = (self.saturation / self.slope + 0.5 * self.smoothing_velocity
                      - 0.5 * self.saturation_blend)
        if linear_end < self.smoothing_velocity:
            raise ValueError(
                f"smoothing_velocity + saturation_blend must be <= 2 max_force / active_damping = "
                f"{2 * self.max_force / self.active_damping:.4g} m/s, got "
                f"{self.smoothing_velocity + self.saturation_blend:.4g}")
        # Joints of the pieces in w, and the polynomial h = c0 + c1 (w - w_j) + c2 (w - w_j)^2 on each.
        w0 = self.smoothing_velocity
        w1 = linear_end
        w2 = w1 + self.saturation_blend
        a = self.slope
        self.joints = np.array([0.0, w0, w1, w2])
        self._coefficients = np.array([
            [0.0, 0.0, a / (2 * w0)],
            [a * w0 / 2, a, 0.0],
            [a * (w1 - w0 / 2), a, -a / (2 * self.saturation_blend)],
            [self.saturation, 0.0, 0.0],
        ])
        self._scalar_coefficients = [tuple(map(float, row)) for row in self._coefficients]
        self._scalar_joints = [float(j) for j in self.joints]

    def _pieces(self, w):
        index = np.clip(np.searchsorted(self.joints, w, side="right") - 1, 0, 3)
        c = self._coefficients[index]
        s = w - self.joints[index]
        return c, s

    def _one_sided(self, w, order):
        """h and its derivatives with respect to w, for w >= 0."""
        c, s = self._pieces(w)
        if order == 0:
            return c[..., 0] + s * (c[..., 1] + s * c[..., 2])
        if order == 1:
            return c[..., 1] + 2 * s * c[..., 2]
        return 2 * c[..., 2]

    def _evaluate_scalar(self, v, order):
        w = abs(v)
        if v > 0 and not self.two_sided:
            return 0.0
        index = 0
        while index < 3 and w >= self.joints[index + 1]:
            index += 1
        c0, c1, c2 = self._scalar_coefficients[index]
        s = w - self._scalar_joints[index]
        if order == 0:
            value = c0 + s * (c1 + s * c2)
        elif order == 1:
            value = c1 + 2.0 * s * c2
        else:
            value = 2.0 * c2
        if v > 0:
            return -value
        return -value if order == 1 else value

    def _evaluate(self, v, order):
        if np.ndim(v) == 0:
            return self._evaluate_scalar(float(v), order)
        v = np.asarray(v, dtype=float)
        w = np.abs(v)
        value = self._one_sided(w, order)
        moving_away = v > 0
        # d/dv = -d/dw for v < 0. Odd extension for v > 0: h(v) = -h1(v), h' = -h1'(v), h'' = -h1''(v).
        sign_negative = (-1.0) ** order
        if self.two_sided:
            result = np.where(moving_away, -value, sign_negative * value)
        else:
            result = np.where(moving_away, 0.0, sign_negative * value)
        return float(result) if result.ndim == 0 else result

    def value(self, v):
        """h(v), in m."""
        return self._evaluate(v, 0)

    def derivative(self, v):
        """dh/dv, in s."""
        return self._evaluate(v, 1)

    def second_derivative(self, v):
        """d^2h/dv^2, in s^2/m."""
        return self._evaluate(v, 2)

    def __repr__(self):
        return (f"DampingFunction(contact_stiffness={self.contact_stiffness}, "
                f"active_damping={self.active_damping}, max_force={self.max_force}, "
                f"two_sided={self.two_sided})")
