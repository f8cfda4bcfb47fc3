"""The robots people use as the tool: the Panda and the UR5 (example-robot-data), driven by the
operational-space loop.

    python benchmarks/robots_benchmark.py [--part follow | runs | inertia | speed]
                                          [--seeds 0 1 2] [--rendered] [--pairs 5]

- ``follow``: paper_improved's law with the true state, the robot against the ideal tool (the
  same law and sensing), the largest difference of z1 and of the contact force over the run:
  the Panda with its loop's disturbance observer and without it, its force read every 4 ms
  (paper_improved's) and at 1 kHz, its loop continuous; the UR5; the planar arm;
- ``runs``: ``paper_panda``, ``paper_ur5`` and ``paper_panda_drake``, seed by seed (synthetic;
  rendered too with ``--rendered``): the criteria's figures, the probe's largest error across n
  and in orientation, the joints' smallest margin to their limits, the largest torque as a
  fraction of its limit and the samples with a joint at its limit;
- ``inertia``: ``paper_panda_synthetic`` with the simulated Panda's links 10 % lighter and 10 %
  heavier than the controller's model (every link, and alternate links), and with friction in
  its joints that the model does not have, seed by seed, with the loop's disturbance observer
  and without it;
- ``speed``: ``paper_panda_synthetic``'s real-time factor over ``--pairs`` runs, and its wall
  time against ``paper_improved_synthetic``'s in interleaved pairs (whole runs in this process).
"""

import argparse
import logging
import statistics
import sys
import time

import numpy as np

from active_damping import load_scenario, simulate
from active_damping.diagrams.builder import build_diagram

TRUTH = {"sensing.estimate": "truth", "controller.use_estimated_parameters": False}
PANDA_LINKS = [f"panda_link{i}" for i in range(1, 8)]


def _difference(one, other):
    return (float(np.max(np.abs(one.z1 - other.z1))),
            float(np.max(np.abs(one.contact_force - other.contact_force))))


def follow_rows():
    rows = []
    for label, name, overrides in (
            ("the Panda (paper_panda: its disturbance observer)", "paper_panda_synthetic", {}),
            ("the Panda, its force read at 1 kHz", "paper_panda_synthetic",
             {"sensing.force_period": 0.001}),
            ("the Panda without its disturbance observer", "paper_panda_synthetic",
             {"tool.arm.disturbance_time_constant": None}),
            ("the Panda without it, its force read at 1 kHz", "paper_panda_synthetic",
             {"tool.arm.disturbance_time_constant": None, "sensing.force_period": 0.001}),
            ("the Panda without it, its loop continuous", "paper_panda_synthetic",
             {"tool.arm.control_period": None, "tool.arm.disturbance_time_constant": None}),
            ("the UR5 (paper_ur5)", "paper_ur5_synthetic", {}),
            ("the planar arm (paper_improved)", "paper_improved_synthetic", {})):
        robot = simulate(load_scenario(name, {**TRUTH, **overrides}))
        sensing = {k: v for k, v in overrides.items() if k.startswith("sensing.")}
        ideal = simulate(load_scenario(name, {**TRUTH, **sensing, "tool.type": "ideal"}))
        dz, df = _difference(robot, ideal)
        rows.append((label, dz, df, robot.metrics()["peak_force"], ideal.metrics()["peak_force"]))
    print("| the robot, paper_improved's law, true state | max dz1 mm | max df N | "
          "peak N (robot / ideal) |")
    print("|---|---|---|---|")
    for label, dz, df, peak, ideal_peak in rows:
        print(f"| {label} | {1e3 * dz:.3f} | {df:.2f} | {peak:.2f} / {ideal_peak:.2f} |")
    return rows


def robot_figures(name, overrides):
    scenario = load_scenario(name, overrides)
    built = build_diagram(scenario)
    result = simulate(scenario, built=built)
    metrics = result.metrics()
    criteria = metrics["criteria"]
    handles = built.tool.handles
    plant, extra = handles.plant, result.extra
    q = np.vstack([extra[f"q{i + 1}"] for i in range(plant.num_positions())])
    tau = np.vstack([extra[f"tau{i + 1}"] for i in range(plant.num_velocities())])
    margin = min(float(np.min(q - plant.GetPositionLowerLimits()[:, None])),
                 float(np.min(plant.GetPositionUpperLimits()[:, None] - q)))
    trips = metrics.get("supervisor_trips") or []
    return {"peak": criteria["peak_force"]["value"],
            "residual": criteria["residual_amplitude"]["value"],
            "stationary": criteria["stationary_force_error"]["value"],
            "rms": criteria["estimation_rms"]["value"], "passed": metrics["passed"],
            "trips": ", ".join(f"{t['cause']} at {t['time']:.2f} s" for t in trips) or "-",
            "tangential": float(np.max(extra["tool_tangential_error"])),
            "orientation": float(np.degrees(np.max(extra["tool_orientation_error"]))),
            "margin": margin,
            "torque": float(np.max(np.abs(tau) / handles.controller._limits[:, None])),
            "saturated": int(np.sum(extra["arm_saturation"] > 0)),
            "rtf": metrics["real_time_factor"]}


