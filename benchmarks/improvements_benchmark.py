"""The paper as written, each of our improvements alone, all of them, and paper_improved (with the
chosen scenario's position measurement), on the same figures: one line each (the worst over the seeds, and how many seeds pass the criteria).

    .venv/bin/python benchmarks/improvements_benchmark.py [--scenario paper] [--seeds 3]
        [--workers 2] [--markdown]
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse
import tempfile
import time
from pathlib import Path


from active_damping.diagrams.running.metrics import spread_text
from active_damping.diagrams.scenario.schema import load_scenario
from active_damping.diagrams.commands.sweep import RunSpec, execute, local_executor

# Each improvement of ours, as the overrides that switch it on in the paper scenario.
IMPROVEMENTS = {
    "approach speed limit 75 mm/s": {"controller.approach_speed": 0.075},
    "two-sided h, 7 N release": {"damping.two_sided": True, "damping.release_force": 7.0},
    "velocity-dependent noise": {"sensing.observer.velocity_noise_density": 0.3},
    "nominal drift": {"sensing.observer.position_random_walk_density": 3.0e-7},
    "gate with re-acquisition": {"sensing.observer.gate_probability": 0.999,
                                 "sensing.observer.reacquire_after": 3},
    "contact threshold 2 N": {"controller.contact_threshold": 2.0},
    "parameter estimation": {"sensing.observer.estimate_parameters": True,
                             "controller.use_estimated_parameters": True,
                             "sensing.observer.force_noise_density": 4.0e-5},
}
# The options of paper_improved for a real cell, as the overrides that switch each off.
REAL_CELL = {
    "adaptation hold": {"sensing.observer.adaptation_hold": None},
    "re-acquisition alignment": {"sensing.observer.reacquire_alignment": None},
    "force tare": {"sensing.force_tare.enabled": False},
    "force as a measurement": {"sensing.observer.force_measurement": False,
                               "sensing.observer.estimate_clock_offset": False,
                               "sensing.observer.disturbance_std": None},
    "clock offset": {"sensing.observer.estimate_clock_offset": False},
}
FIGURES = (("peak_force", "peak N", 1.0), ("desired_force_near_peak", "desired N", 1.0),
           ("contact_losses", "losses", 1.0), ("residual_amplitude", "resid mm", 1e3),
           ("stationary_force_error", "|dF| N", 1.0), ("estimation_rms", "est mm", 1e3),
           ("settling_after_contact", "settle s", 1.0))


def configurations(scenario):
    yield "paper as written", scenario, {}
    # The other reading of "a maximum desired contact force of 35 N": the limit on K h alone, the
    # stationary 15 N on top (up to 50 N asked for).
    yield "(35 N on the damping term alone)", scenario, {"damping.limit": "damping_force"}
    for name, changes in IMPROVEMENTS.items():
        yield f"+ {name}", scenario, changes
    everything = {}
    for changes in IMPROVEMENTS.values():
        everything.update(changes)
    # The velocity-dependent noise belongs to the linear filter, not to the parameter estimator.
    everything.pop("sensing.observer.velocity_noise_density")
    yield "all of them", scenario, everything
    # paper_improved with the chosen scenario's position measurement (the rendered camera of
    # paper, the sampled position of paper_synthetic).
    measurement = load_scenario(scenario).resolved_document()["sensing"]["measurement"]
    yield "paper_improved", "paper_improved", {"sensing.measurement": measurement}
    # paper_improved without each option that serves a real cell (their gain shows under the
    # faults: benchmarks/fault_catalogue.py); without a fault the tare and the alignment leave the
    # run as it is.
    for name, changes in REAL_CELL.items():
        yield f"paper_improved without {name}", "paper_improved", {
            "sensing.measurement": measurement, **changes}


def _distribution(values, scale, size=False):
    """A figure over the seeds: its value for one, its median [min, max] for several."""
    return spread_text([None if v is None else scale * (abs(v) if size else v) for v in values])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = parser.parse_args()
    runs, labels = [], []
    for label, name, changes in configurations(args.scenario):
        labels.append(label)
        for seed in range(args.seeds):
            scenario = load_scenario(name, {**changes, "seed": seed})
            runs.append(RunSpec(f"{label}|{seed}", {"label": label}, seed,
                                scenario.resolved_document()))
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder, local_executor(args.workers) as executor:
        rows = execute(runs, executor, Path(folder) / "results.jsonl", progress=False)
    summary = "median [min, max]" if args.seeds > 1 else "one seed"
    print(f"{args.scenario}: {len(rows)} runs, {time.perf_counter() - started:.0f} s, "
          f"seeds 0-{args.seeds - 1} ({summary} of each figure; |dF| as its size)")
    if args.markdown:
        # A "|" inside a cell is escaped, or it would split the cell.
        titles = [title.replace("|", "\\|") for _, title, _ in FIGURES]
        print("| configuration | " + " | ".join(titles) + " | seeds passing |")
        print("|---" * (len(FIGURES) + 2) + "|")
    else:
        print(f"{'configuration':30s}" + "".join(f"{title:>10s}" for _, title, _ in FIGURES)
              + "  passed")
    for label in labels:
        group = [row for row in rows if row["overrides"]["label"] == label]
        metrics = [row["metrics"] for row in group if row["status"] == "ok"]
        cells = [_distribution([m.get(key) for m in metrics], scale,
                               key == "stationary_force_error") for key, _, scale in FIGURES]
        passed = f"{sum(row['passed'] for row in group)}/{len(group)}"
        if args.markdown:
            print(f"| {label} | " + " | ".join(cells) + f" | {passed} |")
        else:
            print(f"{label:30s}" + "".join(f"{cell:>10s}" for cell in cells) + f"  {passed}")


if __name__ == "__main__":
    main()
