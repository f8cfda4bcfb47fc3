"""Robustness to model errors: the true environment off, the controller's and observer's model
unchanged, each case over several seeds; one line per case with its worst figures and verdicts.

The cases, off the scenario's own values: the nominal run; the true mass and stiffness +-20 %, the
damping -50 % and +100 %, the contact stiffness -50 % and +50 % (for a contact law with a
stiffness), each alone; mass and stiffness off together in opposite directions;
and, with ``--wide``, mass and stiffness +-30/40/50 %. Off-nominal runs are judged with the peak force
allowed up to 45 N and the estimate RMS up to 0.5 mm (a wrong model costs something); the nominal
with the scenario's own criteria. Runs go through the sweep machinery (a local process pool).

    .venv/bin/python benchmarks/robustness_benchmark.py [SCENARIO ...] [--seeds 3] [--workers 2]
        [--wide] [--set key=value ...] [--markdown]
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse
import json
import tempfile
import time
from pathlib import Path


from active_damping.diagrams.scenario.documents import parse_overrides
from active_damping.diagrams.running.metrics import worst_over_runs
from active_damping.diagrams.scenario.schema import load_scenario
from active_damping.diagrams.commands.sweep import RunSpec, execute, local_executor

RELAXED = {"criteria.peak_force": 45.0, "criteria.estimation_rms": 0.0005}


def cases(nominal, wide=False):
    """(label, overrides) of each case, off the ``nominal`` scenario's own environment (every
    mass, stiffness or damping of it scaled alike) and contact stiffness."""
    e = nominal.environment

    def scaled(key, values, factor):
        return {f"environment.{key}": [value * factor for value in values]}

    def masses(factor):
        return scaled("masses", e.masses, factor)

    def stiffnesses(factor):
        return scaled("stiffnesses", e.stiffnesses, factor)

    yield "nominal", {}
    for label, factor in (("m -20%", 0.8), ("m +20%", 1.2)):
        yield label, masses(factor)
    for label, factor in (("k -20%", 0.8), ("k +20%", 1.2)):
        yield label, stiffnesses(factor)
    for label, factor in (("d -50%", 0.5), ("d +100%", 2.0)):
        yield label, scaled("dampings", e.dampings, factor)
    contact_stiffness = getattr(nominal.contact, "stiffness", None)
    if contact_stiffness is not None:  # a contact law with a stiffness
        for label, factor in (("contact -50%", 0.5), ("contact +50%", 1.5)):
            yield label, {"contact.stiffness": contact_stiffness * factor}
    yield "m +20% k -20%", {**masses(1.2), **stiffnesses(0.8)}
    yield "m -20% k +20%", {**masses(0.8), **stiffnesses(1.2)}
    if wide:
        for percent in (30, 40, 50):
            f = percent / 100.0
            yield f"m -{percent}%", masses(1 - f)
            yield f"m +{percent}%", masses(1 + f)
            yield f"k -{percent}%", stiffnesses(1 - f)
            yield f"k +{percent}%", stiffnesses(1 + f)


def failed_criteria(row):
    if row["status"] != "ok":
        return ["raised"]
    m = row["metrics"]
    names = [name for name, check in m.get("criteria", {}).items() if check["passed"] is False]
    return (["diverged"] if m.get("diverged") else []) + names


def _runs(name, common, wide, seeds):
    nominal = load_scenario(name, common)
    for label, changes in cases(nominal, wide):
        relaxed = {} if label == "nominal" else RELAXED
        for seed in range(seeds):
            scenario = load_scenario(name, {**common, **changes, **relaxed, "seed": seed})
            yield RunSpec(f"{name}|{label}|{seed}", {"scenario": name, "case": label, **changes},
                          seed, scenario.resolved_document())


def _worst(group, key, scale=1.0):
    value = worst_over_runs([r["metrics"] for r in group if r["status"] == "ok"], key)
    return float("nan") if value is None else scale * value


def _text(name, labels, by_case):
    print(f"{'case':15s} {'passed':>6s} {'peak N':>7s} {'losses':>6s} {'resid mm':>8s} "
          f"{'|dF| N':>7s} {'est mm':>7s}  failed criteria (worst seed)")
    total = count = 0
    for label in labels:
        group = by_case[name, label]
        passed = sum(r["passed"] for r in group)
        total, count = total + passed, count + len(group)
        failures = sorted({failure for r in group for failure in failed_criteria(r)})
        print(f"{label:15s} {passed:>3d}/{len(group):<2d} {_worst(group, 'peak_force'):7.1f} "
              f"{_worst(group, 'contact_losses'):6.0f} "
              f"{_worst(group, 'residual_amplitude', 1e3):8.2f} "
              f"{_worst(group, 'stationary_force_error'):7.2f} "
              f"{_worst(group, 'estimation_rms', 1e3):7.2f}  {', '.join(failures)}")
    print(f"{name}: {total}/{count} runs passed")


def _markdown(names, labels, by_case):
    """One table: each scenario's passes per case, and the last scenario's worst figures."""
    last = names[-1]
    print("| case | " + " | ".join(f"`{name}` passes" for name in names)
          + f" | `{last}`, worst peak N / residual mm / force error N / estimate mm |")
    print("|---" * (len(names) + 2) + "|")
    for label in labels:
        passes = [f"{sum(r['passed'] for r in by_case[n, label])}/{len(by_case[n, label])}"
                  for n in names]
        group = by_case[last, label]
        worst = (f"{_worst(group, 'peak_force'):.1f} / "
                 f"{_worst(group, 'residual_amplitude', 1e3):.2f} / "
                 f"{_worst(group, 'stationary_force_error'):.2f} / "
                 f"{_worst(group, 'estimation_rms', 1e3):.2f}")
        print(f"| {label} | " + " | ".join(passes) + f" | {worst} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=["paper_synthetic"],
                        help="one or more scenarios (default paper_synthetic)")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--wide", action="store_true", help="also +-30/40/50 %% in mass and stiffness")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--json", default=None, help="also write every run's row to this file")
    parser.add_argument("--markdown", action="store_true",
                        help="one Markdown table for all the scenarios given")
    args = parser.parse_args()
    common = parse_overrides(args.overrides)
    runs = [run for name in args.scenarios for run in _runs(name, common, args.wide, args.seeds)]
    labels = [label for label, _ in cases(load_scenario(args.scenarios[-1], common), args.wide)]
    print(f"{', '.join(args.scenarios)} {common or ''}: {len(runs)} runs on {args.workers} "
          f"workers", flush=True)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder, local_executor(args.workers) as executor:
        rows = execute(runs, executor, Path(folder) / "results.jsonl", progress=False)
    by_case = {}
    for row in rows:
        by_case.setdefault((row["overrides"]["scenario"], row["overrides"]["case"]), []).append(row)
    if args.markdown:
        _markdown(args.scenarios, labels, by_case)
    else:
        for name in args.scenarios:
            _text(name, [label for label, _ in cases(load_scenario(name, common), args.wide)],
                  by_case)
    print(f"{time.perf_counter() - started:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
