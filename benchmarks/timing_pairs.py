"""Run time of shipped scenarios against an earlier commit, as interleaved pairs.

Each side is installed (``pip install --no-deps --target``) into a scratch folder and run in a
process of its own, A B A B ..., so that the machine's drift (up to 1.5x within an hour here)
acts on both sides of a pair alike. For each pair it prints the whole process's wall time and
the simulation alone (``SimulationResult.info["wall_clock_time"]``: Initialize and AdvanceTo),
and their ratios; then the median ratio and its range.

    .venv/bin/python benchmarks/timing_pairs.py --against 783c9ef ideal paper_synthetic --pairs 7

``--against`` is any revision of this repository (the older layout, with top-level ``systems``
and ``diagrams`` packages, is run through its own names). ``--current`` times another revision
in place of the working tree.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]

# One run in a child process: loads and simulates the scenario, prints the simulation's time.
CHILD = """
import json, sys, time
started = time.perf_counter()
from active_damping.process import configure_process
configure_process()
try:
    from active_damping import load_scenario, simulate
except ImportError:      # the layout before the one package: top-level systems and diagrams
    from diagrams.scenario import load_scenario
    from diagrams.contact_transition import simulate
result = simulate(load_scenario(sys.argv[1]))
print(json.dumps({"simulation": result.info["wall_clock_time"],
                  "in_process": time.perf_counter() - started}))
"""

OLD_CHILD = CHILD.replace("from active_damping.process import configure_process\nconfigure_process()\n",
                          "import os\nos.environ.setdefault('OMP_NUM_THREADS', '1')\n"
                          "os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')\n")


def install(revision, scratch: Path) -> Path:
    """The revision's package, installed into a folder of its own; None: the working tree."""
    source = scratch / f"source-{revision}"
    target = scratch / f"site-{revision}"
    subprocess.run(["git", "-C", str(REPOSITORY), "worktree", "add", "--detach", str(source),
                    revision], check=True, capture_output=True)
    try:
        subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                        "--target", str(target), str(source)],
                       check=True, capture_output=True)
    finally:
        subprocess.run(["git", "-C", str(REPOSITORY), "worktree", "remove", "--force",
                        str(source)], capture_output=True)
    return target


def run_once(site, scenario):
    environment = dict(os.environ)
    if site is not None:
        environment["PYTHONPATH"] = str(site)
    old = site is not None and not (site / "active_damping").is_dir()
    started = time.perf_counter()
    output = subprocess.run([sys.executable, "-c", OLD_CHILD if old else CHILD, scenario],
                            env=environment, check=True, capture_output=True, text=True,
                            cwd=tempfile.gettempdir())
    whole = time.perf_counter() - started
    figures = json.loads(output.stdout.strip().splitlines()[-1])
    return whole, figures["simulation"]


# Both sides in one process, simulated in turn (the older layout's names beside the one
# package's): the pairs share the process's state and the machine's moment.
IN_PROCESS = """
import json, sys, time
import os
os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
from active_damping import load_scenario, simulate
from diagrams.scenario import load_scenario as old_load
from diagrams.contact_transition import simulate as old_simulate
name, pairs = sys.argv[1], int(sys.argv[2])
simulate(load_scenario(name)); old_simulate(old_load(name))   # warm-up
for _ in range(pairs):
    after = simulate(load_scenario(name)).info["wall_clock_time"]
    before = old_simulate(old_load(name)).info["wall_clock_time"]
    print(json.dumps([after, before]), flush=True)
"""


def in_process_pairs(site, scenario, pairs):
    """[(after, before)] simulation times of ``pairs`` in-process pairs (the working tree
    against an installed revision of the older layout)."""
    environment = dict(os.environ)
    environment["PYTHONPATH"] = str(site)
    output = subprocess.run([sys.executable, "-c", IN_PROCESS, scenario, str(pairs)],
                            env=environment, check=True, capture_output=True, text=True,
                            cwd=tempfile.gettempdir())
    return [json.loads(line) for line in output.stdout.strip().splitlines()]


def spread(values):
    return (f"{statistics.median(values):.3f} [{min(values):.3f}, {max(values):.3f}]")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="+")
    parser.add_argument("--against", required=True, help="the earlier revision")
    parser.add_argument("--current", default=None, help="a revision in place of the working tree")
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--in-process", type=int, default=0, metavar="N",
                        help="also N pairs of simulations in one process (against the older "
                             "layout only)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        scratch = Path(folder)
        before = install(args.against, scratch)
        after = None if args.current is None else install(args.current, scratch)
        for scenario in args.scenarios:
            run_once(before, scenario)     # warm-up of both sides: the file cache, the wheels
            run_once(after, scenario)
            whole, simulation = [], []
            for _ in range(args.pairs):
                a_whole, a_simulation = run_once(after, scenario)
                b_whole, b_simulation = run_once(before, scenario)
                whole.append(a_whole / b_whole)
                simulation.append(a_simulation / b_simulation)
                print(f"  {scenario}: process {a_whole:.3f} / {b_whole:.3f} s, simulation "
                      f"{a_simulation:.3f} / {b_simulation:.3f} s", flush=True)
            print(f"{scenario} against {args.against}: process {spread(whole)}x, simulation "
                  f"{spread(simulation)}x ({args.pairs} pairs, median [min, max])", flush=True)
            if args.in_process:
                pairs = in_process_pairs(before, scenario, args.in_process)
                ratios = [a / b for a, b in pairs]
                fastest = min(a for a, _ in pairs) / min(b for _, b in pairs)
                print(f"{scenario} against {args.against}, in one process: simulation "
                      f"{spread(ratios)}x ({args.in_process} pairs; fastest against fastest "
                      f"{fastest:.3f}x)", flush=True)


if __name__ == "__main__":
    main()