def _print_runs(rows):
    print("| case | seed | peak N | residual mm | stationary error N | estimate RMS mm | passed | "
          "trips | probe across n mm | orientation deg | joint margin rad | torque / limit | "
          "saturated samples |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for label, seed, f in rows:
        print(f"| {label} | {seed} | {f['peak']:.2f} | {1e3 * f['residual']:.3f} | "
              f"{f['stationary']:+.3f} | {1e3 * f['rms']:.3f} | {f['passed']} | {f['trips']} | "
              f"{1e3 * f['tangential']:.3f} | {f['orientation']:.3f} | {f['margin']:.2f} | "
              f"{f['torque']:.2f} | {f['saturated']} |")


def runs_rows(seeds, rendered):
    names = ["paper_panda_synthetic", "paper_ur5_synthetic", "paper_panda_drake_synthetic"]
    if rendered:
        names += ["paper_panda", "paper_ur5", "paper_panda_drake"]
    rows = [(name, seed, robot_figures(name, {"seed": seed})) for name in names
            for seed in seeds]
    _print_runs(rows)
    return rows


def inertia_rows(seeds):
    cases = [("links 10 % lighter",
              {"tool.arm.inertia_errors": {link: 0.9 for link in PANDA_LINKS}}),
             ("links 10 % heavier",
              {"tool.arm.inertia_errors": {link: 1.1 for link in PANDA_LINKS}}),
             ("alternate links -10 %, +10 %",
              {"tool.arm.inertia_errors": {link: (0.9 if i % 2 else 1.1)
                                           for i, link in enumerate(PANDA_LINKS)}}),
             ("joints' friction 0.5 N m", {"tool.arm.joint_friction": [0.5] * 7})]
    rows = [(f"paper_panda_synthetic, {label}{without}", seed, robot_figures(
        "paper_panda_synthetic", {"seed": seed, **overrides, **off}))
        for without, off in (("", {}), (", no disturbance observer",
                                        {"tool.arm.disturbance_time_constant": None}))
        for label, overrides in cases for seed in seeds]
    _print_runs(rows)
    return rows


def speed(pairs):
    panda, improved, factors = [], [], []
    for _ in range(pairs):
        for name, times in (("paper_panda_synthetic", panda),
                            ("paper_improved_synthetic", improved)):
            scenario = load_scenario(name)
            start = time.perf_counter()
            result = simulate(scenario)
            times.append(time.perf_counter() - start)
            if name == "paper_panda_synthetic":
                factors.append(result.metrics()["real_time_factor"])
    ratios = [a / b for a, b in zip(panda, improved)]
    print("| figure | median | range |")
    print("|---|---|---|")
    print(f"| paper_panda_synthetic's real-time factor | {statistics.median(factors):.2f}x | "
          f"[{min(factors):.2f}, {max(factors):.2f}] |")
    print(f"| its wall time (s), paper_improved_synthetic's | {statistics.median(panda):.2f}, "
          f"{statistics.median(improved):.2f} | |")
    print(f"| its wall time over paper_improved_synthetic's, {pairs} pairs | "
          f"{statistics.median(ratios):.2f}x | [{min(ratios):.2f}, {max(ratios):.2f}] |")


def main(argv=None) -> int:
    logging.getLogger("drake").setLevel(logging.ERROR)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("follow", "runs", "inertia", "speed"), default=None)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--rendered", action="store_true")
    parser.add_argument("--pairs", type=int, default=5)
    args = parser.parse_args(argv)
    parts = [args.part] if args.part else ["follow", "runs", "inertia", "speed"]
    for index, part in enumerate(parts):
        if index:
            print()
        if part == "follow":
            follow_rows()
        elif part == "runs":
            runs_rows(args.seeds, args.rendered)
        elif part == "inertia":
            inertia_rows(args.seeds)
        else:
            speed(args.pairs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
