"""The ``active-damping`` command line: ``active-damping run [SCENARIO] [--out DIR] [--meshcat]
[--set key=value]...``. Bad input exits with status 2 and one line on stderr."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

from active_damping.diagrams.scenario.controllers import COMPARED
from active_damping.diagrams.scenario.criteria import failures, paper_comparison
from active_damping.diagrams.running.results import write_atomically
from active_damping.diagrams.running.report import write_run_report
from active_damping.diagrams.running.run_folder import OutputFolderError, RunFolder
from active_damping.diagrams.scenario.schema import ScenarioError, load_scenario
from active_damping.diagrams.scenario.documents import parse_overrides
from active_damping.diagrams.running.run import (
    OUTPUT_NAMES, SimulationError, build, metrics_table, run_simulation, write_graph, write_plots,
    write_scenario)


# Exit status: bad input or usage; a run that failed at run time (or its --check); Ctrl-C; SIGTERM.
EXIT_USAGE, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_TERMINATED = 2, 1, 130, 143
EXIT_STATUS_HELP = ("exit status: 0 done; 1 a run that failed at run time (diverged, the "
                    "integrator, writing its outputs) or failed its --check; 2 bad input or usage "
                    "(one line naming the field); 130 interrupted (Ctrl-C); 143 terminated "
                    "(SIGTERM). An interrupted run leaves the earlier outputs as they were.")


# What run.mcap holds (run --bag).
BAG_CHOICES = ("full", "no-images", "none")


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f"active-damping: {message}\n")


def build_parser():
    parser = _Parser(prog="active-damping",
                     description="Force/vision active damping of contact transitions (Drake).",
                     epilog=EXIT_STATUS_HELP)
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = commands.add_parser("run", help="simulate a scenario and write its figures and report")
    run.add_argument("scenario", nargs="?", default="paper",
                     help="a scenario name (paper, ideal, ...) or a YAML file (default: paper)")
    run.add_argument("--out", default=None, help="output folder (default: out/<scenario>)")
    run.add_argument("--meshcat", action="store_true",
                     help="print the meshcat address, to watch the run live while it simulates")
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY=VALUE", help="override a scenario field, e.g. seed=3")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--check", action="store_true",
                     help="exit 1 when a criterion of the scenario fails (one line each)")
    run.add_argument("--bag", choices=BAG_CHOICES, default="full",
                     help="run.mcap, the run as a ROS 2 bag: full (default), no-images (without "
                          "the camera frames: a small file), none")
    compare = commands.add_parser("compare", help="the method and the baselines on one scenario")
    compare.add_argument("scenario", nargs="?", default="paper",
                         help="a scenario name or a YAML file (default: paper)")
    compare.add_argument("--out", required=True, help="output folder")
    compare.add_argument("--controllers", default=None,
                         help="comma-separated controller types (default: "
                              f"{', '.join(COMPARED)})")
    compare.add_argument("--set", dest="overrides", action="append", default=[],
                         metavar="KEY=VALUE", help="override a scenario field for every run")
    compare.add_argument("--seeds", type=int, default=1,
                         help="run each controller on seeds 0 to N-1: median [min, max] of each "
                              "metric; a controller passes when every seed passes")
    compare.add_argument("--quiet", action="store_true", help="print only the table")
    bench = commands.add_parser("bench", help="where a run's time goes, by stage")
    bench.add_argument("scenario", nargs="?", default="paper",
                       help="a scenario name or a YAML file (default: paper)")
    bench.add_argument("--repeat", type=int, default=2, help="plain runs (the fastest is kept)")
    bench.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE", help="override a scenario field")
    commands.add_parser("list", help="the shipped scenarios, the types of each part and the "
                                     "fault fields with their units")
    sweep = commands.add_parser("sweep", help="run a sweep of scenario runs (local pool or Dask)")
    sweep.add_argument("sweep", help="the sweep file (YAML: scenario, overrides, grid, seeds)")
    sweep.add_argument("--out", required=True, help="output folder (results.jsonl, summary.md)")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="local worker processes (default: one per core)")
    where.add_argument("--scheduler", default=None,
                       help="a Dask scheduler's address (tcp://host:8786): run on that cluster")
    sweep.add_argument("--resume", action="store_true",
                       help="go on with the sweep in --out: skip the runs it holds")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    from active_damping.diagrams.commands.replay import add_parser as add_replay_parser
    add_replay_parser(commands)
    return parser


def _bag(bag, path, scenario, built):
    """The run's bag (a DeferredBag), or None."""
    if bag is None:
        return None
    from active_damping.diagrams.running.bag import bag_layout
    from active_damping.diagrams.running.bag_deferred import DeferredBag
    return DeferredBag(path, bag_layout(scenario, built.tool_joint_names()),
                       images=bag == "full")


