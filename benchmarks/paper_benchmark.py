"""The paper scenario's figures over several phases of the oscillation at which the damping
controller starts, and the cost of a run; with ``--table``, the paper's figures beside the
scenario's over seeds 0 to N-1, as a Markdown table.

    .venv/bin/python benchmarks/paper_benchmark.py [--scenario paper] [--starts 2.0 2.1 ...]
                                                   [--set key=value ...]
    .venv/bin/python benchmarks/paper_benchmark.py --table [--scenario paper] [--seeds 3]
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse
import statistics

import numpy as np


from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.running.metrics import worst_over_runs
from active_damping.diagrams.scenario.criteria import PAPER_FIGURES, paper_verdicts, shown
from active_damping.diagrams.scenario.schema import load_scenario

COLUMNS = (("peak_force", "peak N", 1.0), ("peak_force_time", "peak at s", 1.0),
           ("desired_force_near_peak", "desired N", 1.0), ("contact_losses", "losses", 1.0),
           ("residual_amplitude", "p-p mm", 1e3), ("stationary_force_error", "force err N", 1.0),
           ("settling_after_contact", "settle s", 1.0), ("estimation_rms", "est mm", 1e3),
           ("real_time_factor", "x real time", 1.0))


def paper_table(scenario_name, seeds, overrides):
    """The Markdown table: each figure, the paper's, and the scenario's on every seed
    (``PAPER_FIGURES``, the figures a paper scenario's run prints beside its own)."""
    runs = [simulate(load_scenario(scenario_name, {**overrides, "seed": seed})).metrics()
            for seed in range(seeds)]
    verdicts = [paper_verdicts(metrics) for metrics in runs]
    print(f"| figure (`{scenario_name}`, seeds 0-{seeds - 1}) | the paper | median [min, max] "
          f"| reached on | below the paper's on |")
    print("|---|---|---|---|---|")
    for index, (key, title, paper, *_) in enumerate(PAPER_FIGURES):
        numbers = sorted(m[key] for m in runs if m[key] is not None)
        values = "-" if not numbers else (
            f"{shown(key, statistics.median(numbers))} [{shown(key, numbers[0])}, "
            f"{shown(key, numbers[-1])}]")
        reached = sum(1 for v in verdicts if v[index][3] == "reached")
        below = sum(1 for v in verdicts if v[index][3] == "below the paper's")
        print(f"| {title} | {paper} | {values} | {reached}/{len(runs)} | {below}/{len(runs)} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--starts", type=float, nargs="+",
                        default=list(np.round(np.linspace(2.0, 2.4, 5), 3)))
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--table", action="store_true",
                        help="the paper's figures beside the scenario's, over --seeds seeds")
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    overrides = dict(item.split("=", 1) for item in args.overrides)
    if args.table:
        paper_table(args.scenario, args.seeds, overrides)
        return
    print(f"scenario {args.scenario}, overrides {overrides}")
    print("start s  " + "  ".join(f"{title:>11}" for _, title, _ in COLUMNS))
    rows = []
    for start in args.starts:
        scenario = load_scenario(args.scenario, {**overrides, "controller.start_time": start})
        metrics = simulate(scenario).metrics()
        row = [metrics[key] for key, _, _ in COLUMNS]
        rows.append(row)
        print(f"{start:7.3f}  " + "  ".join(
            f"{'-':>11}" if value is None else f"{value * scale:11.3f}"
            for value, (_, _, scale) in zip(row, COLUMNS)))
    worst = []
    for index, (key, _, scale) in enumerate(COLUMNS):
        value = worst_over_runs([{key: row[index]} for row in rows], key, higher_is_better=key in (
            "real_time_factor", "desired_force_near_peak"))
        worst.append(None if value is None else value * scale)
    print("worst    " + "  ".join(f"{'-':>11}" if v is None else f"{v:11.3f}" for v in worst))


if __name__ == "__main__":
    main()
