"""The fault catalogue: each fault sweep's runs judged alike, one table row per swept value, and
each fault's breaking point.

Run the sweeps first (``active-damping sweep benchmarks/sweeps/fault_NAME.yaml --out DIR/fault_NAME``),
then

    .venv/bin/python benchmarks/fault_catalogue.py DIR [--markdown | --summary] [--before OLD_DIR]

Every run is judged with the scenario's criteria, the peak force allowed up to 45 N and the
estimate RMS up to 0.5 mm (a fault costs something), from the figures in ``results.jsonl``, so
sweeps of older versions (``--before``: a folder of the same sweeps run by an earlier version,
without a supervisor) are judged exactly alike. A value "holds" when every seed passes; the
breaking point is the first value, going out from the fault-free one, at which a seed fails.
Beside the criteria, each row gives the supervisor's trips and the time the contact force spent
above the supervisor's max_force (60 N), and whether a run diverged.
"""

import argparse
import json
import math
import sys
from pathlib import Path


from active_damping.diagrams.running.metrics import worst_over_runs

LIMITS = {"peak_force": 45.0, "contact_losses": 1, "residual_amplitude": 0.001,
          "stationary_force_error": 1.0, "estimation_rms": 0.0005}
SHORT = {"peak_force": "peak", "contact_losses": "losses", "residual_amplitude": "residual",
         "stationary_force_error": "force", "estimation_rms": "estimate",
         "supervisor_trips": "trips", "diverged": "diverged"}


def failed(metrics):
    """The criteria a run fails (short names), judged with LIMITS and no supervisor trip."""
    out = []
    if metrics.get("diverged"):
        out.append("diverged")
    for name, limit in LIMITS.items():
        value = metrics.get(name)
        if value is None:
            if name != "estimation_rms":
                out.append(SHORT[name])
            continue
        if (abs(value) if name == "stationary_force_error" else value) > limit:
            out.append(SHORT[name])
    if metrics.get("supervisor_trips"):
        out.append("trips")
    return out


def rows_of(folder):
    """{value label: [result rows]} of one sweep folder, in the order of the grid."""
    rows = {}
    for line in (folder / "results.jsonl").read_text().splitlines():
        row = json.loads(line)
        if row.get("status") != "ok":
            continue
        (value,) = row["overrides"].values() if len(row["overrides"]) == 1 else (
            tuple(row["overrides"].values()),)
        rows.setdefault(json.dumps(value), []).append(row)
    return rows


def _sort_key(label):
    value = json.loads(label)
    if isinstance(value, list):
        value = math.copysign(math.sqrt(sum(v * v for v in value)), sum(value))
    return value


def table(folder):
    """[(value, seeds passing / seeds, worst figures, fails, trips, time above 60 N)] of a
    sweep, by value."""
    out = []
    by_value = rows_of(folder)
    for label in sorted(by_value, key=_sort_key):
        runs = [row["metrics"] for row in by_value[label]]
        passing = sum(1 for metrics in runs if not failed(metrics))
        fails = sorted({name for metrics in runs for name in failed(metrics)})
        trips = sorted({trip["cause"] for metrics in runs
                        for trip in metrics.get("supervisor_trips", [])})
        above = [metrics.get("time_above_max_force") for metrics in runs]
        out.append({
            "value": json.loads(label), "passing": passing, "runs": len(runs),
            "peak": worst_over_runs(runs, "peak_force"),
            "residual": worst_over_runs(runs, "residual_amplitude"),
            "force": worst_over_runs(runs, "stationary_force_error"),
            "estimate": worst_over_runs(runs, "estimation_rms"),
            "fails": fails, "trips": trips,
            "above": None if None in above else max(above),
            "diverged": any(metrics.get("diverged") for metrics in runs)})
    return out


