"""One run of a scenario, as the commands do it: the diagram built with the systems' refusals
reported as scenario errors, the simulation with its failure as one line, and the files a run
writes (the resolved scenario, the figures, the diagram's graph)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import warnings
from pathlib import Path

from active_damping.diagrams.running.results import write_atomically
from active_damping.diagrams.scenario.documents import ScenarioError, dump_document
from active_damping.systems.parameters import ParameterError
from active_damping.diagrams.builder import build_diagram
from active_damping.diagrams.running import plots
from active_damping.diagrams.running.simulation import simulate


class SimulationError(RuntimeError):
    """A simulation that could not run to its end (diverged, integrator failure)."""


def metrics_table(metrics: dict) -> str:
    """The metrics, one a line, each in the units the docs use (mm, N, s, mJ)."""
    from active_damping.diagrams.scenario.criteria import shown
    width = max(len(k) for k in metrics)
    return "\n".join(f"  {key.ljust(width)}  {shown(key, value)}"
                     for key, value in metrics.items())


def write_graph(diagram, directory: Path):
    """The diagram's Graphviz text, and a PNG of it where Graphviz's ``dot`` is installed."""
    text = diagram.GetGraphvizString(max_depth=1)
    dot_path = directory / "diagram.dot"
    write_atomically(dot_path, lambda p: Path(p).write_text(text))
    paths = {"graph_dot": dot_path}
    if shutil.which("dot"):
        png_path = directory / "diagram.png"
        try:
            write_atomically(png_path, lambda p: subprocess.run(
                ["dot", "-Tpng", str(dot_path), "-o", p], check=True, capture_output=True))
            paths["graph_png"] = png_path
        except subprocess.CalledProcessError:
            print("graphviz could not draw the diagram: only diagram.dot written", file=sys.stderr)
    return paths


# What a run may write into its folder.
OUTPUT_NAMES = ("positions.png", "force.png", "energy.png", "lyapunov.png", "vision.png",
                "metrics.json", "log.csv", "log.npz", "recording.html", "diagram.dot",
                "diagram.png", "scenario.yaml", "report.html", "run.mcap")


def build(scenario, meshcat=None, bag=None):
    """The scenario's diagram; a parameter a system rejects is reported as a scenario error."""
    try:
        return build_diagram(scenario, meshcat=meshcat, bag=bag)
    except ParameterError as error:
        raise ScenarioError(str(error)) from None
    except ValueError as error:  # a system rejected a parameter the scenario passed to it
        raise ScenarioError(f"scenario {scenario.name}: {' '.join(str(error).split())}") from None


def run_simulation(scenario, built, progress=False, at_end=None):
    """simulate(), with a failure of the simulation itself as one SimulationError line."""
    # A diverging run is reported as one line; numpy's overflow warnings would add more.
    warnings.simplefilter("ignore", RuntimeWarning)
    try:
        return simulate(scenario, progress=progress, built=built, at_end=at_end)
    except (RuntimeError, ArithmeticError) as error:
        message = " ".join(str(error).split())
        raise SimulationError(f"scenario {scenario.name}: the simulation failed: {message}") from None


def write_scenario(scenario, path):
    """The resolved scenario (every field, after the overrides): ``run`` on it repeats the run."""
    header = (f"# The resolved scenario {scenario.name!r}: every field, as the run used it.\n"
              f"# active-damping run {path.name} repeats the run.\n")
    text = dump_document(scenario.resolved_document(), header)
    write_atomically(path, lambda p: Path(p).write_text(text))


def write_plots(result, scenario, out):
    """A run's figures in the folder ``out``: positions, force and (where the law has one) V."""
    plots.plot_positions(result, out / "positions.png",
                         show_estimate=scenario.sensing.estimate == "observer")
    plots.plot_force(result, out / "force.png", max_force=scenario.damping.max_force,
                     stationary_force=result.stationary_force or None)
    if "lyapunov" in result.extra:
        plots.plot_lyapunov(result, out / "lyapunov.png")
    if "box_energy" in result.extra:
        plots.plot_energy(result, out / "energy.png")
