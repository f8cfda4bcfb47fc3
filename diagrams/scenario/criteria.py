"""Pass/fail criteria of a run (the scenario's ``criteria`` block) and the energy figures.

Each criterion is a limit on one metric; ``None`` leaves it unchecked. A metric that does not
apply to the run (``estimation_rms`` without an observer) is not checked; one that applies but has
no value (``settling_after_contact`` of a run that never settles) fails. A run that diverged fails
whatever its figures.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

from active_damping.systems.parameters import require_non_negative

# Each metric's unit: as metrics.json holds it (SI), and as the commands print it (the units the
# docs use), with the factor from the one to the other. A metric not listed has no unit.
METRIC_UNITS = {
    "peak_force": ("N", "N", 1.0), "peak_force_time": ("s", "s", 1.0),
    "first_contact_time": ("s", "s", 1.0), "settling_time": ("s", "s", 1.0),
    "settling_after_contact": ("s", "s", 1.0), "residual_amplitude": ("m", "mm", 1e3),
    "mean_final_force": ("N", "N", 1.0), "stationary_force_error": ("N", "N", 1.0),
    "estimation_rms": ("m", "mm", 1e3), "oscillation_energy_at_start": ("J", "mJ", 1e3),
    "oscillation_energy_at_end": ("J", "mJ", 1e3), "time_above_max_force": ("s", "ms", 1e3),
    "peak_desired_force": ("N", "N", 1.0), "desired_force_near_peak": ("N", "N", 1.0),
    "energy_at_first_contact": ("J", "mJ", 1e3), "energy_at_end": ("J", "mJ", 1e3),
    "energy_removed_by_tool": ("J", "mJ", 1e3), "energy_removed_by_damper": ("J", "mJ", 1e3),
    "energy_removed_by_other_forces": ("J", "mJ", 1e3),
    "energy_removed_by_stationary_force": ("J", "mJ", 1e3),
    "energy_removed_by_desired_force_variation": ("J", "mJ", 1e3),
    "energy_removed_by_force_error": ("J", "mJ", 1e3),
    "energy_removed_by_friction": ("J", "mJ", 1e3), "diverged_time": ("s", "s", 1.0),
    "wall_clock_time": ("s", "s", 1.0), "real_time_factor": ("", "x real time", 1.0),
    # Fractions: no SI unit, printed in per cent.
    "energy_account_error": ("", "%", 100.0), "energy_removed_fraction": ("", "%", 100.0),
}


def si_units() -> dict:
    """{metric: its SI unit} of the metrics that have one: what metrics.json names once."""
    return {name: si for name, (si, _, _) in METRIC_UNITS.items() if si}


def shown(name, value) -> str:
    """A metric's value in the units the docs use, with its unit (``0.773 mm``)."""
    if value is None:
        return "-"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if name not in METRIC_UNITS:
        return f"{value:.6g}" if isinstance(value, float) else str(value)
    _, unit, scale = METRIC_UNITS[name]
    value = value * scale
    if value == 0:
        value = 0.0            # never "-0"
    return f"{value:.4g}{'' if unit.startswith(('x', '%')) else ' '}{unit}"



# The criteria's metrics and their SI units ("" for a count).
UNITS = {name: METRIC_UNITS.get(name, ("",))[0] for name in (
    "peak_force", "contact_losses", "residual_amplitude", "stationary_force_error",
    "estimation_rms", "settling_after_contact", "supervisor_trips")}


@dataclass
class CriteriaConfig:
    """Limits: the peak contact force (N: the paper's 35 N limit on the desired force plus 1 N
    for the actual force's transient over it), the losses of contact after first contact, z1's
    peak to peak over the last second (m), |mean force over the last 0.5 s - stationary force|
    (N), the RMS of the z1 estimate from 0.5 s on (m), the time from first contact until z1 stays
    within 1 mm of its final value (s), the safety supervisor's trips."""

    peak_force: Optional[float] = 36.0
    contact_losses: Optional[int] = 1
    residual_amplitude: Optional[float] = 0.001
    stationary_force_error: Optional[float] = 1.0
    estimation_rms: Optional[float] = 0.0003
    settling_after_contact: Optional[float] = None
    supervisor_trips: Optional[int] = 0

    def validate(self):
        for name in UNITS:
            value = getattr(self, name)
            if value is not None:
                require_non_negative(name, value)
        return self

    def evaluate(self, metrics: dict) -> dict:
        """{name: {"limit", "value", "passed"}} for each checked criterion; ``passed`` is None
        where the metric does not apply to the run."""
        result = {}
        for name in UNITS:
            limit = getattr(self, name)
            if limit is None:
                continue
            value = metrics.get(name)
            if name == "supervisor_trips":
                value = None if value is None else len(value)
            if name in ("estimation_rms", "supervisor_trips") and value is None:
                passed = None
            elif value is None:
                passed = False
            elif name == "stationary_force_error":
                passed = bool(abs(value) <= limit)
            else:
                passed = bool(value <= limit)
            result[name] = {"limit": limit, "value": value, "passed": passed}
        return result


