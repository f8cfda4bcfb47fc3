"""Sweeps: many independent runs of one scenario, on a local process pool or a Dask cluster.

A sweep file (YAML) names a scenario and what varies::

    scenario: paper_synthetic          # a name or a path, as for `run`
    overrides:                         # applied to every run (dotted keys, as --set)
      simulation.duration: 4.0
    grid:                              # the Cartesian product of these
      environment.masses: [[8.0], [10.0], [12.0]]
      faults.frame_drop_rate: [0.0, 0.3]
    seeds: 3                           # each grid point with seeds 0, 1, 2 (default 1)
    random:                            # optional: points drawn uniformly in ranges
      count: 20                        # ... this many, each with every seed
      seed: 0                          # the draws' own seed
      ranges:
        environment.masses: [8.0, 12.0]   # a list-valued field gets a one-element list

Each run is sent to a worker as plain data, the resolved scenario document (Drake objects do not
pickle); the worker builds its own diagram and returns the metrics. The executor is a
``concurrent.futures`` one either way: the local pool of :mod:`.pool` (spawned workers,
recycled after a number of runs, because a Python system that declares ports is never freed in
Drake 1.51) or a Dask ``Client``'s executor, so both go through the same code.

Results stream to ``results.jsonl`` as runs finish, one JSON object a line: ``run``, ``overrides``,
``seed``, ``status`` ("ok" or "failed"), ``error``, ``metrics``, ``passed``, ``wall_time``. A killed
sweep loses nothing finished; ``resume`` skips the runs the file already holds. A run whose
worker died under it, and again when it ran alone, gets no row: it never finished, and the
sweep exits 1 so that ``--resume`` runs it.
"""

import concurrent.futures
import contextlib
import dataclasses
import hashlib
import itertools
import json
import math
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from active_damping.diagrams.commands.pool import WorkerDied, local_executor
from active_damping.diagrams.running.results import write_atomically
from active_damping.diagrams.scenario.schema import Scenario, ScenarioError, scenario_from_data
from active_damping.systems.parameters import ParameterError
from active_damping.diagrams.scenario.documents import scenario_layers
from active_damping.diagrams.scenario.documents import parse_value, read_document, scenario_path

RESULTS = "results.jsonl"
SWEEP_COPY = "sweep.yaml"
SWEEP_KEYS = ("scenario", "overrides", "grid", "seeds", "random")
# The most runs one sweep plans (each is planned and checked before any starts).
MAX_RUNS = 1_000_000

@dataclass
class RunSpec:
    """One run of a sweep: its id, what it overrides, its seed, and the resolved scenario."""

    run: str
    overrides: dict
    seed: int
    document: dict = field(repr=False, default=None)


@dataclass
class SweepPlan:
    scenario: str
    overrides: dict
    grid: dict
    seeds: int
    draws: list
    runs: list


def _list_valued(dotted):
    """Whether the scenario field ``dotted`` holds a list (so a drawn number goes in a list)."""
    node = Scenario()
    for key in dotted.split("."):
        if not dataclasses.is_dataclass(node) or not hasattr(node, key):
            return False
        node = getattr(node, key)
    return isinstance(node, list)


