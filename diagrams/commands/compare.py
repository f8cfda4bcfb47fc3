"""``active-damping compare``: the method and the baselines on the same scenario.

Every controller runs on the same scenario, seeds and faults; only ``controller.type`` changes
(the fields the types share, such as the start time and the stationary force, carry over). With
``--seeds N`` each runs on seeds 0 to N-1: the table gives each metric's median [min, max] over
them, and a controller passes only when every seed passes. The outputs: ``comparison.png`` (z1
and f_c of each on seed 0, overlaid), ``comparison.md`` (the table) and ``comparison.json``, a list
with one ``{"controller", "metrics", "passed", "seeds": [{"seed", "metrics", "passed"}, ...]}``
per controller (``metrics``: the first seed's). The energy columns say where the environment's energy goes from first contact on: the
tool's share and its damper's.
"""

import itertools
import json
import sys
from pathlib import Path

from active_damping.diagrams.running.metrics import spread_text
from active_damping.diagrams.scenario.controllers import COMPARED as DEFAULT_CONTROLLERS
from active_damping.diagrams.running.plots import subplots
from active_damping.diagrams.running.results import plain, write_atomically

OUTPUT_NAMES = ("comparison.png", "comparison.md", "comparison.json", "scenario.yaml")
COLOURS = ("k", "tab:orange", "tab:blue", "tab:green", "tab:red", "tab:purple")

_ROWS = (("peak_force", "peak force (N)", 1.0), ("contact_losses", "losses", None),
         ("residual_amplitude", "residual (mm)", 1e3),
         ("mean_final_force", "final force (N)", 1.0),
         ("settling_after_contact", "settling after contact (s)", 1.0),
         ("energy_at_first_contact", "energy at first contact (mJ)", 1e3),
         ("energy_removed_by_tool", "removed by the tool (mJ)", 1e3),
         ("energy_removed_by_desired_force_variation",
          "of it by the desired force's variation (mJ)", 1e3),
         ("energy_removed_by_force_error", "of it by the force error (mJ)", 1e3),
         ("energy_removed_by_damper", "removed by its damper (mJ)", 1e3),
         ("oscillation_energy_at_end", "oscillation left (mJ)", 1e3),
         ("estimation_rms", "estimate RMS (mm)", 1e3))


ENERGY_NOTE = ("\nThe energy account runs from first contact to the end: the environment's energy "
               "then (kinetic and elastic, about the spring's rest), and what the tool (minus the "
               "contact force's work) and the environment's damper took out of it since. Of the "
               "tool's share, the desired force's variation about the stationary force (for the "
               "switched law, the damping function h) and the force error (the contact force less "
               "the desired one: the impact, the lag) are given; the rest is the stationary "
               "force's, f_s times the box's displacement, which moves the rest position and "
               "removes no oscillation. The oscillation left is the energy about the rest position "
               "the run ends at.\n")


def _cell(values, scale):
    """One metric over the seeds: the value for one seed, the median [min, max] for several."""
    if scale is None:
        return spread_text(values, lambda value: f"{value:g}")
    return spread_text([None if v is None else scale * float(v) for v in values])


def table(entries) -> str:
    header = "| controller | " + " | ".join(label for _, label, _ in _ROWS) + " | passed |"
    lines = [header, "|" + "---|" * (len(_ROWS) + 2)]
    for entry in entries:
        runs = entry["seeds"]
        cells = " | ".join(_cell([run["metrics"].get(key) for run in runs], scale)
                           for key, _, scale in _ROWS)
        passed = sum(run["passed"] for run in runs)
        verdict = ("yes" if entry["passed"] else "no") + (
            f" ({passed}/{len(runs)} seeds)" if len(runs) > 1 else "")
        lines.append(f"| {entry['controller']} | {cells} | {verdict} |")
    return "\n".join(lines) + "\n"


def figure(results, path, title):
    plot, (top, bottom) = subplots(2, 1, figsize=(8, 6), sharex=True)
    for (name, result), colour in zip(results, itertools.cycle(COLOURS)):
        top.plot(result.time, 1e3 * result.z1, color=colour, linewidth=1.0, label=name)
        bottom.plot(result.time, result.contact_force, color=colour, linewidth=0.9, label=name)
    top.set_ylabel("box $z_1$ (mm)")
    bottom.set_ylabel("contact force $f_c$ (N)")
    bottom.set_xlabel("time (s)")
    top.set_title(title)
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8, loc="upper right")
    plot.tight_layout()
    write_atomically(path, lambda p: plot.savefig(p, dpi=120, format="png"))