# The figures of the paper's Section V experiment (its Figs. 3 and 4 and text): (metric, the
# figure, what the paper reaches, the check of one run, and for a force the check of one that
# stays below the paper's, which is no miss). A scenario with compare_with_paper: true prints them
# beside its own.
PAPER_FIGURES = (
    ("peak_force", "peak contact force", "30-36 N (just below 35 N)",
     lambda m: 30.0 <= m["peak_force"] <= 36.0, lambda m: m["peak_force"] < 30.0),
    ("desired_force_near_peak", "desired force around the peak", ">= 34 N, never above 35 N",
     lambda m: 34.0 <= m["desired_force_near_peak"] and m["peak_desired_force"] <= 35.0 + 1e-9,
     lambda m: m["desired_force_near_peak"] < 34.0 and m["peak_desired_force"] <= 35.0 + 1e-9),
    ("contact_losses", "losses of contact", "<= 1", lambda m: m["contact_losses"] <= 1, None),
    ("residual_amplitude", "z1 peak to peak, last 1 s", "<= 1 mm (damped out)",
     lambda m: m["residual_amplitude"] <= 1e-3, None),
    ("mean_final_force", "mean force, last 0.5 s", "15 +- 1 N",
     lambda m: abs(m["mean_final_force"] - 15.0) <= 1.0, None),
    ("estimation_rms", "z1 estimate RMS from 0.5 s", "<= 0.3 mm",
     lambda m: m["estimation_rms"] is not None and m["estimation_rms"] <= 3e-4, None),
)


def paper_verdicts(metrics: dict) -> list:
    """[(metric, the figure, what the paper reaches, the verdict)]: "reached", "below the
    paper's" (a force lower than the paper's, no miss) or "missed"."""
    verdicts = []
    for key, title, paper, check, below in PAPER_FIGURES:
        if key not in metrics:
            # A figure this run's controller does not have (no desired force: hover, full_state).
            verdicts.append((key, title, paper, "not in this run"))
            continue
        try:
            verdict = ("reached" if check(metrics) else
                       "below the paper's" if below is not None and below(metrics) else "missed")
        except (TypeError, KeyError):      # no such figure in this run (no contact, say)
            verdict = "missed"
        verdicts.append((key, title, paper, verdict))
    return verdicts


def paper_comparison(metrics: dict) -> list[str]:
    """The paper's figures beside the run's, a line each, with its verdict."""
    width = max(len(figure[1]) for figure in PAPER_FIGURES)
    target = max(len(figure[2]) for figure in PAPER_FIGURES)
    return [f"  {title.ljust(width)}  paper {paper.ljust(target)}  this run "
            f"{shown(key, metrics[key]) if key in metrics else '-':>10}  {verdict}"
            for key, title, paper, verdict in paper_verdicts(metrics)]


def failures(metrics: dict) -> list[str]:
    """One line per failed criterion (and for a run that diverged)."""
    lines = []
    if metrics.get("diverged"):
        lines.append(f"diverged: {metrics.get('diverged_signal')} left the sane envelope at "
                     f"t = {shown('diverged_time', metrics.get('diverged_time'))}")
    for name, check in metrics.get("criteria", {}).items():
        if check["passed"] is False and name == "supervisor_trips":
            trips = "; ".join(_trip_text(trip) for trip in metrics.get("supervisor_trips", []))
            lines.append(f"criterion supervisor_trips: {check['value']} trip(s) beyond the limit "
                         f"{check['limit']:g} ({trips})")
        elif check["passed"] is False:
            absolute = name == "stationary_force_error"
            value = "none" if check["value"] is None else shown(
                name, abs(check["value"]) if absolute else check["value"])
            relation = "|value|" if absolute else "value"
            lines.append(f"criterion {name}: {relation} {value} beyond the limit "
                         f"{shown(name, check['limit'])}")
    return lines


_TRIP_VALUES = {"max_force": ("measured force", "N"), "max_force_in_safe_mode": ("measured force", "N"),
                "innovation": ("fraction of recent frames far from the estimate", ""),
                "max_speed": ("tool speed", "m/s"), "no_frames": ("newest fused frame", "s old")}


def _trip_text(trip):
    what, unit = _TRIP_VALUES.get(trip["cause"], ("value", ""))
    return (f"{trip['cause']} at t = {trip['time']:.3f} s, {what} {trip['value']:.4g}"
            + (f" {unit}" if unit else ""))


def oscillation_energy(time, z1, z2, mass, stiffness, at, final_window=0.5):
    """The environment's oscillation energy (J) about its final rest position at the time ``at``
    and at the end: k (z1 - z1_rest)^2 / 2 + m z2^2 / 2 with z1_rest the mean of z1 over the last
    ``final_window`` seconds."""
    time, z1, z2 = (np.asarray(a) for a in (time, z1, z2))
    rest = float(np.mean(z1[time >= time[-1] - final_window]))
    energy = 0.5 * stiffness * (z1 - rest) ** 2 + 0.5 * mass * z2 ** 2
    index = min(int(np.searchsorted(time, at)), time.size - 1)
    end = float(np.mean(energy[time >= time[-1] - final_window]))
    return float(energy[index]), end