def _run_id(overrides, seed):
    text = json.dumps({"overrides": overrides, "seed": seed}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def plan_sweep(path) -> SweepPlan:
    """Reads a sweep file and resolves every run's scenario (errors name the field)."""
    path = Path(path)
    data = read_document(path, empty_hint="a sweep file names its scenario (scenario: "
                                          "paper_synthetic) and what varies (grid:, seeds:)")
    unknown = sorted(set(data) - set(SWEEP_KEYS))
    if unknown:
        raise ScenarioError(f"{path.name}: {unknown[0]}: unknown sweep key (known: "
                            f"{', '.join(SWEEP_KEYS)})")
    if "scenario" not in data:
        raise ScenarioError(f"{path.name}: scenario: missing (the scenario to sweep)")
    raw_overrides = data.get("overrides") or {}
    if not isinstance(raw_overrides, dict):
        raise ScenarioError(f"{path.name}: overrides: expected a mapping of dotted fields to "
                            f"values, got {raw_overrides!r}")
    overrides = {str(k): parse_value(v) for k, v in raw_overrides.items()}
    grid = data.get("grid") or {}
    if not isinstance(grid, dict) or not all(isinstance(v, list) and v for v in grid.values()):
        raise ScenarioError(f"{path.name}: grid: each field needs a non-empty list of values")
    for key, values in grid.items():
        seen = []
        for value in values:
            if value in seen:
                raise ScenarioError(f"{path.name}: grid.{key}: the value {value!r} is given twice "
                                    f"(each run once)")
            seen.append(value)
    both = sorted(set(grid) & set(overrides))
    if both:
        raise ScenarioError(f"{path.name}: grid.{both[0]}: also in overrides; give a field "
                            f"in one of them")
    seeds = data.get("seeds", 1)
    if not isinstance(seeds, int) or isinstance(seeds, bool) or seeds < 1:
        raise ScenarioError(f"{path.name}: seeds: must be a positive integer, got {seeds!r}")
    # The plan's size before it is made: each run is planned (and checked) up front.
    count = math.prod(len(values) for values in grid.values()) * seeds
    random_spec = data.get("random")
    if isinstance(random_spec, dict) and isinstance(random_spec.get("count"), int):
        count *= max(random_spec["count"], 1)
    if count > MAX_RUNS:
        raise ScenarioError(f"{path.name}: a sweep of {count:,} runs; at most {MAX_RUNS:,} (every "
                            f"run is planned and checked before any starts): sweep fewer points "
                            f"or seeds, or split it into sweeps")
    draws = _draws(path, random_spec)
    both = sorted(set(grid) & set(draws[0] if draws else {}))
    if both:
        raise ScenarioError(f"{path.name}: random.ranges.{both[0]}: also in grid; sweep a field "
                            f"one way")
    points = [dict(zip(grid, values)) for values in itertools.product(*grid.values())] or [{}]
    if draws:
        points = [{**point, **draw} for point in points for draw in draws]
    base = data["scenario"]
    # The scenario file (and its base chain) is read once; each run validates its own changes.
    document = scenario_layers(scenario_path(str(base), relative_to=path.parent))
    runs = []
    for point in points:
        for seed in range(seeds):
            changes = {**overrides, **point, "seed": seed}
            try:
                scenario = scenario_from_data(document, changes)
                # A cell whose law would be refused is refused now, not when its run starts.
                try:
                    scenario.controller.check_law(scenario)
                except ParameterError as error:
                    raise ScenarioError(str(error)) from None
            except ScenarioError as error:
                raise ScenarioError(f"{path.name}: run {point} seed {seed}: {error}") from None
            runs.append(RunSpec(_run_id(point, seed), point, seed, scenario.resolved_document()))
    return SweepPlan(str(base), overrides, grid, seeds, draws, runs)


def _draws(path, spec):
    if not spec:
        return []
    if not isinstance(spec, dict) or set(spec) - {"count", "seed", "ranges"}:
        raise ScenarioError(f"{path.name}: random: expected count, seed and ranges")
    count, seed, ranges = spec.get("count"), spec.get("seed", 0), spec.get("ranges")
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise ScenarioError(f"{path.name}: random.count: must be a positive integer")
    if not isinstance(ranges, dict) or not ranges:
        raise ScenarioError(f"{path.name}: random.ranges: expected the fields to draw, each "
                            f"with [low, high]")
    for name, bounds in ranges.items():
        numbers = (isinstance(bounds, list) and len(bounds) == 2
                   and all(isinstance(b, (int, float)) and not isinstance(b, bool)
                           for b in bounds))
        if not (numbers and bounds[0] < bounds[1]):
            raise ScenarioError(f"{path.name}: random.ranges.{name}: expected [low, high]")
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(count):
        draw = {}
        for name, (low, high) in ranges.items():
            value = round(float(rng.uniform(low, high)), 9)
            draw[name] = [value] if _list_valued(name) else value
        draws.append(draw)
    return draws


def run_document(document) -> dict:
    """Runs one resolved scenario document (in a worker process): the metrics, or the error."""
    import warnings

    from active_damping.diagrams.running.simulation import simulate
    from active_damping.diagrams.running.results import plain
    from active_damping.diagrams.scenario.schema import scenario_from_data

    warnings.simplefilter("ignore", RuntimeWarning)
    started = time.perf_counter()
    try:
        result = simulate(scenario_from_data(document))
        metrics = result.metrics()
        return {"status": "ok", "error": None, "metrics": plain(metrics, non_finite_as_none=True),
                "passed": bool(metrics.get("passed", False)),
                "wall_time": time.perf_counter() - started}
    except Exception as error:  # a run that raises is a failed row; the sweep goes on
        message = " ".join(str(error).split()) or type(error).__name__
        return {"status": "failed", "error": f"{type(error).__name__}: {message}",
                "metrics": None, "passed": False, "wall_time": time.perf_counter() - started,
                "traceback": traceback.format_exc(limit=3)}


def finished_runs(results_path: Path) -> dict:
    """The rows of a results file by run id; a torn last line (a killed write) is left out."""
    rows = {}
    if not results_path.exists():
        return rows
    for number, line in enumerate(results_path.read_text().splitlines(), 1):
        try:
            row = json.loads(line)
        except ValueError:
            continue
        if not (isinstance(row, dict) and isinstance(row.get("run"), str)):
            # Not a sweep's file (a user's own results.jsonl): never read as one, never replaced.
            raise ScenarioError(f"--out {results_path.parent}: {results_path.name} is not a "
                                f"sweep's (line {number} holds no run id); choose another folder")
        rows[row["run"]] = row
    return rows


def repair(results_path: Path, rows: dict):
    """Rewrites the results file as ``rows`` (its :func:`finished_runs`) if it ends in a torn
    line, so that rows appended after a killed sweep start on a line of their own."""
    if not results_path.exists():
        return
    text = results_path.read_text()
    if not text or text.endswith("\n"):
        return
    kept = "".join(json.dumps(row) + "\n" for row in rows.values())
    write_atomically(results_path, lambda p: Path(p).write_text(kept))


def _worker_died(error) -> bool:
    """The process running a run ended without an answer: the local pool's WorkerDied (tried
    again in a fresh pool first), or Dask's KilledWorker (its scheduler retries likewise)."""
    return isinstance(error, WorkerDied) or type(error).__name__ == "KilledWorker"


def execute(runs, executor, results_path: Path, progress=True):
    """Submits every run, appends each row to ``results_path`` as it finishes; returns the rows.
    A run whose worker died under it, and again when it ran alone, gets no row: it never finished."""
    from tqdm import tqdm

    rows = []
    futures = {executor.submit(run_document, spec.document): spec for spec in runs}
    # Outside a terminal (a log file) no bar: disable=None. Closed also when interrupted, so that
    # what follows starts a line of its own.
    with tqdm(total=len(futures), unit="run", disable=None if progress else True,
              smoothing=0.1) as bar, open(results_path, "a") as stream:
        for future in concurrent.futures.as_completed(futures):
            spec = futures[future]
            try:
                outcome = future.result()
            except Exception as error:
                if _worker_died(error):
                    # The run never finished: no row, so that --resume runs it.
                    bar.update(1)
                    continue
                outcome = {"status": "failed", "error": f"{type(error).__name__}: {error}",
                           "metrics": None, "passed": False, "wall_time": None}
            outcome.pop("traceback", None)
            row = {"run": spec.run, "overrides": spec.overrides, "seed": spec.seed, **outcome}
            stream.write(json.dumps(row) + "\n")
            stream.flush()
            os.fsync(stream.fileno())
            rows.append(row)
            bar.update(1)
    return rows


def copy_sweep_file(source: Path, out: Path):
    text = source.read_text()
    target = out / SWEEP_COPY
    if target.exists() and target.read_text() != text:
        raise ScenarioError(f"--out {out}: holds the results of a different sweep file "
                            f"({SWEEP_COPY} differs); choose another folder")
    target.write_text(text)


def sweep_axes(plan: SweepPlan) -> list:
    axes = list(plan.grid)
    for draw in plan.draws[:1]:
        axes += [name for name in draw if name not in axes]
    return axes


def sweep_command(args) -> int:
    """``active-damping sweep``: see the module docstring."""
    from active_damping.diagrams.running.run_folder import RunFolder
    from active_damping.diagrams.commands.sweep_report import report_names, write_report

    source = Path(args.sweep)
    if source.is_dir():
        raise ScenarioError(f"sweep file {source}: is a folder, not a sweep file")
    if source.exists() and not source.is_file():
        raise ScenarioError(f"sweep file {source}: not a regular file (a device or a pipe, say)")
    if not source.is_file():
        raise ScenarioError(f"sweep file {source}: not found")
    plan = plan_sweep(source)
    out = Path(args.out)
    results = out / RESULTS
    if results.exists() and not args.resume:
        raise ScenarioError(f"--out {out}: holds the results of an earlier sweep; add --resume to "
                            f"go on with it, or choose another folder")
    if args.resume and not results.exists():
        raise ScenarioError(f"--resume: {out} holds no sweep to resume ({RESULTS} not found); "
                            f"leave out --resume to start one")
    axes = sweep_axes(plan)
    done = finished_runs(results)
    pending = [spec for spec in plan.runs if spec.run not in done]
    # The workers (or the cluster) first: a sweep that cannot have them writes nothing.
    with _executor(args) if pending else contextlib.nullcontext() as executor:
        folder = RunFolder(out, report_names(axes), command="sweep")
        staging = folder.prepare()
        try:
            copy_sweep_file(source, out)
            repair(results, done)
            print(f"sweep of {plan.scenario}: {len(plan.runs)} runs, "
                  f"{len(plan.runs) - len(pending)} done already, {len(pending)} to run",
                  flush=True)
            started = time.perf_counter()
            new_rows = execute(pending, executor, results, progress=not args.quiet) \
                if pending else []
            wall_time = time.perf_counter() - started
            ids = {spec.run for spec in plan.runs}
            rows = [row for row in [*done.values(), *new_rows] if row["run"] in ids]
            write_report(rows, plan, axes, staging, wall_time=wall_time)
            folder.commit()
        finally:
            folder.abandon()
    passed = sum(row["passed"] for row in rows)
    failed = sum(row["status"] == "failed" for row in rows)
    unfinished = len(plan.runs) - len(rows)
    print(f"{len(rows)} runs: {passed} passed, {len(rows) - passed - failed} failed a criterion, "
          f"{failed} raised; {wall_time:.1f} s; report in {out}/report.html (and summary.md)")
    if unfinished:
        print(f"error: {unfinished} run{'s' if unfinished > 1 else ''} never finished: the worker "
              f"process died under it on every attempt (killed, out of memory, or a crash in "
              f"native code); add --resume to run {'them' if unfinished > 1 else 'it'} again",
              file=sys.stderr)
        return 1
    return 0


class _executor:
    """The local process pool (``--workers``) or a Dask cluster's executor (``--scheduler``)."""

    def __init__(self, args):
        self.args = args
        self.client = None
        self.executor = None

    def __enter__(self):
        if self.args.scheduler:
            try:
                from distributed import Client
            except ImportError:
                raise ScenarioError("--scheduler: the Dask 'distributed' package is not installed "
                                    "(pip install 'active-damping[cluster]')") from None
            try:
                self.client = Client(self.args.scheduler, timeout="10s")
            except ValueError as error:    # not an address Dask can read
                raise ScenarioError(f"--scheduler {self.args.scheduler}: not a scheduler address "
                                    f"({error}); give one as tcp://HOST:PORT") from None
            except OSError as error:
                raise ScenarioError(f"--scheduler {self.args.scheduler}: cannot connect "
                                    f"({error})") from None
            self.executor = self.client.get_executor()
        else:
            workers = self.args.workers or os.cpu_count() or 1
            self.executor = local_executor(workers)
        return self.executor

    def __exit__(self, kind, error, trace):
        interrupted = kind is not None
        if self.client is not None:
            self.client.close()
        else:
            # The workers of an interrupted sweep are stopped, not waited for.
            processes = self.executor.processes()
            self.executor.shutdown(wait=not interrupted, cancel_futures=interrupted)
            if interrupted:
                for process in processes:
                    process.terminate()
        return False
