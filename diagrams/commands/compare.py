"""``active-damping compare``: the method and the baselines on the same scenario.

Every controller runs on the same scenario, seed and faults; only ``controller.type`` changes
(the fields the types share, such as the start time and the stationary force, carry over). The
outputs: ``comparison.png`` (z1 and f_c of each, overlaid), ``comparison.md`` (a table) and
``comparison.json``, a list with one ``{"controller", "metrics", "passed"}`` per controller; the
metrics include the oscillation energy removed between the start of the damping law and the end.
"""

import itertools
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from active_damping.diagrams.running.results import plain, write_atomically  # noqa: E402

DEFAULT_CONTROLLERS = ("switched", "force_regulation", "impedance", "full_state")
OUTPUT_NAMES = ("comparison.png", "comparison.md", "comparison.json", "scenario.yaml")
COLOURS = ("k", "tab:orange", "tab:blue", "tab:green", "tab:red", "tab:purple")

_ROWS = (("peak_force", "peak force (N)", 1.0), ("contact_losses", "losses", None),
         ("residual_amplitude", "residual (mm)", 1e3),
         ("mean_final_force", "final force (N)", 1.0),
         ("settling_after_contact", "settling after contact (s)", 1.0),
         ("oscillation_energy_at_start", "energy at start (mJ)", 1e3),
         ("oscillation_energy_at_end", "energy left (mJ)", 1e3),
         ("estimation_rms", "estimate RMS (mm)", 1e3))


ENERGY_NOTE = ("\nThe energies are the box's oscillation energy when the law starts and at the end, "
               "both about the rest position the run ends at; that rest depends on the force "
               "each law holds, so the energy at start differs by controller.\n")


def _cell(value, scale):
    if value is None:
        return "-"
    if scale is None:
        return str(value)
    return f"{scale * value:.3g}"


def table(entries) -> str:
    header = "| controller | " + " | ".join(label for _, label, _ in _ROWS) + " | passed |"
    lines = [header, "|" + "---|" * (len(_ROWS) + 2)]
    for entry in entries:
        m = entry["metrics"]
        cells = " | ".join(_cell(m.get(key), scale) for key, _, scale in _ROWS)
        lines.append(f"| {entry['controller']} | {cells} | {'yes' if entry['passed'] else 'no'} |")
    return "\n".join(lines) + "\n"


def figure(results, path, title):
    plot, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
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
    plt.close(plot)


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
    scenarios = [(name, load_scenario(args.scenario, {**overrides, "controller.type": name}))
                 for name in controllers]
    base = load_scenario(args.scenario, overrides)
    folder = RunFolder(Path(args.out), OUTPUT_NAMES, command="compare")
    out = folder.prepare()
    results, entries = [], []
    try:
        bar = None
        if not args.quiet:
            from tqdm import tqdm
            bar = tqdm(total=len(scenarios), unit="controller", leave=True,
                       bar_format="{l_bar}{bar}| {n}/{total} controllers [{elapsed}<{remaining}]")
        for name, scenario in scenarios:
            if bar is not None:
                bar.set_description(name)
            result = run_simulation(scenario, build(scenario))
            if bar is not None:
                bar.update(1)
            metrics = result.metrics()
            results.append((name, result))
            entries.append({"controller": name, "metrics": plain(metrics),
                            "passed": bool(metrics.get("passed", False))})
        if bar is not None:
            bar.close()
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
    for entry in entries:
        for line in failures(entry["metrics"]):
            print(f"{entry['controller']}: {line}")
    print(f"outputs in {folder.path}/")
    return 0
