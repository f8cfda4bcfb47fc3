"""The logged outcome of one simulated contact transition."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from active_damping.diagrams.running import metrics as m
from active_damping.diagrams.scenario.criteria import oscillation_energy, si_units

SIGNALS = ("time", "z1", "z2", "z3", "z4", "contact_force", "measured_force", "z1_estimate",
           "z2_estimate")


def write_atomically(path, write):
    """Calls ``write(temporary_path)`` and renames the result to ``path``: whole or not at all."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix,
                                         dir=path.parent)
    os.close(handle)
    try:
        write(temporary)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise


def plain(value, non_finite_as_none=False):
    """``value`` for JSON: numpy scalars as Python ones, through dicts, lists and tuples (tuples
    become lists); with ``non_finite_as_none``, infinite and NaN floats as None (strict JSON)."""
    if isinstance(value, dict):
        return {k: plain(v, non_finite_as_none) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, non_finite_as_none) for v in value]
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if non_finite_as_none and isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def energy_account(ledger, first_contact) -> dict:
    """From first contact to the end (from the start without contact): the environment's energy
    then and at the end, the energy the tool took out of it (minus the contact force's work), the
    energy its dampers took out, that of any other force (a push), on a multibody plant with
    Drake's contact the energy its friction took out, and how far the account is from closing,
    as a fraction of the energy at its start (E_start - E_end = the removed ones)."""
    time = np.asarray(ledger.time)
    start = 0 if first_contact is None else min(int(np.searchsorted(time, first_contact)),
                                                time.size - 1)
    def over(values):
        values = np.asarray(values)
        return float(values[-1] - values[start])
    energy_start, energy_end = ledger.energy[start], ledger.energy[-1]
    by_tool, by_damper, by_others = -over(ledger.contact_work), over(ledger.damper_loss), \
        -over(ledger.other_work)
    by_friction = 0.0 - over(ledger.friction_work) if ledger.contact_in_plant else 0.0
    error = (energy_start - energy_end) - (by_tool + by_damper + by_others + by_friction)
    account = {"energy_at_first_contact": energy_start, "energy_at_end": energy_end,
               "energy_removed_by_tool": by_tool, "energy_removed_by_damper": by_damper,
               "energy_removed_by_other_forces": by_others}
    if ledger.contact_in_plant:
        account["energy_removed_by_friction"] = by_friction
    account["energy_account_error"] = error / energy_start if energy_start > 0 else None
    return account


