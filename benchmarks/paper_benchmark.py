"""The paper scenario's figures over several phases of the oscillation at which the damping
controller starts, and the cost of a run; with ``--table``, the paper's figures beside the
scenario's over seeds 0 to N-1, as a Markdown table (what sets the peak: peak_study.py).

    .venv/bin/python benchmarks/paper_benchmark.py [--scenario paper] [--starts 2.0 2.1 ...]
                                                   [--set key=value ...]
    .venv/bin/python benchmarks/paper_benchmark.py --table [--scenario paper] [--seeds 3]
                                                   [--readings]
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse

import numpy as np


from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.running.metrics import spread_text, worst_over_runs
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
        values = spread_text([m[key] for m in runs], lambda value: shown(key, value))
        reached = sum(1 for v in verdicts if v[index][3] == "reached")
        below = sum(1 for v in verdicts if v[index][3] == "below the paper's")
        print(f"| {title} | {paper} | {values} | {reached}/{len(runs)} | {below}/{len(runs)} |")


# The paper's two open readings, both ways each: where the 100 % error in d sits, and what the
# 35 N limit bounds.
READINGS = (
    ("d error in law and observer, 35 N on the desired force (paper.yaml)", {}),
    ("d error in the law only", {"model.observer_damping": 3.0}),
    ("35 N on the damping term alone", {"damping.limit": "damping_force"}),
    ("both other readings", {"model.observer_damping": 3.0, "damping.limit": "damping_force"}),
)


def readings_table(scenario_name, seeds, overrides, workers=2):
    """One Markdown table: each of the paper's figures under each reading, as median [min, max]
    over the seeds with the seeds that reach it (runs on a local pool)."""
    import tempfile
    from pathlib import Path

    from active_damping.diagrams.commands.sweep import RunSpec, execute, local_executor

    runs = [RunSpec(f"{index}|{seed}", {"reading": index}, seed, load_scenario(
        scenario_name, {**overrides, **changes, "seed": seed}).resolved_document())
        for index, (_, changes) in enumerate(READINGS) for seed in range(seeds)]
    with tempfile.TemporaryDirectory() as folder, local_executor(workers) as executor:
        rows = execute(runs, executor, Path(folder) / "results.jsonl", progress=False)
    by_reading = [[row["metrics"] for row in rows if row["overrides"]["reading"] == index]
                  for index in range(len(READINGS))]
    print(f"| figure (`{scenario_name}`, seeds 0-{seeds - 1}: median [min, max], seeds reaching "
          f"it) | the paper | " + " | ".join(label for label, _ in READINGS) + " |")
    print("|---" * (len(READINGS) + 2) + "|")
    for index, (key, title, paper, *_) in enumerate(PAPER_FIGURES):
        cells = []
        for runs_of_reading in by_reading:
            reached = sum(1 for m in runs_of_reading if paper_verdicts(m)[index][3] != "missed")
            value = spread_text([m.get(key) for m in runs_of_reading],
                                lambda value: shown(key, value))
            cells.append(f"{value} ({reached}/{len(runs_of_reading)})")
        print(f"| {title} | {paper} | " + " | ".join(cells) + " |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--starts", type=float, nargs="+",
                        default=list(np.round(np.linspace(2.0, 2.4, 5), 3)))
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--table", action="store_true",
                        help="the paper's figures beside the scenario's, over --seeds seeds")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--readings", action="store_true",
                        help="with --table: the paper's figures under both readings of the d "
                             "error and of the 35 N limit")
    args = parser.parse_args()
    overrides = dict(item.split("=", 1) for item in args.overrides)
    if args.table and args.readings:
        readings_table(args.scenario, args.seeds, overrides)
        return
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
