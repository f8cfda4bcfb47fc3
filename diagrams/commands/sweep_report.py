"""The report of a sweep: ``summary.md``, the pass-rate map of each pair of swept fields and each
metric against each swept field (PNG), from the rows of ``results.jsonl``."""

import itertools
import json
from pathlib import Path

import numpy as np

from active_damping.diagrams.running.metrics import worst_over_runs
from active_damping.diagrams.running.plots import subplots
from active_damping.diagrams.running.results import write_atomically
from active_damping.diagrams.scenario.criteria import METRIC_UNITS
from active_damping.diagrams.running.report import write_sweep_report

METRICS = ("peak_force", "contact_losses", "residual_amplitude", "stationary_force_error",
           "estimation_rms", "settling_after_contact")


def _number(value):
    """A swept value as a number for an axis: a one-element list is its element."""
    if isinstance(value, list) and len(value) == 1:
        value = value[0]
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _label(value):
    if isinstance(value, list) and len(value) == 1:
        value = value[0]
    return json.dumps(value) if not isinstance(value, str) else value


def _ordered(values):
    """Labels in the order of their numbers where they are numbers."""
    def key(label):
        try:
            number = _number(json.loads(label))
        except ValueError:
            number = None
        return (0, number, label) if number is not None else (1, 0.0, label)
    return sorted(values, key=key)


def _file_part(name):
    return name.replace(".", "_").replace("[", "").replace("]", "")


def _pass_rate_name(a, b):
    return f"pass_rate_{_file_part(a)}__{_file_part(b)}.png"


def _metrics_name(a):
    return f"metrics_{_file_part(a)}.png"


def report_names(axes) -> list:
    """The files the report writes for these swept fields."""
    return (["summary.md", "report.html"]
            + [_pass_rate_name(a, b) for a, b in itertools.combinations(axes, 2)]
            + [_metrics_name(a) for a in axes])


def pass_rate_map(rows, a, b, path):
    """The fraction of runs that pass at each (a, b), over the seeds and the other fields."""
    values_a = _ordered({_label(r["overrides"].get(a)) for r in rows})
    values_b = _ordered({_label(r["overrides"].get(b)) for r in rows})
    rate = np.full((len(values_b), len(values_a)), np.nan)
    for i, vb in enumerate(values_b):
        for j, va in enumerate(values_a):
            cell = [r["passed"] for r in rows if _label(r["overrides"].get(a)) == va
                    and _label(r["overrides"].get(b)) == vb]
            if cell:
                rate[i, j] = np.mean(cell)
    figure, axis = subplots(figsize=(1.2 + 0.9 * len(values_a), 1.0 + 0.6 * len(values_b)))
    image = axis.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    for (i, j), value in np.ndenumerate(rate):
        if np.isfinite(value):
            axis.text(j, i, f"{value:.0%}", ha="center", va="center", fontsize=8)
    axis.set_xticks(range(len(values_a)), values_a, fontsize=7, rotation=30)
    axis.set_yticks(range(len(values_b)), values_b, fontsize=7)
    axis.set_xlabel(a)
    axis.set_ylabel(b)
    axis.set_title("pass rate", fontsize=9)
    figure.colorbar(image, ax=axis, fraction=0.05)
    figure.tight_layout()
    write_atomically(path, lambda p: figure.savefig(p, dpi=110, format="png"))


def metric_plots(rows, axis_name, path):
    """Each metric against one swept field (a point a run; red where the run failed)."""
    ok = [r for r in rows if r["status"] == "ok" and _number(r["overrides"].get(axis_name))
          is not None]
    figure, axes = subplots(2, 3, figsize=(10, 5.5))
    for plot, metric in zip(axes.ravel(), METRICS):
        x = [_number(r["overrides"][axis_name]) for r in ok]
        _, unit, scale = METRIC_UNITS.get(metric, ("", "", 1.0))
        y = [None if r["metrics"].get(metric) is None else scale * r["metrics"][metric]
             for r in ok]
        colour = ["tab:green" if r["passed"] else "tab:red" for r in ok]
        points = [(xi, yi, c) for xi, yi, c in zip(x, y, colour) if yi is not None]
        if points:
            xs, ys, cs = zip(*points)
            plot.scatter(xs, ys, c=cs, s=14)
        plot.set_title(f"{metric} ({unit})" if unit else metric, fontsize=9)
        plot.set_xlabel(axis_name, fontsize=8)
        plot.grid(True, alpha=0.3)
    figure.tight_layout()
    write_atomically(path, lambda p: figure.savefig(p, dpi=100, format="png"))


def summary(rows, plan, axes, wall_time) -> str:
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] == "failed"]
    passed = [r for r in rows if r["passed"]]
    lines = [f"# Sweep of `{plan.scenario}`", "",
             f"{len(rows)} runs ({len(ok)} ran, {len(failed)} raised), {len(passed)} passed "
             f"({len(passed) / max(len(rows), 1):.0%}); {plan.seeds} seed(s) each."]
    if wall_time is not None:
        lines.append(f"Wall time of this invocation: {wall_time:.1f} s.")
    if plan.overrides:
        lines += ["", "Every run: " + ", ".join(f"`{k}={json.dumps(v)}`"
                                               for k, v in plan.overrides.items())]
    for name in axes:
        lines += ["", f"## {name}", "", "| value | runs | passed | peak force (N, max) | "
                  "residual (mm, max) | force error (N, max abs) |", "|---|---|---|---|---|---|"]
        for value in _ordered({_label(r["overrides"].get(name)) for r in rows}):
            group = [r for r in rows if _label(r["overrides"].get(name)) == value]
            good = [r["metrics"] for r in group if r["status"] == "ok"]

            def largest(metric, scale=1.0):
                value = worst_over_runs(good, metric)
                return "-" if value is None else f"{scale * float(value):.3g}"

            lines.append(f"| {value} | {len(group)} | {sum(r['passed'] for r in group)} | "
                         f"{largest('peak_force')} | {largest('residual_amplitude', 1e3)} | "
                         f"{largest('stationary_force_error')} |")
    if failed:
        lines += ["", "## Runs that raised", ""]
        lines += [f"- `{r['run']}` {json.dumps(r['overrides'])} seed {r['seed']}: {r['error']}"
                  for r in failed[:50]]
    return "\n".join(lines) + "\n"


def write_report(rows, plan, axes, folder: Path, wall_time=None):
    text = summary(rows, plan, axes, wall_time)
    write_atomically(folder / "summary.md", lambda p: Path(p).write_text(text))
    for a, b in itertools.combinations(axes, 2):
        pass_rate_map(rows, a, b, folder / _pass_rate_name(a, b))
    for name in axes:
        metric_plots(rows, name, folder / _metrics_name(name))
    write_sweep_report(folder, text, [name for name in report_names(axes)
                                      if name.endswith(".png")], f"sweep of {plan.scenario}")
