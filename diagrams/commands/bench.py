"""``active-damping bench [SCENARIO]``: where a run's time goes.

A run is simulated plainly ``--repeat`` times in this process, for its wall time, the CPU time of
the simulation's (main) thread and of every other thread (the background camera's worker and
Mesa's rasteriser threads), and the real-time factor (of the fastest run; with several runs the
fastest, median and slowest wall times too); then once under ``cProfile`` (main thread), whose
cumulative times of the systems' callbacks split the main thread's time by stage (scaled to the
plain run's main-thread CPU; what is left is Drake's C++: integration, the plant, events, logging).
Then, for a scenario that renders, the render floor: the run's frames (their recorded poses)
rendered one after the other and nothing else, and as many frames of an empty scene (the cost of a
frame whatever it shows); the CPU floor: the frames' CPU time and the main thread's spread over
the machine's cores with perfect overlap, the best a run could do; and the edge tracker alone, in
frames per second. The outputs a run writes (log, metrics, figures) are timed last.
"""

import cProfile
import dataclasses
import os
import pstats
import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

# Stage -> the callbacks whose cumulative time is that stage's (file suffix, function name).
STAGES = {
    "image noise": [("systems/sensing/image_noise.py", "add_noise"),
                    ("systems/sensing/image_noise.py", "noise_field")],
    "tracking": [("systems/sensing/vision/edge_tracker.py", "track")],
    "waiting for frames": [("systems/sensing/background_camera.py", "_calc_image")],
    "observer": [("systems/estimation/observer.py", "_update")],
    "controller": [("systems/control/controllers.py", "_update"), ("systems/control/controllers.py",
                                                           "_calc_tool_acceleration")],
    "arm (Python side)": [("systems/arm/feedback_linearization.py", "_update_torque"), ("systems/arm/feedback_linearization.py", "_calc_actuation"),
                          ("systems/arm/feedback_linearization.py", "_calc_tool_state")],
    "contact and sensors": [("systems/plant/contact.py", "_calc_contact_force"),
                            ("systems/sensing/force_sensor.py", "_update"),
                            ("systems/sensing/force_sensor.py", "_calc_force_sample"),
                            ("systems/sensing/position_sensor.py", "_update"),
                            ("systems/sensing/position_sensor.py", "_capture"),
                            ("systems/sensing/faults.py", "frame")],
    "safety supervisor": [("systems/control/supervisor.py", "_watch_force"),
                          ("systems/control/supervisor.py", "_watch_health")],
    "run monitor": [("diagrams/running/monitor.py", "__call__")],
}


def _cpu():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def timed_run(scenario):
    """(result, times, built): the run's wall time, the CPU time of its main thread and of the
    process, and, for a background camera, its captures (the poses of every frame the run
    rendered); ``built`` is the run's diagram."""
    from active_damping.diagrams.builder import build_diagram
    from active_damping.diagrams.running.simulation import simulate
    from active_damping.systems.sensing.background_camera import BackgroundColorCamera
    built = build_diagram(scenario)
    sensor = built.camera.sensor if built.camera is not None else None
    recording = isinstance(sensor, BackgroundColorCamera)
    if recording:
        sensor.record_captures()
    cpu, main, wall = _cpu(), time.thread_time(), time.perf_counter()
    result = simulate(scenario, built=built)
    times = {"wall": time.perf_counter() - wall, "main": time.thread_time() - main,
             "cpu": _cpu() - cpu}
    times["captures"] = sensor.recorded_captures() if recording else None
    return result, times, built


def stage_split(scenario):
    """Main-thread wall seconds by stage from a profiled run (profiler time included)."""
    from active_damping.diagrams.builder import build_diagram
    from active_damping.diagrams.running.simulation import simulate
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
        for (filename, _, function), (_, _, _, cumulative, callers) in stats.items():
            if any(filename.endswith(suffix) and function == name for suffix, name in entries):
                # A callback called from another of the same stage is counted in the caller's.
                seconds += cumulative - sum(
                    caller_stats[3] for (caller_file, _, caller), caller_stats in callers.items()
                    if any(caller_file.endswith(suffix) and caller == name
                           for suffix, name in entries))
        split[stage] = seconds
    # The tracker reads the image, so its callback holds the wait and the noise: count them once.
    split["waiting for frames"] = max(split["waiting for frames"] - split["image noise"], 0.0)
    return split, total


