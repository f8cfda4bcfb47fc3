"""Figures of a contact transition (matplotlib, headless), in the style of the paper's Figs. 3 and 4."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from active_damping.diagrams.running.results import SimulationResult, write_atomically
from active_damping.systems.control.controllers import APPROACH, CONTACT


def subplots(nrows=1, ncols=1, figsize=None, **keywords):
    """A figure and its axes, as ``pyplot.subplots`` gives them, without pyplot: no backend is
    chosen and no global figure is kept (saving a Figure needs neither)."""
    figure = Figure(figsize=figsize)
    return figure, figure.subplots(nrows, ncols, **keywords)


def _mark_start(axis, result: SimulationResult):
    if np.isfinite(result.damping_start_time) and result.damping_start_time > result.time[0]:
        axis.axvline(result.damping_start_time, color="0.6", linewidth=0.8, linestyle=":")


def _finish(figure, axis, result: SimulationResult, path, ylabel, title, legend=None,
            grid="major"):
    """The common end of every time plot: the start marker, labels, grid, legend, file."""
    _mark_start(axis, result)
    axis.set_xlabel("time (s)")
    axis.set_ylabel(ylabel)
    axis.set_title(title)
    axis.grid(True, which=grid, alpha=0.3)
    if legend:
        axis.legend(loc=legend, fontsize=8)
    figure.tight_layout()
    write_atomically(path, lambda p: figure.savefig(p, dpi=120, format="png"))


def plot_positions(result: SimulationResult, path, show_estimate=False):
    """Fig. 3: environment position z1 (dashed) and tool tip position z3 (solid), mm."""
    figure, axis = subplots(figsize=(7, 3.6))
    axis.plot(result.time, 1e3 * result.z3, "k-", linewidth=1.2, label="tool tip $z_3$")
    axis.plot(result.time, 1e3 * result.z1, "k--", linewidth=1.2, label="environment $z_1$")
    if show_estimate:
        axis.plot(result.time, 1e3 * result.z1_estimate, color="tab:blue", linewidth=0.8,
                  alpha=0.8, label=r"estimate $\hat z_1$")
    _finish(figure, axis, result, path, "position along the contact normal (mm)",
            "Environment and tool positions", legend="lower right")


PHASE_COLOURS = {APPROACH: ("approach", "#fff3c4"), CONTACT: ("contact", "#dff0d8")}


def _shade_phases(axis, result: SimulationResult):
    """Shades the damping law's approach and contact phases (its ``controller_phase`` log)."""
    phase = result.extra.get("controller_phase")
    if phase is None:
        return
    t = result.time
    changes = np.flatnonzero(np.diff(phase)) + 1
    starts = np.concatenate([[0], changes])
    ends = np.concatenate([changes, [t.size - 1]])
    labelled = set()
    for start, end in zip(starts, ends):
        label, colour = PHASE_COLOURS.get(float(phase[start]), (None, None))
        if label is None:
            continue
        axis.axvspan(t[start], t[end], color=colour, zorder=0, linewidth=0,
                     label=None if label in labelled else f"{label} phase")
        labelled.add(label)


def plot_force(result: SimulationResult, path, max_force=None, stationary_force=None):
    """Fig. 4: the contact force f_c and the damping law's desired force Psi(delta_d), N, over
    the law's phases."""
    figure, axis = subplots(figsize=(7, 3.4))
    _shade_phases(axis, result)
    axis.plot(result.time, result.contact_force, "k-", linewidth=1.0, label="contact force $f_c$")
    desired = result.extra.get("desired_force")
    if desired is not None:
        axis.step(result.time, desired, where="post", color="tab:red", linewidth=0.9,
                  label=r"desired force $\Psi(\delta_d)$")
    if not np.allclose(result.measured_force, result.contact_force):
        axis.step(result.time, result.measured_force, where="post", color="tab:orange",
                  linewidth=0.6, alpha=0.8, label="measured force")
    if max_force:
        axis.axhline(max_force, color="tab:red", linewidth=0.8, linestyle="--",
                     label=f"max force {max_force:g} N")
    if stationary_force:
        axis.axhline(stationary_force, color="tab:green", linewidth=0.8, linestyle="--",
                     label=f"stationary force {stationary_force:g} N")
    _finish(figure, axis, result, path, "force (N)", "Contact force", legend="upper right")


def plot_lyapunov(result: SimulationResult, path):
    """V3(t) along the trajectory (Eq. 28), log scale."""
    values = result.extra["lyapunov"]
    figure, axis = subplots(figsize=(7, 3.2))
    axis.semilogy(result.time, np.maximum(values, 1e-12), "k-", linewidth=1.0)
    _finish(figure, axis, result, path, "$V_3$ (J)", "Lyapunov function along the trajectory",
            grid="both")


def plot_energy(result: SimulationResult, path):
    """The environment's energy account: its mechanical energy, what the tool and the dampers
    have taken out of it since the start, and the two together with the energy left (the
    account closes when that sum stays at the initial energy)."""
    extra = result.extra
    energy = 1e3 * extra["box_energy"]
    tool, damper = 1e3 * extra["energy_removed_by_tool"], 1e3 * extra["energy_removed_by_damper"]
    figure, axis = subplots(figsize=(7, 3.6))
    axis.plot(result.time, energy, "k-", linewidth=1.0, label="environment's energy")
    axis.plot(result.time, tool, color="tab:red", linewidth=1.0, label="removed by the tool")
    axis.plot(result.time, damper, color="tab:blue", linewidth=1.0, label="removed by its damper")
    axis.plot(result.time, energy + tool + damper, color="0.6", linestyle="--", linewidth=0.8,
              label="energy + removed (the initial energy)")
    _finish(figure, axis, result, path, "energy (mJ)", "Where the environment's energy goes",
            legend="center right")


def save_image(rgb, path):
    """Writes an HxWx3 uint8 RGB array as a PNG."""
    import cv2

    def write(p):
        if not cv2.imwrite(p, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {p}")

    write_atomically(path, write)