def compare_command(args) -> int:
    from active_damping.diagrams.scenario.documents import parse_overrides
    from active_damping.diagrams.running.run import build, run_simulation, write_scenario
    from active_damping.diagrams.scenario.documents import variant_names
    from active_damping.diagrams.scenario.criteria import failures
    from active_damping.diagrams.running.run_folder import RunFolder
    from active_damping.diagrams.scenario.schema import Scenario, ScenarioError, load_scenario

    if args.controllers is None:
        controllers = list(DEFAULT_CONTROLLERS)
    else:
        controllers = [c.strip() for c in args.controllers.split(",")]
        if not all(controllers):
            raise ScenarioError(f"--controllers {args.controllers!r}: expected controller types "
                                f"separated by commas, e.g. switched,impedance")
        repeated = sorted({c for c in controllers if controllers.count(c) > 1})
        if repeated:
            raise ScenarioError(f"--controllers: {repeated[0]} is given twice (each controller "
                                f"runs once)")
    known = variant_names(Scenario, "controller")
    for name in controllers:
        if name not in known:
            raise ScenarioError(f"--controllers: unknown controller type {name!r} (known: "
                                f"{', '.join(known)})")
    overrides = parse_overrides(args.overrides)
    if "controller.type" in overrides:
        raise ScenarioError("--set controller.type: compare runs each controller of "
                            "--controllers; name them there")
    if args.seeds < 1:
        raise ScenarioError(f"--seeds: must be at least 1, got {args.seeds}")
    if args.seeds > 1 and "seed" in overrides:
        raise ScenarioError("--set seed: --seeds runs seeds 0 to N-1; give one or the other")
    seeds = [int(overrides.get("seed", 0))] if args.seeds == 1 else list(range(args.seeds))
    scenarios = [(name, seed, load_scenario(args.scenario, {**overrides, "seed": seed,
                                                            "controller.type": name}))
                 for name in controllers for seed in seeds]
    base = load_scenario(args.scenario, overrides)
    folder = RunFolder(Path(args.out), OUTPUT_NAMES, command="compare")
    out = folder.prepare()
    results, entries = [], {name: {"controller": name, "seeds": []} for name in controllers}
    try:
        bar = None
        if not args.quiet:
            from tqdm import tqdm
            bar = tqdm(total=len(scenarios), unit="run", leave=True, disable=None,
                       bar_format="{l_bar}{bar}| {n}/{total} runs [{elapsed}<{remaining}]")
        try:
            for name, seed, scenario in scenarios:
                if bar is not None:
                    bar.set_description(f"{name} seed {seed}")
                result = run_simulation(scenario, build(scenario))
                if bar is not None:
                    bar.update(1)
                metrics = result.metrics()
                if seed == seeds[0]:
                    results.append((name, result))
                entries[name]["seeds"].append({"seed": seed, "metrics": plain(metrics),
                                               "passed": bool(metrics.get("passed", False))})
        finally:
            # Also when interrupted: the bar's line ends, and what follows starts a line of its own.
            if bar is not None:
                bar.close()
        entries = list(entries.values())
        for entry in entries:
            # The public shape {"controller", "metrics", "passed"} holds (the first seed's
            # metrics); "seeds" keeps every seed's, and "passed" asks every seed to pass.
            entry["metrics"] = entry["seeds"][0]["metrics"]
            entry["passed"] = all(run["passed"] for run in entry["seeds"])
        text = json.dumps(entries, indent=2)
        write_atomically(out / "comparison.json", lambda p: Path(p).write_text(text + "\n"))
        markdown = (f"# {base.name}: the controllers compared\n\n{base.description}\n\n"
                    + table(entries) + ENERGY_NOTE)
        write_atomically(out / "comparison.md", lambda p: Path(p).write_text(markdown))
        figure(results, out / "comparison.png", f"{base.name}: controllers compared")
        write_scenario(base, out / "scenario.yaml")
        folder.commit()
    finally:
        folder.abandon()
    print(table(entries), end="")
    if args.quiet:
        # --quiet: the table alone on stdout.
        return 0
    # As run does: the criteria's warnings on stderr, then the outputs' line, the last.
    for entry in entries:
        for run in entry["seeds"]:
            for line in failures(run["metrics"]):
                print(f"warning: {entry['controller']} seed {run['seed']}: {line}",
                      file=sys.stderr, flush=True)
    print(f"outputs in {folder.path}/", flush=True)
    return 0
