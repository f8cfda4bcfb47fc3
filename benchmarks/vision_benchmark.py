"""Accuracy, speed and covariance honesty of the box edge tracker on rendered noisy frames.

For each camera distance (camera to the box centre, 1-2 m along the default
viewing direction) the script renders frames of the textured workpiece with
Drake's VTK camera at random displacements z1 in [-25, 25] mm, adds the
camera's Gaussian pixel noise, and tracks each frame from a prediction off
by a random vector of length up to 15 mm. It prints, per distance and over
all frames: the share of valid measurements, the error of the estimated
centre along the vertical (the contact normal) and along the camera's optical
axis (depth), the median and percentiles of the time of ``track`` alone
(rendering and noise excluded), and the consistency of the reported
covariance (mean NEES, expected 3, and the standard deviation of the
z-scores along the vertical and depth, expected 1).

Run: .venv/bin/python benchmarks/vision_benchmark.py [--frames N] [--sigma S]
     [--texture-filtering linear|nearest]
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse
import ast
import time

import numpy as np


from pydrake.geometry import SceneGraph
from pydrake.systems.framework import DiagramBuilder

from active_damping.diagrams.scenario.camera import (
    TEXTURE_FILTERINGS,
    CameraConfig,
    add_camera,
    make_tracker,
)
from active_damping.systems.plant.workpiece import WorkpieceGeometry

NOMINAL = np.array([1.0, 0.0, 0.2])
NORMAL = np.array([0.0, 0.0, -1.0])


class FrameRenderer:
    """A SceneGraph with the workpiece and the camera; renders clean frames."""

    def __init__(self, config):
        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        workpiece = builder.AddSystem(WorkpieceGeometry(scene_graph, NOMINAL, NORMAL))
        builder.Connect(workpiece.get_geometry_pose_output_port(),
                        scene_graph.get_source_pose_port(workpiece.source_id()))
        self.camera = add_camera(builder, scene_graph, config)
        builder.ExportInput(workpiece.get_environment_state_input_port(), "environment_state")
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.sensor_context = self.camera.sensor.GetMyContextFromRoot(self.context)

    def render(self, z1):
        self.diagram.get_input_port(0).FixValue(self.context, [z1, 0.0])
        port = self.camera.get_clean_color_image_output_port()
        return port.Eval(self.sensor_context).data.copy()


def run_distance(config, frames, rng, max_offset, tracker_options):
    renderer = FrameRenderer(config)
    tracker = make_tracker(config, **tracker_options)
    R_WC = config.X_WC().rotation().matrix()
    depth_axis = R_WC[:, 2]
    lateral_axis = R_WC[:, 0]
    rows = []
    for i in range(frames):
        z1 = rng.uniform(-0.025, 0.025)
        truth = NOMINAL + NORMAL * z1
        clean = renderer.render(z1)
        noisy = renderer.camera.noise.add_noise(clean, (i + 1) * config.period)
        direction = rng.standard_normal(3)
        direction /= np.linalg.norm(direction)
        offset = direction * max_offset * rng.uniform() ** (1.0 / 3.0)
        start = time.perf_counter()
        result = tracker.track(noisy, truth + offset)
        elapsed = time.perf_counter() - start
        error = result.position - truth
        row = dict(valid=result.valid, time=elapsed, vertical=float(NORMAL @ error),
                   depth=float(depth_axis @ error), error=error, reason=result.reason,
                   num_edges=result.num_edges, sigma=result.sigma)
        if result.valid:
            cov = result.covariance
            row["nees"] = float(error @ np.linalg.solve(cov, error))
            row["z_vertical"] = row["vertical"] / np.sqrt(NORMAL @ cov @ NORMAL)
            row["z_depth"] = row["depth"] / np.sqrt(depth_axis @ cov @ depth_axis)
            row["z_lateral"] = (lateral_axis @ error) / np.sqrt(lateral_axis @ cov @ lateral_axis)
            row["std_vertical"] = np.sqrt(NORMAL @ cov @ NORMAL)
            row["std_depth"] = np.sqrt(depth_axis @ cov @ depth_axis)
        rows.append(row)
    box_distance = float(np.linalg.norm(config.position() - NOMINAL))
    return box_distance, rows


def summarise(label, rows):
    valid = [r for r in rows if r["valid"]]
    times = np.array([r["time"] for r in rows]) * 1e3
    line = f"{label:>10s} {len(valid):4d}/{len(rows):<4d}"
    if valid:
        v = np.array([r["vertical"] for r in valid]) * 1e3
        d = np.array([r["depth"] for r in valid]) * 1e3
        nees = np.array([r["nees"] for r in valid])
        zv = np.array([r["z_vertical"] for r in valid])
        zd = np.array([r["z_depth"] for r in valid])
        zl = np.array([r["z_lateral"] for r in valid])
        sv = np.array([r["std_vertical"] for r in valid]) * 1e3
        sd = np.array([r["std_depth"] for r in valid]) * 1e3
        edges = np.array([r["num_edges"] for r in valid])
        line += (f" | vert mean {v.mean():+.3f} rms {np.sqrt(np.mean(v**2)):.3f}"
                 f" p95 {np.percentile(np.abs(v), 95):.3f} max {np.abs(v).max():.3f}"
                 f" | depth mean {d.mean():+.3f} rms {np.sqrt(np.mean(d**2)):.3f}"
                 f" p95 {np.percentile(np.abs(d), 95):.3f} max {np.abs(d).max():.3f}"
                 f" | NEES {nees.mean():5.2f} z_v {zv.std():4.2f} z_d {zd.std():4.2f}"
                 f" z_l {zl.std():4.2f}"
                 f" (std_v {np.median(sv):.3f} std_d {np.median(sd):.3f})"
                 f" | edges {int(np.median(edges))}")
    line += (f" | track ms median {np.median(times):.2f} p90 {np.percentile(times, 90):.2f}"
             f" p99 {np.percentile(times, 99):.2f}")
    print(line, flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=150, help="frames per distance")
    parser.add_argument("--sigma", type=float, default=CameraConfig().noise_sigma,
                        help="pixel noise (grey levels)")
    parser.add_argument("--distances", type=float, nargs="+",
                        default=[1.0, 1.25, 1.5, 1.75, 2.0],
                        help="camera to box-centre distances (m)")
    parser.add_argument("--max-offset", type=float, default=0.015,
                        help="largest prediction error (m)")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--texture-filtering", choices=TEXTURE_FILTERINGS,
                        default=CameraConfig().texture_filtering,
                        help="how the software rasteriser filters textures")
    parser.add_argument("--option", action="append", default=[],
                        help="tracker option name=value (repeatable)")
    args = parser.parse_args(argv)
    options = {}
    for item in args.option:
        name, value = item.split("=", 1)
        options[name] = ast.literal_eval(value)  # numbers, tuples, None
    rng = np.random.default_rng(args.seed)
    # Frames are rendered at chosen box positions, without simulating: the inline camera.
    base = CameraConfig(noise_sigma=args.sigma, seed=args.seed, rendering="inline",
                        texture_filtering=args.texture_filtering)
    # Distances are camera-to-box-centre; the config's is camera-to-target.
    offset_to_box = np.asarray(base.target) - NOMINAL
    print(f"edge tracker benchmark: {args.frames} frames per distance, noise sigma "
          f"{args.sigma:g} grey levels, prediction error up to {args.max_offset*1e3:g} mm, "
          f"z1 in [-25, 25] mm, {args.texture_filtering} texture filtering; errors in mm, "
          f"vertical = contact normal, depth = optical axis")
    if options:
        print(f"tracker options: {options}")
    all_rows = []
    for distance in args.distances:
        config = base.replace(distance=_target_distance(base, offset_to_box, distance))
        box_distance, rows = run_distance(config, args.frames, rng, args.max_offset, options)
        summarise(f"{box_distance:.2f} m", rows)
        all_rows += rows
    summarise("all", all_rows)
    failures = [r["reason"] for r in all_rows if not r["valid"]]
    if failures:
        print("invalid frames:", sorted(set(failures))[:5])


def _target_distance(config, offset_to_box, box_distance):
    """Camera-to-target distance that puts the camera ``box_distance`` from the box centre."""
    direction = config.position() - np.asarray(config.target, dtype=float)
    direction /= np.linalg.norm(direction)
    # |offset_to_box + s * direction| = box_distance, s > 0.
    b = float(offset_to_box @ direction)
    c = float(offset_to_box @ offset_to_box) - box_distance ** 2
    return -b + np.sqrt(b * b - c)


if __name__ == "__main__":
    main()