def tool_work_split(time, z1, penetration, desired_force, stationary_force, first_contact,
                    removed_by_tool) -> dict:
    """The energy the tool removed (``removed_by_tool``, J, from the ledger) split by the parts of
    the contact force f_c = f_s + (f_d - f_s) + (f_c - f_d): the stationary force f_s, the law's
    desired force's variation about it (for the switched law, the damping function h's share) and
    the force error, what the contact did that the law did not ask for (the impact, the lag).
    The first two are summed over the log's steps, each step weighted by the part of it the box
    spends in contact (the penetration z3 - z1 taken linear over the step), with the desired
    force held over each step as the law held it (a periodic log at t_k sees the value from before
    the update at t_k: the one held over the step that ends there); the error is the rest, so the
    three add up to ``removed_by_tool``."""
    if first_contact is None or time.size < 2:
        return {}
    before, after = penetration[:-1], penetration[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        crossing = np.clip(before / (before - after), 0.0, 1.0)
    # The part of each step in contact, [enter, leave] as fractions of the step: whole, none, or
    # up to / from the crossing; and of that, the part from ``first_contact`` on, where the
    # ledger's account (``removed_by_tool``) starts: the end of the first integrator step in
    # contact, after the crossing.
    enter = np.where(before > 0, 0.0, np.where(after > 0, crossing, 1.0))
    leave = np.where(after > 0, 1.0, np.where(before > 0, crossing, 0.0))
    step = np.diff(time)
    start = np.clip((first_contact - time[:-1]) / step, 0.0, 1.0)
    inside = np.clip(leave - np.maximum(enter, start), 0.0, None)
    moved = np.diff(z1) * inside
    # The work f dz of each part on the box, minus: the energy it took out.
    by_stationary = 0.0 - stationary_force * float(np.sum(moved))
    # A law that asks for f_s alone gives f_s back to within rounding: that is no variation.
    variation = desired_force[1:] - stationary_force
    variation[np.abs(variation) < 1e-9] = 0.0
    by_variation = 0.0 - float(np.sum(variation * moved))
    return {"energy_removed_by_stationary_force": by_stationary,
            "energy_removed_by_desired_force_variation": by_variation,
            "energy_removed_by_force_error": removed_by_tool - by_stationary - by_variation}


@dataclass
class SimulationResult:
    """Signals sampled every ``log_period``; z in m and m/s, forces in N, along contact_normal.

    ``extra`` holds further named signals of the same length (``lyapunov``, V3 of Eq. 28, for the
    full-state controller; ``q1``-``q3``, the joint angles in rad, for the arm); ``info`` holds figures of the run rather than of the transition
    (wall-clock time, real-time factor, integrator steps), reported with the metrics.
    ``z1_estimate`` and ``z2_estimate`` are what the controller used: the observer's estimate, or
    the true state when the scenario has no observer (then ``estimation_rms`` is None).
    """

    time: np.ndarray
    z1: np.ndarray
    z2: np.ndarray
    z3: np.ndarray
    z4: np.ndarray
    contact_force: np.ndarray
    measured_force: np.ndarray
    z1_estimate: np.ndarray
    z2_estimate: np.ndarray
    damping_start_time: float
    stationary_force: float = 0.0
    scenario_name: str = ""
    has_observer: bool = True
    extra: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    # What the run monitor saw at every integrator step (active_damping.diagrams.running.monitor.ContactRecord).
    contact: object = None
    # The scenario's pass/fail limits (active_damping.diagrams.scenario.criteria.CriteriaConfig), if any.
    criteria: object = None
    # The true contact mass (kg) and its spring (N/m), for the oscillation's energy.
    environment_mass: float = None
    environment_stiffness: float = None
    # The safety supervisor's trips: [{"time", "cause", "value"}] (None: no supervisor).
    supervisor_trips: list = None
    # The environment's energy account at every integrator step
    # (active_damping.diagrams.running.monitor.EnergyLedger), if the run kept one.
    energy: object = None

    def metrics(self) -> dict:
        """The figures of the transition. The peak force, the first contact and the losses of
        contact come from the run monitor (every integrator step) when the run had one, so they
        do not depend on the log's resolution; the rest from the log."""
        t, f = self.time, self.contact_force
        if self.contact is not None:
            peak, peak_time = self.contact.peak_force, self.contact.peak_time
            first, losses = self.contact.first_contact_time, self.contact.contact_losses
        else:
            peak, first, losses = m.peak_force(t, f), m.first_contact_time(t, f), m.contact_losses(t, f)
            peak_time = float(t[np.argmax(f)]) if peak > 0 else None
        settle = m.settling_time(t, self.z1)
        result = {
            "peak_force": peak,
            "peak_force_time": peak_time,
            "first_contact_time": first,
            "contact_losses": losses,
            "settling_time": settle,
            "settling_after_contact": (None if settle is None or first is None
                                       else max(0.0, settle - first)),
            "residual_amplitude": m.residual_amplitude(t, self.z1, window=1.0),
            "mean_final_force": m.stationary_force_error(t, f, 0.0, window=0.5),
            "stationary_force_error": m.stationary_force_error(t, f, self.stationary_force, 0.5),
            "estimation_rms": (m.estimation_rms(t, self.z1_estimate, self.z1, start=0.5)
                               if self.has_observer else None),
        }
        if self.environment_mass is not None and np.isfinite(self.damping_start_time) \
                and self.damping_start_time < t[-1]:
            start, end = oscillation_energy(t, self.z1, self.z2, self.environment_mass,
                                            self.environment_stiffness, self.damping_start_time)
            result["oscillation_energy_at_start"] = start
            result["oscillation_energy_at_end"] = end
            result["energy_removed_fraction"] = 1.0 - end / start if start > 0 else None
        if self.energy is not None and self.energy.time:
            result.update(energy_account(self.energy, first))
        desired = self.extra.get("desired_force")
        if desired is not None and "energy_removed_by_tool" in result:
            result.update(tool_work_split(t, self.z1, self.z3 - self.z1, desired,
                                          self.stationary_force, first,
                                          result["energy_removed_by_tool"]))
        for name in ("clock_offset", "contact_scale"):
            # The observer's estimates of the real cell's extra states, at the end of the run.
            if name in self.extra:
                result[f"{name}_estimate"] = float(self.extra[name][-1])
        if self.supervisor_trips is not None:
            result["supervisor_trips"] = [dict(trip) for trip in self.supervisor_trips]
        if self.contact is not None:
            # Over every integrator step: how long the contact force spent above the
            # supervisor's max_force (s).
            result["time_above_max_force"] = self.contact.time_above_limit
        record = self.contact
        result["diverged"] = bool(record is not None and record.diverged)
        if result["diverged"]:
            result["diverged_signal"] = record.diverged_signal
            result["diverged_time"] = record.diverged_time
        desired = self.extra.get("desired_force")
        if desired is not None:
            result["peak_desired_force"] = float(np.max(desired))
            # The damping law's desired force around the contact-force peak (+-0.1 s): where the
            # paper sees it limited.
            result["desired_force_near_peak"] = (
                None if peak_time is None else
                float(np.max(desired[np.abs(t - peak_time) <= 0.1], initial=0.0)))
        if self.criteria is not None:
            result["criteria"] = self.criteria.evaluate(result)
            result["passed"] = (not result["diverged"]) and all(
                check["passed"] is not False for check in result["criteria"].values())
        result.update(self.info)
        return result

    def save(self, directory) -> dict:
        """Writes ``log.csv`` (every signal), ``log.npz`` and ``metrics.json``; returns the paths."""
        directory = Path(directory)
        names = list(SIGNALS) + sorted(self.extra)
        columns = np.column_stack([getattr(self, n) if n in SIGNALS else self.extra[n]
                                   for n in names])
        paths = {"log_csv": directory / "log.csv", "log_npz": directory / "log.npz",
                 "metrics": directory / "metrics.json"}
        write_atomically(paths["log_csv"], lambda p: np.savetxt(
            p, columns, delimiter=",", header=",".join(names), comments="", fmt="%.9g"))
        arrays = {n: (getattr(self, n) if n in SIGNALS else self.extra[n]) for n in names}

        def write_npz(p):
            with open(p, "wb") as stream:
                np.savez_compressed(stream, damping_start_time=self.damping_start_time, **arrays)

        write_atomically(paths["log_npz"], write_npz)
        text = json.dumps({"scenario": self.scenario_name, **self.metrics(),
                           "units": si_units()}, indent=2)
        write_atomically(paths["metrics"], lambda p: Path(p).write_text(text + "\n"))
        return paths
