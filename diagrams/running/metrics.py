"""Figures of merit of a contact transition, computed from logged signals (plain numpy)."""

from __future__ import annotations

import math
import statistics

import numpy as np


def _window(time, start):
    return np.asarray(time) >= start


def peak_force(time, contact_force, start=0.0):
    """The largest contact force from ``start`` on, N."""
    mask = _window(time, start)
    return float(np.max(np.asarray(contact_force)[mask])) if np.any(mask) else 0.0


def first_contact_time(time, contact_force):
    """The first time the contact force is positive, or None if contact is never made."""
    in_contact = np.asarray(contact_force) > 0.0
    if not np.any(in_contact):
        return None
    return float(np.asarray(time)[np.argmax(in_contact)])


def contact_losses(time, contact_force):
    """How many times contact is lost after the first contact (force returns to zero)."""
    in_contact = np.asarray(contact_force) > 0.0
    if not np.any(in_contact):
        return 0
    after = in_contact[np.argmax(in_contact):]
    return int(np.count_nonzero(after[:-1] & ~after[1:]))


def settling_time(time, signal, tolerance=0.001, final_window=0.5):
    """The earliest time after which ``signal`` stays within ``tolerance`` of its final value (the
    mean over the last ``final_window`` seconds); None if it never settles before the end."""
    time = np.asarray(time)
    signal = np.asarray(signal)
    final = float(np.mean(signal[_window(time, time[-1] - final_window)]))
    outside = np.abs(signal - final) > tolerance
    if not np.any(outside):
        return float(time[0])
    last_outside = np.nonzero(outside)[0][-1]
    if last_outside + 1 >= time.size:
        return None
    return float(time[last_outside + 1])


def residual_amplitude(time, signal, window=1.0):
    """Peak-to-peak of ``signal`` over the last ``window`` seconds."""
    time = np.asarray(time)
    values = np.asarray(signal)[_window(time, time[-1] - window)]
    return float(np.max(values) - np.min(values))


def stationary_force_error(time, contact_force, target, window=0.5):
    """Mean contact force over the last ``window`` seconds minus ``target``, N."""
    time = np.asarray(time)
    return float(np.mean(np.asarray(contact_force)[_window(time, time[-1] - window)]) - target)


def estimation_rms(time, estimate, truth, start=0.5):
    """RMS of ``estimate - truth`` from ``start`` on."""
    mask = _window(time, start)
    error = np.asarray(estimate)[mask] - np.asarray(truth)[mask]
    return float(np.sqrt(np.mean(error**2))) if error.size else 0.0


# Figures with a sign, whose worst is their largest magnitude.
SIGNED_FIGURES = ("stationary_force_error",)


def spread_text(values, show=lambda value: f"{value:.3g}") -> str:
    """A figure over several runs as text: its value for one run, its median [min, max] for
    several (each number through ``show``); "-" when no run has it (None)."""
    values = sorted(value for value in values if value is not None)
    if not values:
        return "-"
    if len(values) == 1:
        return show(values[0])
    return f"{show(statistics.median(values))} [{show(values[0])}, {show(values[-1])}]"


def worst_over_runs(metrics, key, higher_is_better=False):
    """The worst value of the figure ``key`` over several runs' metrics (dicts; a run without the
    figure, or with None, is left out): the largest, or with ``higher_is_better`` the smallest; a
    signed figure (``SIGNED_FIGURES``) by its magnitude. None when no run has it; NaN when a run
    has NaN."""
    values = [m[key] for m in metrics if m.get(key) is not None]
    if not values:
        return None
    if any(math.isnan(value) for value in values):
        return float("nan")
    if key in SIGNED_FIGURES:
        values = [abs(value) for value in values]
    return min(values) if higher_is_better else max(values)
