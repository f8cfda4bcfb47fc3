"""The ``active-damping`` command line: ``active-damping run [SCENARIO] [--out DIR] [--meshcat]
[--set key=value]...``. Bad input exits with status 2 and one line on stderr."""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from diagrams.results import write_atomically
from diagrams.scenario import ScenarioError, load_scenario


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f"active-damping: {message}\n")


def _parser():
    parser = _Parser(prog="active-damping",
                     description="Force/vision active damping of contact transitions (Drake).")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = commands.add_parser("run", help="simulate a scenario and write its figures and report")
    run.add_argument("scenario", nargs="?", default="paper",
                     help="a scenario name (paper, ideal, ...) or a YAML file (default: paper)")
    run.add_argument("--out", default=None, help="output folder (default: out/<scenario>)")
    run.add_argument("--meshcat", action="store_true",
                     help="show the run live in meshcat while it simulates")
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY=VALUE", help="override a scenario field, e.g. seed=3")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _parse_overrides(items):
    overrides = {}
    for item in items:
        key, separator, value = item.partition("=")
        if not separator or not key.strip():
            raise ScenarioError(f"--set {item!r}: expected KEY=VALUE")
        overrides[key.strip()] = value.strip()
    return overrides


def _format_metric(value):
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def metrics_table(metrics: dict) -> str:
    width = max(len(k) for k in metrics)
    return "\n".join(f"  {key.ljust(width)}  {_format_metric(value)}"
                     for key, value in metrics.items())


def write_graph(diagram, directory: Path):
    """The diagram's Graphviz text, and a PNG of it where Graphviz's ``dot`` is installed."""
    text = diagram.GetGraphvizString(max_depth=1)
    dot_path = directory / "diagram.dot"
    write_atomically(dot_path, lambda p: Path(p).write_text(text))
    paths = {"graph_dot": dot_path}
    if shutil.which("dot"):
        png_path = directory / "diagram.png"
        write_atomically(png_path, lambda p: subprocess.run(
            ["dot", "-Tpng", str(dot_path), "-o", p], check=True, capture_output=True))
        paths["graph_png"] = png_path
    return paths


def run(args) -> int:
    from diagrams.contact_transition import build_diagram, simulate
    from diagrams import plots

    scenario = load_scenario(args.scenario, _parse_overrides(args.overrides))
    out = Path(args.out) if args.out else Path("out") / scenario.name
    out.mkdir(parents=True, exist_ok=True)
    try:
        built = build_diagram(scenario)
    except ValueError as error:  # a system rejected a parameter the scenario passed to it
        raise ScenarioError(f"scenario {scenario.name}: {error}") from None
    result = simulate(scenario, progress=not args.quiet, built=built)
    paths = result.save(out)
    plots.plot_positions(result, out / "positions.png")
    plots.plot_force(result, out / "force.png", max_force=scenario.damping.max_force,
                     stationary_force=scenario.controller.stationary_force or None)
    if "lyapunov" in result.extra:
        plots.plot_lyapunov(result, out / "lyapunov.png")
    paths.update(write_graph(built.diagram, out))
    print(f"scenario {scenario.name}: {scenario.description}")
    print(metrics_table(result.metrics()))
    print(f"outputs in {out}/")
    return 0


def main(argv=None) -> int:
    try:
        args = _parser().parse_args(argv)
        if args.command == "run":
            return run(args)
    except ScenarioError as error:
        print(f"active-damping: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("active-damping: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
