"""``active-damping bench [SCENARIO]``: where a run's time goes.

A run is simulated twice in this process: once plainly, for its wall time, the CPU time of the
simulation's (main) thread and of every other thread (the background camera's worker and Mesa's
rasteriser threads), and the real-time factor; once under ``cProfile`` (main thread), whose
cumulative times of the systems' callbacks split the main thread's time by stage (scaled to the
plain run's main-thread CPU; what is left is Drake's C++: integration, the plant, events, logging).
Then, for a scenario that renders, the render floor: the run's frames rendered one after the
other and nothing else; and the edge tracker alone, in frames per second. The outputs a run writes
(log, metrics, figures) are timed last.
"""

import cProfile
import dataclasses
import pstats
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

# Stage -> the callbacks whose cumulative time is that stage's (file suffix, function name).
STAGES = {
    "image noise": [("systems/image_noise.py", "add_noise")],
    "tracking": [("systems/edge_tracker.py", "track")],
    "waiting for frames": [("systems/background_camera.py", "_calc_image")],
    "observer": [("systems/observer.py", "_update")],
    "controller": [("systems/controller.py", "_update"), ("systems/controller.py",
                                                           "_calc_tool_acceleration"),
                   ("systems/impedance.py", "_update")],
    "arm (Python side)": [("systems/arm.py", "_update_torque"), ("systems/arm.py", "_calc_actuation"),
                          ("systems/arm.py", "_calc_tool_state"),
                          ("systems/arm.py", "_calc_spatial_forces")],
    "contact and sensors": [("systems/contact.py", "_calc_contact_force"),
                            ("systems/force_sensor.py", "_update"),
                            ("systems/force_sensor.py", "_calc_force_sample"),
                            ("systems/position_sensor.py", "_update"),
                            ("systems/position_sensor.py", "_capture"),
                            ("systems/faults.py", "frame")],
    "run monitor": [("diagrams/monitor.py", "__call__")],
}


def _cpu():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def timed_run(scenario):
    from diagrams.contact_transition import build_diagram, simulate
    built = build_diagram(scenario)
    cpu, main, wall = _cpu(), time.thread_time(), time.perf_counter()
    result = simulate(scenario, built=built)
    return result, {"wall": time.perf_counter() - wall, "main": time.thread_time() - main,
                    "cpu": _cpu() - cpu}


def stage_split(scenario):
    """Main-thread wall seconds by stage from a profiled run (profiler time included)."""
    from diagrams.contact_transition import build_diagram, simulate
    built = build_diagram(scenario)
    profile = cProfile.Profile()
    wall = time.perf_counter()
    profile.enable()
    simulate(scenario, built=built)
    profile.disable()
    total = time.perf_counter() - wall
    stats = pstats.Stats(profile).stats
    split = {}
    for stage, entries in STAGES.items():
        seconds = 0.0
        for (filename, _, function), (_, _, _, cumulative, _) in stats.items():
            if any(filename.endswith(suffix) and function == name for suffix, name in entries):
                seconds += cumulative
        split[stage] = seconds
    # The tracker reads the image, so its callback holds the wait and the noise: count them once.
    split["waiting for frames"] = max(split["waiting for frames"] - split["image noise"], 0.0)
    return split, total


def render_floor(built, frames):
    """(wall, CPU) of rendering ``frames`` frames of the scene one after the other, nothing else."""
    from systems.background_camera import BackgroundColorCamera, _Renderer
    sensor = built.camera.sensor
    if not isinstance(sensor, BackgroundColorCamera):
        return None
    renderer = _Renderer(sensor._scene, sensor._X_WC, sensor._color_camera,
                         sensor._renderer_params)
    poses = np.array([np.eye(4)[:3].ravel()] * len(sensor._scene.entries))
    renderer.render(poses.reshape(-1, 3, 4))   # warm up
    cpu, wall = _cpu(), time.perf_counter()
    for k in range(frames):
        moved = poses.copy()
        moved[:, 11] = 1e-4 * k   # a different pose every frame, as in a run
        renderer.render(moved.reshape(-1, 3, 4))
    return time.perf_counter() - wall, _cpu() - cpu


def tracker_rate(built, scenario, repeats=200):
    """Frames per second of the edge tracker alone on a rendered frame of the scene."""
    from diagrams.contact_transition import simulate
    frames = {}

    def grab(b, context):
        port = b.camera.get_color_image_output_port()
        frames["image"] = port.Eval(port.get_system().GetMyContextFromRoot(context)).data.copy()

    short = dataclasses.replace(scenario, simulation=dataclasses.replace(
        scenario.simulation, duration=0.2, approach_only=True))
    simulate(short, at_end=grab)
    tracker = built.tracker.tracker()
    prediction = np.asarray(scenario.environment.nominal_position, dtype=float)
    started = time.perf_counter()
    for _ in range(repeats):
        tracker.track(frames["image"], prediction)
    return repeats / (time.perf_counter() - started)


def bench_command(args) -> int:
    from diagrams.cli import _parse_overrides
    from diagrams.contact_transition import build_diagram
    from diagrams import plots
    from diagrams.scenario import load_scenario

    scenario = load_scenario(args.scenario, _parse_overrides(args.overrides))
    print(f"scenario {scenario.name}: {scenario.simulation.duration:g} s simulated", flush=True)
    runs = [timed_run(scenario) for _ in range(args.repeat)]
    result, plain = min(runs, key=lambda item: item[1]["wall"])
    split, profiled_wall = stage_split(scenario)
    scale = plain["wall"] / profiled_wall if profiled_wall > 0 else 0.0
    others = max(plain["cpu"] - plain["main"], 0.0)
    print(f"  wall {plain['wall']:.2f} s, {scenario.simulation.duration / plain['wall']:.2f}x "
          f"real time (best of {args.repeat}); CPU {plain['cpu']:.2f} s: main thread "
          f"{plain['main']:.2f} s, other threads (camera worker, rasteriser) {others:.2f} s")
    print(f"  the main thread's wall time by stage (profiled, scaled to the plain run):")
    rows = []
    accounted = 0.0
    for stage, seconds in split.items():
        if seconds > 0:
            rows.append((stage, seconds * scale))
            accounted += seconds * scale
    rows.append(("Drake C++: integration, plant, events, logging",
                 max(plain["wall"] - accounted, 0.0)))
    for stage, seconds in rows:
        print(f"    {stage:48s} {seconds:6.3f} s {100 * seconds / plain['wall']:4.0f}%")
    built = build_diagram(scenario)
    print(f"  outputs (log, metrics, figures), after the run: "
          f"{_time_outputs(result, scenario, plots):.3f} s")
    if built.camera is not None:
        frames = int(round(scenario.simulation.duration / scenario.sensing.measurement_period))
        floor = render_floor(built, frames)
        if floor is not None:
            wall, cpu = floor
            print(f"  render floor: {frames} frames one after the other, {wall:.2f} s wall "
                  f"({cpu:.2f} s CPU), {1e3 * wall / frames:.1f} ms a frame; the run takes "
                  f"{plain['wall'] / wall:.2f}x the floor")
        rate = tracker_rate(built, scenario)
        print(f"  edge tracker alone: {rate:.0f} frames/s ({1e3 / rate:.2f} ms a frame)")
        built.close()
    return 0


def _time_outputs(result, scenario, plots):
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        result.save(out)
        plots.plot_positions(result, out / "positions.png",
                             show_estimate=scenario.sensing.estimate == "observer")
        plots.plot_force(result, out / "force.png", max_force=scenario.damping.max_force,
                         stationary_force=result.stationary_force or None)
    return time.perf_counter() - started
