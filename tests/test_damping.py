import numpy as np
import pytest

from active_damping.systems.control.damping import DampingFunction

KC = 20000.0


def test_small_velocity_slope_and_saturation():
    h = DampingFunction(KC, active_damping=200.0, max_force=35.0)
    # In the linear region K h grows by about active_damping N per m/s.
    v1, v2 = -0.05, -0.10
    assert KC * (h.value(v2) - h.value(v1)) / (v1 - v2) == pytest.approx(200.0)
    assert KC * h.value(-1.0) == pytest.approx(35.0)
    assert KC * np.max(h.value(np.linspace(-5, 5, 10001))) <= 35.0 + 1e-9
    assert h.value(0.3) == 0.0 and h.derivative(0.3) == 0.0


def test_properties_14_to_16():
    h = DampingFunction(KC)
    v = np.linspace(-2.0, 2.0, 200001)
    assert np.all(h.value(v) >= 0)                      # (14)
    assert np.all(h.value(v[v > 0]) == 0)               # (15)
    assert np.max(np.abs(h.derivative(v))) <= 200.0 / KC + 1e-15   # (16), h-bar = a


@pytest.mark.parametrize("two_sided", [False, True])
def test_value_and_first_derivative_continuous_at_every_joint(two_sided):
    h = DampingFunction(KC, two_sided=two_sided)
    joints = h.all_joints
    eps = 1e-10
    for joint in joints:
        assert h.value(joint - eps) == pytest.approx(h.value(joint + eps), abs=4 * h.slope * eps)
        assert h.derivative(joint - eps) == pytest.approx(h.derivative(joint + eps), abs=1e-9)


@pytest.mark.parametrize("two_sided", [False, True])
def test_derivatives_match_finite_differences(two_sided):
    h = DampingFunction(KC, two_sided=two_sided)
    v = np.linspace(-0.4, 0.4, 4001)
    step = 1e-7
    away = np.min(np.abs(v[:, None] - np.append(h.all_joints, 0.0)[None]), axis=1) > 1e-5
    v = v[away]
    np.testing.assert_allclose(h.derivative(v), (h.value(v + step) - h.value(v - step)) / (2 * step),
                               atol=1e-9)
    np.testing.assert_allclose(h.second_derivative(v),
                               (h.derivative(v + step) - h.derivative(v - step)) / (2 * step),
                               atol=1e-5)


def test_two_sided_is_odd_and_still_dissipative():
    h = DampingFunction(KC, two_sided=True)
    v = np.linspace(-1, 1, 2001)
    np.testing.assert_allclose(h.value(v), -h.value(-v), atol=1e-15)
    assert np.all(v * h.value(v) <= 0)
    assert np.any(h.value(v) < 0)   # violates (14)-(15) by design


@pytest.mark.parametrize("kwargs, field", [
    (dict(contact_stiffness=-1.0), "contact_stiffness"),
    (dict(contact_stiffness=KC, active_damping=0.0), "active_damping"),
    (dict(contact_stiffness=KC, max_force=-35.0), "max_force"),
    (dict(contact_stiffness=KC, smoothing_velocity=0.2, saturation_blend=0.3), "saturation_blend"),
])
def test_rejects_bad_parameters(kwargs, field):
    with pytest.raises(ValueError, match=field):
        DampingFunction(**kwargs)


@pytest.mark.parametrize("two_sided", [False, True])
def test_scalar_and_array_evaluations_agree(two_sided):
    h = DampingFunction(KC, two_sided=two_sided)
    v = np.linspace(-0.5, 0.5, 1001)
    for method in (h.value, h.derivative, h.second_derivative):
        np.testing.assert_allclose([method(x) for x in v], method(v), atol=1e-15)


def test_two_sided_is_linear_through_zero_and_limits_the_release():
    h = DampingFunction(KC, two_sided=True, release_force=10.0)
    assert h.derivative(-1e-6) == pytest.approx(-200.0 / KC)
    assert h.derivative(1e-6) == pytest.approx(-200.0 / KC)
    assert h.second_derivative(1e-6) == 0.0
    assert KC * h.value(1.0) == pytest.approx(-10.0)
    assert KC * h.value(-1.0) == pytest.approx(35.0)
    with pytest.raises(ValueError, match="release_force"):
        DampingFunction(KC, release_force=10.0)
    with pytest.raises(ValueError, match="release side"):
        DampingFunction(KC, two_sided=True, release_force=1.0, saturation_blend=0.02)


@pytest.mark.parametrize("two_sided", [False, True])
def test_value_and_derivatives_at_once_equal_the_three_calls(two_sided):
    from active_damping.systems.control.damping import NoDamping
    h = DampingFunction(KC, two_sided=two_sided)
    for v in np.linspace(-0.5, 0.5, 1001):
        v = float(v)
        assert h.value_and_derivatives(v) == (h.value(v), h.derivative(v), h.second_derivative(v))
    assert NoDamping().value_and_derivatives(-0.1) == (0.0, 0.0, 0.0)
