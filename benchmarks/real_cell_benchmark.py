"""The real cell's acceptance cases on ``paper_improved_synthetic`` (the tracker's measured noise),
with the observer's real-cell options (the force sensor as a measurement, the disturbance, the
camera's clock offset) and without them: pushes and pulls of 20 and 40 N for 0.1 s at 4 s, a push
of 80 N with the run going on to 8 s, a camera clock 10 and 40 ms off either way, 40 % tracker
outliers, and the nominal run. Each cell is the median [min, max] over the seeds.

    .venv/bin/python benchmarks/real_cell_benchmark.py [--seeds 5] [--workers 2] [--markdown]

Columns: the runs that tripped the supervisor; the peak contact force and the time above
``supervisor.max_force`` (60 N); the residual z1 peak to peak over the last 1 s and the stationary
force error over the last 0.5 s; the estimate's RMS from 0.5 s on and from 1 s after the first
contact; the estimated clock offset at the end; the learned (m, k, d) at the end against their
values just before the push (the largest relative change).
"""

import argparse
import os
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

SCENARIO = "paper_improved_synthetic"
PUSH = {"faults.push_time": 4.0, "faults.push_duration": 0.1}
CASES = (
    ("nominal", {}),
    ("push 20 N", {**PUSH, "faults.push_force": 20.0}),
    ("pull 20 N", {**PUSH, "faults.push_force": -20.0}),
    ("push 40 N", {**PUSH, "faults.push_force": 40.0}),
    ("pull 40 N", {**PUSH, "faults.push_force": -40.0}),
    ("push 80 N, 8 s", {**PUSH, "faults.push_force": 80.0, "simulation.duration": 8.0}),
    ("clock +10 ms", {"faults.timestamp_offset": 0.01}),
    ("clock -10 ms", {"faults.timestamp_offset": -0.01}),
    ("clock +40 ms", {"faults.timestamp_offset": 0.04}),
    ("clock -40 ms", {"faults.timestamp_offset": -0.04}),
    ("40 % outliers", {"faults.outlier_rate": 0.4, "faults.outlier_magnitude": 0.02}),
)
# The observer as it was before the real-cell options: the force only the model's input.
WITHOUT = {"sensing.observer.force_measurement": False,
           "sensing.observer.estimate_clock_offset": False,
           "sensing.observer.disturbance_std": None}


def run(job):
    overrides, seed = job
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from active_damping import load_scenario, simulate
    scenario = load_scenario(SCENARIO, {**overrides, "seed": seed})
    result = simulate(scenario)
    metrics = result.metrics()
    t = result.time
    first = metrics["first_contact_time"]
    after = t >= (first if first is not None else t[-1]) + 1.0
    error = result.z1_estimate - result.z1
    figures = {
        "tripped": bool(metrics.get("supervisor_trips")),
        "peak": metrics["peak_force"],
        "above": metrics.get("time_above_max_force") or 0.0,
        "residual": metrics["residual_amplitude"],
        "force": abs(metrics["stationary_force_error"]),
        "estimate": metrics["estimation_rms"],
        "estimate_in_contact": float(np.sqrt(np.mean(error[after] ** 2))) if after.any()
        else float("nan"),
        "offset": metrics.get("clock_offset_estimate"),
        "parameters": float("nan"),
    }
    if "mass_estimate" in result.extra and "faults.push_force" in overrides:
        names = ("mass_estimate", "stiffness_estimate", "damping_estimate")
        before = np.searchsorted(t, overrides["faults.push_time"]) - 1
        figures["parameters"] = max(abs(result.extra[n][-1] / result.extra[n][before] - 1.0)
                                    for n in names)
    return figures


def cell(values, scale=1.0, digits=3):
    values = [v * scale for v in values if v is not None and v == v]
    if not values:
        return "-"
    fmt = f"{{:.{digits}g}}"
    return (f"{fmt.format(statistics.median(values))} "
            f"[{fmt.format(min(values))}, {fmt.format(max(values))}]")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--markdown", action="store_true", help="print the Markdown table only")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.workers < 1:
        parser.error("--seeds and --workers must be at least 1")
    jobs = [(label, configuration, {**overrides, **extra}, seed)
            for label, overrides in CASES
            for configuration, extra in (("with", {}), ("without", WITHOUT))
            for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        figures = list(pool.map(run, [(overrides, seed) for _, _, overrides, seed in jobs]))
    by_case = {}
    for (label, configuration, _, _), result in zip(jobs, figures):
        by_case.setdefault((label, configuration), []).append(result)
    header = ("| case | observer | tripped | peak N | above 60 N ms | resid mm | \\|dF\\| N "
              "| est mm | est in contact mm | offset ms | parameters % |")
    print(header)
    print("|" + "---|" * 11)
    for label, _ in CASES:
        for configuration in ("with", "without"):
            runs = by_case[(label, configuration)]
            column = lambda name: [r[name] for r in runs]  # noqa: E731
            print(f"| {label} | {configuration} | {sum(column('tripped'))}/{len(runs)} | "
                  f"{cell(column('peak'))} | {cell(column('above'), 1e3)} | "
                  f"{cell(column('residual'), 1e3)} | {cell(column('force'))} | "
                  f"{cell(column('estimate'), 1e3)} | {cell(column('estimate_in_contact'), 1e3)} "
                  f"| {cell(column('offset'), 1e3)} | {cell(column('parameters'), 100)} |")
    if not args.markdown:
        print(f"\n{SCENARIO}, seeds 0-{args.seeds - 1}; 'without': {WITHOUT}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