def breaking_point(rows):
    """(holds up to, first fails at) going out from the fault-free value (the one closest to 0)
    on each side: each a list of values."""
    values = [_sort_key(json.dumps(row["value"])) for row in rows]
    centre = min(range(len(rows)), key=lambda i: abs(values[i]))
    if rows[centre]["passing"] < rows[centre]["runs"]:
        return [], [rows[centre]["value"]]
    holds, fails = [], []
    for direction in (-1, 1):
        index, last = centre + direction, rows[centre]["value"]
        while 0 <= index < len(rows):
            if rows[index]["passing"] < rows[index]["runs"]:
                fails.append(rows[index]["value"])
                break
            last = rows[index]["value"]
            index += direction
        if last not in holds:
            holds.append(last)
    return holds, fails


def _format(value, scale=1.0, digits=3):
    return "-" if value is None else f"{value * scale:.{digits}g}"


def markdown(name, rows, before=None):
    lines = [f"### {name}", "",
             "| value | seeds passing | peak N | residual mm | force error N | estimate mm | "
             "fails | trips | above 60 N (ms) | before: seeds passing |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    old = {json.dumps(row["value"]): row for row in before or []}
    for row in rows:
        previous = old.get(json.dumps(row["value"]))
        lines.append(
            f"| {row['value']} | {row['passing']}/{row['runs']} | {_format(row['peak'])} | "
            f"{_format(row['residual'], 1e3)} | {_format(row['force'])} | "
            f"{_format(row['estimate'], 1e3)} | {', '.join(row['fails']) or '-'} | "
            f"{', '.join(row['trips']) or '-'} | {_format(row['above'], 1e3, 2)}"
            f"{' (diverged)' if row['diverged'] else ''} | "
            f"{'-' if previous is None else str(previous['passing']) + '/' + str(previous['runs'])}"
            f"{' (diverged)' if previous is not None and previous['diverged'] else ''} |")
    holds, fails = breaking_point(rows)
    lines += ["", f"Holds up to {holds or '-'}; first fails at {fails or '-'}."]
    if before:
        holds, fails = breaking_point(before)
        lines.append(f"Before: holds up to {holds or '-'}; first fails at {fails or '-'}.")
    return "\n".join(lines) + "\n"


def _points(rows):
    holds, fails = breaking_point(rows)
    def text(values):
        return ", ".join(str(value) for value in values) or "-"
    return f"{text(holds)} / {text(fails)}"


def summary(folder, before_folder=None):
    """One Markdown table: each sweep's breaking point, before and now."""
    lines = ["| sweep | before: holds up to / first fails at | now: holds up to / first fails at |",
             "|---|---|---|"]
    for sweep in sorted(folder.glob("fault_*")):
        if not (sweep / "results.jsonl").is_file():
            continue
        old = before_folder / sweep.name / "results.jsonl" if before_folder else None
        before = _points(table(old.parent)) if old is not None and old.is_file() else "-"
        lines.append(f"| {sweep.name.removeprefix('fault_')} | {before} | {_points(table(sweep))} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a folder holding the fault_* sweep folders")
    parser.add_argument("--before", type=Path, help="the same sweeps run by an earlier version")
    parser.add_argument("--markdown", action="store_true", help="markdown tables")
    parser.add_argument("--summary", action="store_true",
                        help="one markdown table of the breaking points, before and now")
    arguments = parser.parse_args(argv)
    if arguments.summary:
        print(summary(arguments.folder, arguments.before))
        return 0
    for sweep in sorted(arguments.folder.glob("fault_*")):
        if not (sweep / "results.jsonl").is_file():
            continue
        rows = table(sweep)
        before = None
        if arguments.before and (arguments.before / sweep.name / "results.jsonl").is_file():
            before = table(arguments.before / sweep.name)
        if arguments.markdown:
            print(markdown(sweep.name, rows, before))
        else:
            holds, fails = breaking_point(rows)
            print(f"{sweep.name}: holds up to {holds}, first fails at {fails}")
            for row in rows:
                print(f"  {row['value']}: {row['passing']}/{row['runs']} fails {row['fails']} "
                      f"trips {row['trips']} peak {_format(row['peak'])} N above 60 N "
                      f"{_format(row['above'], 1e3, 2)} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
