import numpy as np
import pytest

from diagrams import metrics


def test_force_metrics():
    t = np.linspace(0, 4, 4001)
    f = np.where((t > 1) & (t < 1.5), 30.0, 0.0) + np.where(t > 2, 15.0, 0.0)
    assert metrics.peak_force(t, f) == 30.0
    assert metrics.first_contact_time(t, f) == pytest.approx(1.001)
    assert metrics.contact_losses(t, f) == 1
    assert metrics.stationary_force_error(t, f, 15.0) == pytest.approx(0.0)
    assert metrics.first_contact_time(t, 0 * f) is None
    assert metrics.contact_losses(t, 0 * f) == 0


def test_settling_and_residual():
    t = np.linspace(0, 6, 6001)
    z = 0.02 * np.exp(-2 * t) * np.cos(14 * t)
    settle = metrics.settling_time(t, z, tolerance=0.001)
    assert abs(z[t >= settle]).max() <= 0.001 + 1e-6
    assert abs(z[t < settle][-1]) > 0.001 - 1e-4
    assert metrics.residual_amplitude(t, 0.01 * np.sin(14 * t), window=1.0) == pytest.approx(0.02, rel=1e-3)
    assert metrics.settling_time(t, 0.01 * np.sin(14 * t), tolerance=0.001) is None


def test_estimation_rms():
    t = np.linspace(0, 2, 2001)
    truth = np.sin(t)
    estimate = truth + np.where(t < 0.5, 1.0, 0.001)
    assert metrics.estimation_rms(t, estimate, truth, start=0.5) == pytest.approx(0.001)
