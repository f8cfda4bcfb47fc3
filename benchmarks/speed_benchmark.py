"""Where the paper scenario's time goes: wall clock, CPU of the simulation thread and of the other
threads (the background camera's worker and the rasteriser's), for several camera arrangements.

Each arrangement runs in a process of its own (the software rasteriser reads its texture filtering
once per process), the run's CPU time is read around ``simulate``.

    .venv/bin/python benchmarks/speed_benchmark.py [--scenario paper] [--repeat 2]
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]

ARRANGEMENTS = (
    ("background, nearest (paper.yaml)", {}),
    ("background, linear", {"sensing.camera.texture_filtering": "linear"}),
    ("inline, nearest", {"sensing.camera.rendering": "inline", "sensing.tracking_offset": 0.002}),
    ("no rendering (synthetic position)", {"sensing.measurement": "synthetic"}),
)

_ONE_RUN = """
import json, resource, sys, time
sys.path.insert(0, sys.argv[1])
from diagrams.contact_transition import build_diagram, simulate
from diagrams.scenario import load_scenario
scenario = load_scenario(sys.argv[2], json.loads(sys.argv[3]))
built = build_diagram(scenario)
usage = resource.getrusage(resource.RUSAGE_SELF)
cpu, main, wall = usage.ru_utime + usage.ru_stime, time.thread_time(), time.perf_counter()
result = simulate(scenario, built=built)
usage = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"wall": time.perf_counter() - wall, "main": time.thread_time() - main,
                  "cpu": usage.ru_utime + usage.ru_stime - cpu,
                  "simulated": scenario.simulation.duration,
                  "estimation_rms": result.metrics()["estimation_rms"]}))
"""


def run(scenario, overrides):
    completed = subprocess.run(
        [sys.executable, "-c", _ONE_RUN, str(REPOSITORY), scenario, json.dumps(overrides)],
        check=True, capture_output=True, text=True)
    return json.loads(completed.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--repeat", type=int, default=2, help="runs per arrangement (best kept)")
    args = parser.parse_args()
    print(f"scenario {args.scenario}; seconds; best of {args.repeat} runs")
    print(f"{'arrangement':36s} {'wall':>6s} {'x real':>7s} {'cpu':>6s} {'main':>6s} "
          f"{'others':>6s} {'others %':>8s} {'est mm':>7s}")
    for label, overrides in ARRANGEMENTS:
        best = min((run(args.scenario, overrides) for _ in range(args.repeat)),
                   key=lambda r: r["wall"])
        others = max(best["cpu"] - best["main"], 0.0)
        print(f"{label:36s} {best['wall']:6.2f} {best['simulated'] / best['wall']:7.2f} "
              f"{best['cpu']:6.2f} {best['main']:6.2f} {others:6.2f} "
              f"{100 * others / best['cpu']:8.0f} {best['estimation_rms'] * 1e3:7.3f}")


if __name__ == "__main__":
    main()