def run(args) -> int:
    from active_damping.diagrams.running import plots
    from active_damping.diagrams.builder import vision_frame

    scenario = load_scenario(args.scenario, parse_overrides(args.overrides))
    folder = RunFolder(Path(args.out) if args.out else Path("out") / scenario.name, OUTPUT_NAMES,
                       command="run")
    out = folder.prepare()
    job = recorded = None
    try:
        meshcat = _start_meshcat()
        if args.meshcat and meshcat is not None:
            print(f"meshcat: {meshcat.web_url()}")
        bag = None if args.bag == "none" else args.bag
        built = build(scenario, meshcat=meshcat, bag=bag)
        frames = {}
        recorded = _bag(bag, out / "run.mcap", scenario, built)
        built.attach_recording(recorded)
        result = run_simulation(
            scenario, built, progress=not args.quiet,
            at_end=lambda b, context: frames.update(vision=vision_frame(b, context)))
        # The bag is written beside the figures and the report, in a process of its own.
        job = recorded.write_in_background() if recorded is not None else None
        result.save(out)
        write_scenario(scenario, out / "scenario.yaml")
        if frames.get("vision") is not None:
            plots.save_image(frames["vision"], out / "vision.png")
        if meshcat is not None:
            html = meshcat.StaticHtml()
            write_atomically(out / "recording.html", lambda p: Path(p).write_text(html))
        else:
            print("meshcat unavailable: no recording written", file=sys.stderr)
        write_plots(result, scenario, out)
        write_graph(built.diagram, out)
        write_run_report(out, scenario, result.metrics())
        if job is not None:
            job.wait()
        folder.commit()
    finally:
        if recorded is not None:
            recorded.cancel()
        folder.abandon()
    metrics = result.metrics()
    print(f"scenario {scenario.name}: {scenario.description}")
    print(metrics_table({k: v for k, v in metrics.items() if k != "criteria"}))
    if scenario.compare_with_paper:
        comparison = paper_comparison(metrics)
        print("the paper's figures (Section V) beside this run's:")
        print("\n".join(comparison))
        if any(line.endswith("missed") for line in comparison):
            print("what the paper as written misses, and why, over seeds and start phases: "
                  "docs/paper.md")
            if not scenario.name.startswith("paper_improved"):
                print("the method with our named improvements: "
                      ".venv/bin/active-damping run paper_improved (make demo runs it too)")
    failed = failures(metrics)
    # A run that diverged failed at run time, --check or not (its outputs are kept).
    diverged = bool(metrics.get("diverged"))
    for line in failed:
        error = args.check or (diverged and line.startswith("diverged"))
        print(f"active-damping: {line}" if error else f"warning: {line}", file=sys.stderr,
              flush=True)
    # The last line says where the outputs are.
    sys.stderr.flush()
    print(f"outputs in {folder.path}/", flush=True)
    if args.meshcat and meshcat is not None and sys.stdin.isatty():
        input(f"meshcat at {meshcat.web_url()} shows the recording; press Enter to quit ")
    return EXIT_FAILED if diverged or (failed and args.check) else 0