def render_floor(built, captures):
    """(wall, CPU) of rendering a run's frames (``captures``, from :func:`timed_run`) one after
    the other on this thread, and nothing else; None without a background camera or captures."""
    from active_damping.systems.sensing.background_camera import BackgroundColorCamera
    sensor = built.camera.sensor if built.camera is not None else None
    if not isinstance(sensor, BackgroundColorCamera) or captures is None or len(captures) == 0:
        return None
    return _render_all(sensor.make_renderer(), [row[1:].reshape(-1, 3, 4) for row in captures])


def empty_frame_floor(built, frames):
    """(wall, CPU) of rendering ``frames`` frames of the run's camera over a scene without
    geometry, one after the other: what the renderer costs a frame whatever the frame shows."""
    sensor = built.camera.sensor
    return _render_all(sensor.make_renderer(empty=True), [np.zeros((0, 3, 4))] * frames)


def _render_all(renderer, frames):
    renderer.render(frames[0])   # warm up: the renderer's start-up is not a frame's cost
    cpu, wall = _cpu(), time.perf_counter()
    for poses in frames:
        renderer.render(poses)
    return time.perf_counter() - wall, _cpu() - cpu


def tracker_rate(scenario, repeats=200):
    """Frames per second of the edge tracker alone on a rendered frame of the scene (from a short
    run of the approach)."""
    from active_damping.diagrams.running.simulation import simulate
    frames = {}

    def grab(b, context):
        port = b.camera.get_color_image_output_port()
        frames["image"] = port.Eval(port.get_system().GetMyContextFromRoot(context)).data.copy()
        frames["tracker"] = b.tracker.tracker()

    short = dataclasses.replace(scenario, simulation=dataclasses.replace(
        scenario.simulation, duration=0.2, approach_only=True))
    simulate(short, at_end=grab)
    tracker = frames["tracker"]
    prediction = np.asarray(scenario.environment.nominal_position, dtype=float)
    started = time.perf_counter()
    for _ in range(repeats):
        tracker.track(frames["image"], prediction)
    return repeats / (time.perf_counter() - started)


@dataclasses.dataclass
class RenderFloor:
    """A rendering scenario's floors (seconds): its frames rendered one after the other, the same
    camera over an empty scene, and the CPU floor over the machine's cores."""
    frames: int
    wall: float
    cpu: float
    empty_wall: float
    empty_cpu: float
    cores: int
    best_wall: float            # the CPU floor: the best wall time a run could have here
    tracker_rate: float         # frames per second of the edge tracker alone


@dataclasses.dataclass
class BenchReport:
    """What ``active-damping bench`` measures (seconds): the plain runs' wall times, the fastest
    run's CPU split, the main thread's time by stage (the last, "Drake C++: ...", is what the
    profiled callbacks leave), the outputs' time and, for a rendering scenario, its floors."""
    scenario: str
    duration: float
    walls: list
    wall: float
    cpu: float
    main_cpu: float
    stages: dict
    outputs: float
    floor: RenderFloor | None = None

    @property
    def real_time_factor(self):
        return self.duration / self.wall

    @property
    def other_cpu(self):
        """The CPU time of the threads other than the simulation's (camera worker, rasteriser)."""
        return max(self.cpu - self.main_cpu, 0.0)


DRAKE_STAGE = "Drake C++: integration, plant, events, logging"