def list_command() -> int:
    """``active-damping list``: what a scenario can be made of."""
    import dataclasses

    from active_damping.diagrams.scenario.documents import SCENARIO_DIRECTORY, variant_names
    from active_damping.diagrams.scenario.faults import FAULT_FIELDS, FaultsConfig
    from active_damping.diagrams.scenario.schema import ModelConfig, Scenario, SensingConfig

    names = sorted(path.stem for path in SCENARIO_DIRECTORY.glob("*.yaml"))
    width = max(len(name) for name in names)
    print("scenarios (a name, or a YAML file of your own with `base: NAME`):")
    for name in names:
        print(f"  {name.ljust(width)}  {load_scenario(name).description}")
    print("types (a part's `type`):")
    kinds = (("environment", Scenario, "environment"), ("contact", Scenario, "contact"),
             ("model.contact", ModelConfig, "contact"),
             ("controller", Scenario, "controller"), ("tool", Scenario, "tool"),
             ("sensing.measurement", SensingConfig, "measurement"))
    for label, schema, field_name in kinds:
        print(f"  {label.ljust(19)}  {', '.join(variant_names(schema, field_name))}")
    print("faults (faults.FIELD, all off by default):")
    fields = [f.name for f in dataclasses.fields(FaultsConfig)]
    width = max(len(name) for name in fields)
    for name in fields:
        unit, what = FAULT_FIELDS[name]
        print(f"  {name.ljust(width)}  ({unit}) {what}")
    return 0


def _start_meshcat():
    """A headless Meshcat on a free localhost port, or None where it cannot start."""
    import logging

    from pydrake.geometry import Meshcat, MeshcatParams

    # The address is printed by the CLI itself when asked for (--meshcat).
    logging.getLogger("drake").setLevel(logging.WARNING)
    try:
        return Meshcat(MeshcatParams(host="localhost", port=0))
    except Exception:  # e.g. DRAKE_ALLOW_NETWORK=none, or no free port
        return None


class Terminated(KeyboardInterrupt):
    """SIGTERM: ends a run as Ctrl-C does, with its own exit status."""


def _interrupt(signum, frame):
    raise Terminated


def main(argv=None) -> int:
    # SIGTERM ends a run like Ctrl-C: one line, the earlier outputs left whole.
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return _main(argv)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _main(argv) -> int:
    try:
        args = build_parser().parse_args(argv)
        if args.command == "run":
            return run(args)
        if args.command == "list":
            return list_command()
        if args.command == "bench":
            from active_damping.diagrams.commands.bench import bench_command
            if args.repeat < 1:
                raise ScenarioError(f"--repeat: must be at least 1, got {args.repeat}")
            return bench_command(args)
        if args.command == "compare":
            from active_damping.diagrams.commands.compare import compare_command
            return compare_command(args)
        if args.command == "replay":
            from active_damping.diagrams.commands.replay import replay_command
            return replay_command(args)
        if args.command == "sweep":
            from active_damping.diagrams.commands.sweep import sweep_command
            if args.workers is not None and args.workers < 1:
                raise ScenarioError(f"--workers: must be at least 1, got {args.workers}")
            return sweep_command(args)
    except (ScenarioError, OutputFolderError) as error:
        print(f"active-damping: {error}", file=sys.stderr)
        return EXIT_USAGE
    except SimulationError as error:
        print(f"active-damping: {error}", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:
        # The reader of the output went away (``| head``): stop quietly, as a shell command does.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except OSError as error:
        print(f"active-damping: cannot write the outputs: {error}", file=sys.stderr)
        return EXIT_FAILED
    except Terminated:
        print("active-damping: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print("active-damping: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as error:     # a fault of the toolkit itself: one line, not a traceback
        if os.environ.get("ACTIVE_DAMPING_TRACEBACK"):
            raise
        message = " ".join(str(error).split())
        print(f"active-damping: internal error: {type(error).__name__}: {message} (set "
              f"ACTIVE_DAMPING_TRACEBACK=1 for the traceback)", file=sys.stderr)
        return EXIT_FAILED
    return 0


if __name__ == "__main__":
    sys.exit(main())