def bench(scenario, repeat=1, step=None) -> BenchReport:
    """Measures ``scenario`` as the module docstring says; ``repeat`` plain runs. ``step``, if
    given, is called with the name of each measurement as it starts (a progress bar)."""
    step = step or (lambda name: None)
    runs = []
    for index in range(repeat):
        step(f"plain run {index + 1} of {repeat}")
        runs.append(timed_run(scenario))
    result, plain, built = min(runs, key=lambda item: item[1]["wall"])
    step("profiled run")
    split, profiled_wall = stage_split(scenario)
    scale = plain["wall"] / profiled_wall if profiled_wall > 0 else 0.0
    stages = {stage: seconds * scale for stage, seconds in split.items() if seconds > 0}
    stages[DRAKE_STAGE] = max(plain["wall"] - sum(stages.values()), 0.0)
    report = BenchReport(scenario.name, scenario.simulation.duration,
                         [times["wall"] for _, times, _ in runs], plain["wall"], plain["cpu"],
                         plain["main"], stages, _time_outputs(result, scenario))
    if built.camera is not None:
        step("render floor")
        floor = render_floor(built, plain["captures"])
        if floor is not None:
            wall, cpu = floor
            frames = len(plain["captures"])
            empty_wall, empty_cpu = empty_frame_floor(built, frames)
            cores = os.cpu_count() or 1
            best = max(wall, plain["main"], (cpu + plain["main"]) / cores)
            report.floor = RenderFloor(frames, wall, cpu, empty_wall, empty_cpu, cores, best,
                                       tracker_rate(scenario))
    return report


def print_report(report: BenchReport):
    duration = report.duration
    print(f"  wall {report.wall:.2f} s, {report.real_time_factor:.2f}x real time (best of "
          f"{len(report.walls)}); CPU {report.cpu:.2f} s: main thread {report.main_cpu:.2f} s, "
          f"other threads (camera worker, rasteriser) {report.other_cpu:.2f} s")
    if len(report.walls) > 1:
        walls = sorted(report.walls)
        low, median, high = walls[0], statistics.median(walls), walls[-1]
        print(f"  the {len(walls)} runs: wall {low:.3f} / {median:.3f} / {high:.3f} s (fastest / "
              f"median / slowest), {duration / low:.2f}x / {duration / median:.2f}x / "
              f"{duration / high:.2f}x real time")
    print("  the main thread's wall time by stage (profiled, scaled to the plain run):")
    for stage, seconds in report.stages.items():
        print(f"    {stage:48s} {seconds:6.3f} s {100 * seconds / report.wall:4.0f}%")
    print(f"  outputs (log, metrics, figures), after the run: {report.outputs:.3f} s")
    floor = report.floor
    if floor is not None:
        print(f"  render floor: the run's {floor.frames} frames one after the other, "
              f"{floor.wall:.2f} s wall ({floor.cpu:.2f} s CPU), "
              f"{1e3 * floor.wall / floor.frames:.1f} ms a frame; the run takes "
              f"{report.wall / floor.wall:.2f}x the floor")
        print(f"  of which fixed: the same camera over an empty scene, "
              f"{1e3 * floor.empty_wall / floor.frames:.1f} ms wall "
              f"({1e3 * floor.empty_cpu / floor.frames:.1f} ms CPU) a frame, "
              f"{100 * floor.empty_cpu / floor.cpu:.0f} % of the frames' CPU")
        print(f"  CPU floor: the frames' CPU and the main thread's, "
              f"{floor.cpu + report.main_cpu:.2f} s over {floor.cores} cores, overlapping "
              f"perfectly: {floor.best_wall:.2f} s wall, at best "
              f"{duration / floor.best_wall:.2f}x real time")
        print(f"  edge tracker alone: {floor.tracker_rate:.0f} frames/s "
              f"({1e3 / floor.tracker_rate:.2f} ms a frame)")


def bench_command(args) -> int:
    from active_damping.diagrams.scenario.documents import parse_overrides
    from active_damping.diagrams.scenario.schema import load_scenario

    from tqdm import tqdm

    scenario = load_scenario(args.scenario, parse_overrides(args.overrides))
    print(f"scenario {scenario.name}: {scenario.simulation.duration:g} s simulated", flush=True)
    steps = args.repeat + 1 + (1 if scenario.sensing.measurement.renders else 0)
    with tqdm(total=steps, leave=False, disable=None, bar_format="{l_bar}{bar}| {n}/{total} "
              "[{elapsed}<{remaining}]") as bar:
        started = []

        def step(name):
            # Each step after the first closes the one before.
            if started:
                bar.update(1)
            started.append(name)
            bar.set_description(name)
        report = bench(scenario, args.repeat, step)
        bar.update(steps - bar.n)
    print_report(report)
    return 0


def _time_outputs(result, scenario):
    from active_damping.diagrams.running.run import write_plots
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        result.save(out)
        write_plots(result, scenario, out)
    return time.perf_counter() - started
