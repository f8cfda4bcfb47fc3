"""Tests of diagrams/scenario/camera.py: the rendered camera, its capture timing, the tracker on its frames."""

import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    RenderCameraCore,
    RenderEngineGlParams,
    RenderEngineVtkParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from active_damping.diagrams.scenario.camera import (
    CameraConfig,
    add_camera,
    configure_texture_filtering,
    look_at,
    make_tracker,
    tracker_intrinsics,
)
from active_damping.systems.sensing.background_camera import BackgroundColorCamera, SceneRenderer, make_render_engine
from active_damping.systems.parameters import ParameterError
from active_damping.systems.sensing.vision.tracker_system import BoxEdgeTracker, EdgeTrackerSystem
from active_damping.systems.plant.workpiece import WorkpieceGeometry

REPOSITORY = Path(__file__).resolve().parents[1]
NOMINAL = np.array([1.0, 0.0, 0.2])
NORMAL = np.array([0.0, 0.0, -1.0])


def test_default_pose_looks_at_the_box_from_above_the_side():
    config = CameraConfig()
    X_WC = config.X_WC()
    R = X_WC.rotation().matrix()
    forward = R[:, 2]
    to_target = np.asarray(config.target) - X_WC.translation()
    np.testing.assert_allclose(forward, to_target / np.linalg.norm(to_target), atol=1e-12)
    assert abs(R[2, 0]) < 1e-12  # image rows are horizontal
    assert R[2, 1] < 0.0  # image "down" points down in the world
    assert 1.0 <= np.linalg.norm(X_WC.translation() - NOMINAL) <= 2.0
    # The top face and two side faces are visible.
    edges, silhouette = make_tracker(config).visible_edges(NOMINAL)
    assert edges.size == 9 and np.count_nonzero(silhouette) == 6


def test_look_at_rejects_a_vertical_view():
    with pytest.raises(ValueError, match="up"):
        look_at([0.0, 0.0, 2.0], [0.0, 0.0, 0.0])


@pytest.mark.parametrize("changes, name", [
    (dict(width=0), "width"), (dict(fov_y=4.0), "fov_y"), (dict(distance=-1.0), "distance"),
    (dict(period=0.0), "period"), (dict(noise_sigma=-1.0), "noise_sigma"),
    (dict(target=[1.0, 0.0]), "target"), (dict(near=30.0), "near"),
    (dict(rendering="offline"), "rendering"), (dict(texture_filtering="cubic"), "texture_filtering"),
    (dict(renderer="opengl"), "renderer"),
])
def test_config_validation(changes, name):
    with pytest.raises(ValueError, match=name):
        CameraConfig(**changes).validate()


def test_gl_renderer_is_an_option_that_needs_a_display(monkeypatch):
    """renderer: gl asks for Drake's RenderEngineGl, refused by name without an X display;
    vtk (the default) needs none."""
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(ParameterError, match="renderer.*X display"):
        CameraConfig(renderer="gl").validate()
    assert isinstance(CameraConfig().validate().renderer_params(), RenderEngineVtkParams)
    monkeypatch.setenv("DISPLAY", ":99")
    config = CameraConfig(renderer="gl").validate()
    assert isinstance(config.renderer_params(), RenderEngineGlParams)


def test_gl_renderer_without_a_display_stops_the_command_with_one_line(tmp_path):
    environment = {key: value for key, value in os.environ.items() if key != "DISPLAY"}
    run = subprocess.run(
        [sys.executable, "-m", "active_damping.diagrams.commands.cli", "run", "paper", "--out", str(tmp_path / "run"),
         "--set", "sensing.measurement.camera.renderer=gl"],
        capture_output=True, text=True, env=environment, cwd=REPOSITORY, timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip().count("\n") == 0
    assert "sensing.measurement.camera.renderer" in run.stderr and "xvfb-run" in run.stderr
    assert not (tmp_path / "run").exists()


def test_tracker_matches_the_camera():
    config = CameraConfig(width=320, height=240, fov_y=0.9)
    tracker = make_tracker(config)
    assert isinstance(tracker, BoxEdgeTracker)
    assert (tracker.width, tracker.height) == (320, 240)
    fx, fy, cx, cy = tracker_intrinsics(config)
    assert (tracker.fx, tracker.fy, tracker.cx, tracker.cy) == (fx, fy, cx, cy)
    np.testing.assert_allclose(tracker.X_WC, config.X_WC().GetAsMatrix4())


_CAMERAS = []


@pytest.fixture(autouse=True)
def close_cameras():
    """Releases the worker threads and renderers of the background cameras a test made."""
    yield
    while _CAMERAS:
        _CAMERAS.pop().close()


def _add_camera(builder, scene_graph, config, name="camera"):
    camera = add_camera(builder, scene_graph, config, name=name)
    if isinstance(camera.sensor, BackgroundColorCamera):
        _CAMERAS.append(camera.sensor)
    return camera


def _scene(config, z_trajectory=None):
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    workpiece = builder.AddSystem(WorkpieceGeometry(scene_graph, NOMINAL, NORMAL))
    builder.Connect(workpiece.get_geometry_pose_output_port(),
                    scene_graph.get_source_pose_port(workpiece.source_id()))
    camera = _add_camera(builder, scene_graph, config)
    if z_trajectory is None:
        builder.ExportInput(workpiece.get_environment_state_input_port(), "environment_state")
    else:
        source = builder.AddSystem(TrajectorySource(z_trajectory))
        builder.Connect(source.get_output_port(), workpiece.get_environment_state_input_port())
    return builder, camera


def test_rendered_frame_is_tracked_with_the_rendering_intrinsics():
    config = CameraConfig(noise_sigma=0.0, rendering="inline")
    builder, camera = _scene(config)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    z1 = -0.013
    diagram.get_input_port(0).FixValue(context, [z1, 0.0])
    frame = camera.get_clean_color_image_output_port().Eval(
        camera.sensor.GetMyContextFromRoot(context)).data.copy()
    assert frame.shape == (480, 640, 4)
    truth = NOMINAL + NORMAL * z1
    tracker = make_tracker(config)
    result = tracker.track(frame, truth + [0.008, -0.006, 0.01])
    assert result.valid, result.reason
    assert np.linalg.norm(result.position - truth) < 0.2e-3
    # With CameraInfo's principal point as is, the half-pixel shift of the
    # VTK render shows as a bias of about a millimetre.
    info = config.camera_info()
    naive = BoxEdgeTracker(640, 480, info.focal_x(), info.focal_y(), info.center_x(),
                           info.center_y(), config.X_WC().GetAsMatrix4())
    assert np.linalg.norm(naive.track(frame, truth).position - truth) > 0.8e-3


def _tracked_moving_box(config, speed, offset, deferred=False):
    """A box moving at ``speed`` from z1 = 12 mm, its camera, and an EdgeTrackerSystem running
    ``offset`` after each capture from a prediction 7.7 mm off the truth; returns (simulator,
    tracker system, camera)."""
    times = [0.0, 1.0]
    z = np.array([[0.012, 0.012 + speed], [speed, speed]])
    builder, camera = _scene(config, PiecewisePolynomial.FirstOrderHold(times, z))
    error = np.array([0.004, -0.003, 0.005])
    positions = np.column_stack([NOMINAL + NORMAL * z1 + error for z1 in z[0]])
    prediction = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.FirstOrderHold(times, positions)))
    tracker_system = builder.AddSystem(EdgeTrackerSystem(make_tracker(config), period=0.04,
                                                         offset=offset, deferred=deferred))
    builder.Connect(camera.get_color_image_output_port(),
                    tracker_system.get_color_image_input_port())
    builder.Connect(prediction.get_output_port(),
                    tracker_system.get_predicted_position_input_port())
    return Simulator(builder.Build()), tracker_system, camera


def test_system_in_a_diagram_tracks_the_frame_of_the_previous_capture():
    """Box moving at 0.25 m/s: the value held at t_k is the box at t_k - 0.04."""
    config = CameraConfig(noise_sigma=8.0, seed=2, rendering="inline")
    speed = -0.25
    simulator, tracker_system, camera = _tracked_moving_box(config, speed, offset=0.002)
    context = simulator.get_mutable_context()
    tracker_context = tracker_system.GetMyContextFromRoot(context)
    hold_context = camera.hold.GetMyContextFromRoot(context)

    def truth(t):
        return NOMINAL + NORMAL * (0.012 + speed * t)

    simulator.AdvanceTo(0.001)
    assert tracker_system.get_measurement_valid_output_port().Eval(tracker_context)[0] == 0.0
    for k in (1, 2):
        simulator.AdvanceTo(0.04 * k - 0.0005)
        held = camera.get_color_image_output_port().Eval(hold_context).data.copy()
        simulator.AdvanceTo(0.04 * k)
        # The frame is held between captures: nothing is re-rendered.
        np.testing.assert_array_equal(
            camera.get_color_image_output_port().Eval(hold_context).data, held)
        assert tracker_system.get_measurement_valid_output_port().Eval(tracker_context)[0] == 1.0
        measured = tracker_system.get_position_measurement_output_port().Eval(tracker_context)
        # 10 mm between frames: the measurement is of the previous capture.
        assert np.linalg.norm(measured - truth(0.04 * (k - 1))) < 0.3e-3
        covariance = tracker_system.get_measurement_covariance_output_port().Eval(
            tracker_context).reshape(3, 3)
        assert np.all(np.linalg.eigvalsh(covariance) > 0.0)


def _arm_and_workpiece_scene(config):
    """The arm of models/arm.sdf and the workpiece in one SceneGraph, with an inline and a
    background camera of the same configuration looking at them."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    Parser(plant).AddModels(str(REPOSITORY / "models" / "arm.sdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    workpiece = builder.AddSystem(WorkpieceGeometry(scene_graph, NOMINAL, NORMAL))
    builder.Connect(workpiece.get_geometry_pose_output_port(),
                    scene_graph.get_source_pose_port(workpiece.source_id()))
    speed = -0.25
    z = np.array([[0.012, 0.012 + speed], [speed, speed]])
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 1.0], z)))
    builder.Connect(source.get_output_port(), workpiece.get_environment_state_input_port())
    inline = _add_camera(builder, scene_graph, config.replace(rendering="inline"), name="inline")
    background = _add_camera(builder, scene_graph, config.replace(rendering="background"),
                             name="background")
    diagram = builder.Build()
    return diagram, plant, inline, background


def test_background_camera_gives_the_inline_cameras_pixels_at_each_capture():
    """The arm moving (falling, unactuated) and the box moving: at every capture the background
    camera's clean frame equals what an RgbdSensor in the diagram renders at that instant, and
    its noisy frame equals the inline camera's held noisy frame."""
    config = CameraConfig(noise_sigma=8.0, seed=5)
    diagram, plant, inline, background = _arm_and_workpiece_scene(config)
    assert isinstance(background.sensor, BackgroundColorCamera) and background.hold is None
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), [-0.4, 1.3, 0.7])
    background_context = background.sensor.GetMyContextFromRoot(context)
    clean = background.get_clean_color_image_output_port()
    noisy = background.get_color_image_output_port()
    # Before the first capture there is no frame.
    assert clean.Eval(background_context).width() == 0
    assert noisy.Eval(background_context).width() == 0
    previous = None
    for k in range(3):
        simulator.AdvanceTo(0.04 * k)
        # The capture at t_k has not been handled yet: render the inline reference now.
        reference = inline.get_clean_color_image_output_port().Eval(
            inline.sensor.GetMyContextFromRoot(context)).data.copy()
        simulator.AdvanceTo(0.04 * k + 0.03)
        frame = clean.Eval(background_context).data.copy()
        np.testing.assert_array_equal(frame, reference)
        # Both cameras hold the same noisy frame until the next capture.
        held_inline = inline.get_color_image_output_port().Eval(
            inline.hold.GetMyContextFromRoot(context)).data
        np.testing.assert_array_equal(noisy.Eval(background_context).data, held_inline)
        assert np.any(held_inline != frame)
        if previous is not None:
            assert np.count_nonzero(np.any(frame != previous, axis=2)) > 1000
        previous = frame


def test_recorded_captures_render_again_to_the_same_frames():
    """record_captures keeps every capture in order; a renderer from make_renderer, on this
    thread, turns a recorded row back into that capture's clean frame (the bench's render floor
    renders a run's frames this way)."""
    diagram, plant, _, background = _arm_and_workpiece_scene(CameraConfig(noise_sigma=8.0, seed=5))
    sensor = background.sensor
    assert sensor.recorded_captures() is None
    sensor.record_captures()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), [-0.4, 1.3, 0.7])
    background_context = sensor.GetMyContextFromRoot(context)
    clean = background.get_clean_color_image_output_port()
    frames = []
    for k in range(3):
        simulator.AdvanceTo(0.04 * k + 0.03)
        frames.append(clean.Eval(background_context).data.copy())
    captures = sensor.recorded_captures()
    count = sensor.geometry_count()
    assert captures.shape == (3, 1 + 12 * count)
    np.testing.assert_allclose(captures[:, 0], [0.0, 0.04, 0.08])
    renderer = sensor.make_renderer()
    for row, frame in zip(captures, frames):
        np.testing.assert_array_equal(renderer.render(row[1:].reshape(-1, 3, 4)).data, frame)
    # The arm fell between the captures: the rows differ.
    assert not np.array_equal(captures[0, 1:], captures[2, 1:])
    # The empty scene's frame is the clear colour everywhere, where the scene's is not.
    empty = sensor.make_renderer(empty=True).render(np.zeros((0, 3, 4))).data
    assert empty.shape == frames[0].shape
    assert np.all(empty == empty[0, 0]) and not np.all(frames[0] == frames[0][0, 0])
    sensor.close()


@pytest.fixture
def render_threads(monkeypatch):
    """The thread of every frame the background cameras render, in order."""
    threads = []
    render = SceneRenderer.render

    def recording_render(self, poses):
        threads.append(threading.current_thread())
        return render(self, poses)

    monkeypatch.setattr(SceneRenderer, "render", recording_render)
    return threads


def test_background_camera_renders_on_its_worker_thread_and_adds_the_noise(render_threads):
    threads = render_threads
    config = CameraConfig(noise_sigma=8.0, seed=4)
    builder, camera = _scene(config, PiecewisePolynomial.ZeroOrderHold([0.0, 1.0],
                                                                       np.zeros((2, 2))))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(0.05)
    camera_context = camera.sensor.GetMyContextFromRoot(context)
    noisy = camera.get_color_image_output_port().Eval(camera_context).data.astype(int)
    clean = camera.get_clean_color_image_output_port().Eval(camera_context).data.astype(int)
    # Two captures of a scene that did not move: rendered once, off the main thread.
    assert len(threads) == 1 and threads[0] is not threading.current_thread()
    # ... but each capture has noise of its own: the frame of the capture at 0.04 s.
    np.testing.assert_array_equal(noisy, camera.noise.add_noise(clean.astype(np.uint8), 0.04))
    # Away from saturation the noise has the configured spread.
    unsaturated = (clean[:, :, :3] > 40) & (clean[:, :, :3] < 215)
    difference = (noisy - clean)[:, :, :3][unsaturated]
    assert unsaturated.sum() > 10000 and abs(difference.std() - 8.0) < 0.3
    np.testing.assert_array_equal(noisy[:, :, 3], clean[:, :, 3])
    camera.sensor.close()


def test_background_camera_tracked_late_measures_the_capture():
    """A tracker reading the frame 38 ms after the capture measures the box at the capture."""
    config = CameraConfig(noise_sigma=8.0, seed=2)
    speed = -0.25
    simulator, tracker_system, camera = _tracked_moving_box(config, speed, offset=0.038)
    tracker_context = tracker_system.GetMyContextFromRoot(simulator.get_mutable_context())
    for k in (1, 2):
        simulator.AdvanceTo(0.04 * k)
        assert tracker_system.get_measurement_valid_output_port().Eval(tracker_context)[0] == 1.0
        measured = tracker_system.get_position_measurement_output_port().Eval(tracker_context)
        truth = NOMINAL + NORMAL * (0.012 + speed * 0.04 * (k - 1))
        assert np.linalg.norm(measured - truth) < 0.3e-3


def test_a_deferred_tracker_holds_the_same_measurements_and_tracks_while_the_next_frame_renders():
    """deferred=True: the same held measurements as the tracker that tracks at its update, at
    every 4 ms sample; each frame is tracked in the publish phase of the next capture, after the
    background camera has started that capture's render, and once."""
    config = CameraConfig(noise_sigma=8.0, seed=2)
    runs = {}
    for deferred in (False, True):
        simulator, tracker_system, camera = _tracked_moving_box(config, -0.25, offset=0.038,
                                                                deferred=deferred)
        tracker = tracker_system.tracker()
        events = []
        track = tracker.track
        tracker.track = lambda image, prediction, track=track, events=events: (
            events.append(("track", camera.sensor.frames_held())), track(image, prediction))[1]
        context = simulator.get_mutable_context()
        tracker_context = tracker_system.GetMyContextFromRoot(context)
        samples = []
        # Read 1 ms after each 4 ms instant: the simulator handles an instant's events when it
        # moves past it.
        for t in np.arange(0.001, 0.2, 0.004):
            simulator.AdvanceTo(t)
            samples.append(np.concatenate([
                tracker_system.get_position_measurement_output_port().Eval(tracker_context),
                tracker_system.get_measurement_covariance_output_port().Eval(tracker_context),
                tracker_system.get_measurement_valid_output_port().Eval(tracker_context)]))
        runs[deferred] = (np.array(samples), events)
        camera.sensor.close()
    np.testing.assert_array_equal(runs[True][0], runs[False][0])
    assert runs[True][0][:, 12].sum() > 30                    # valid measurements held
    # One tracking a frame; the deferred one sees the next capture's render already asked for.
    assert len(runs[True][1]) == len(runs[False][1]) == 4
    assert [frames for _, frames in runs[True][1]] == [2, 3, 4, 4]
    with pytest.raises(ValueError, match="capture_offset"):
        EdgeTrackerSystem(make_tracker(config), period=0.04, offset=0.01, deferred=True,
                          capture_offset=0.02)


def test_background_camera_rejects_bad_arguments():
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    config = CameraConfig()
    core = RenderCameraCore(config.renderer_name, config.camera_info(), ClippingRange(0.05, 20.0),
                            RigidTransform())
    camera = ColorRenderCamera(core, False)
    with pytest.raises(ValueError, match="perception"):
        BackgroundColorCamera(scene_graph, config.X_WC(), camera, period=0.04)
    WorkpieceGeometry(scene_graph, NOMINAL, NORMAL)
    with pytest.raises(ValueError, match="period"):
        BackgroundColorCamera(scene_graph, config.X_WC(), camera, period=0.0)
    with pytest.raises(ValueError, match="offset"):
        BackgroundColorCamera(scene_graph, config.X_WC(), camera, period=0.04, offset=-1.0)
    with pytest.raises(ValueError, match="renderer_params"):
        BackgroundColorCamera(scene_graph, config.X_WC(), camera, period=0.04,
                              renderer_params=CameraConfig())
    with pytest.raises(ValueError, match="renderer_params"):
        make_render_engine(object())


def test_background_camera_close_releases_the_worker_and_a_new_capture_restarts_it(
        render_threads):
    threads = render_threads
    config = CameraConfig(noise_sigma=0.0)
    moving = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, -0.2], [0.0, 0.0]]))
    builder, camera = _scene(config, moving)
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    camera_context = camera.sensor.GetMyContextFromRoot(context)
    port = camera.get_color_image_output_port()
    simulator.AdvanceTo(0.01)
    first = port.Eval(camera_context).data.copy()
    camera.sensor.close()
    assert len(threads) == 1 and not threads[0].is_alive()
    # The frame already rendered is still there.
    np.testing.assert_array_equal(port.Eval(camera_context).data, first)
    simulator.AdvanceTo(0.05)
    second = port.Eval(camera_context).data
    assert np.count_nonzero(np.any(second != first, axis=2)) > 100
    assert len(threads) == 2 and threads[1] is not threads[0]
    camera.sensor.close()


def test_background_camera_refuses_a_scene_that_changed_after_it_was_made():
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    workpiece = builder.AddSystem(WorkpieceGeometry(scene_graph, NOMINAL, NORMAL))
    builder.Connect(workpiece.get_geometry_pose_output_port(),
                    scene_graph.get_source_pose_port(workpiece.source_id()))
    builder.ExportInput(workpiece.get_environment_state_input_port(), "environment_state")
    camera = _add_camera(builder, scene_graph, CameraConfig())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.get_input_port(0).FixValue(context, [0.0, 0.0])
    simulator.AdvanceTo(0.01)
    scene_graph.RemoveRole(scene_graph.GetMyMutableContextFromRoot(context),
                           workpiece.source_id(), workpiece.geometry_id(), Role.kPerception)
    with pytest.raises(RuntimeError, match="perception geometry changed"):
        simulator.AdvanceTo(0.05)
    assert camera.sensor.get_color_image_output_port().Eval(
        camera.sensor.GetMyContextFromRoot(context)).width() == 640


def test_texture_filtering_flags_are_read_as_mesa_reads_them():
    from active_damping.diagrams.scenario.camera import lp_perf_for as configured

    assert configured("no_mipmap no_linear", "linear") == "no_mipmap"
    assert configured("no_linear", "linear") is None
    assert configured(None, "linear") is None
    assert configured("texmem;no_mipmap", "nearest") == "texmem,no_mipmap,no_linear"
    assert configured(None, "nearest") == "no_linear"
    assert configured("all", "nearest") == "all"
    with pytest.raises(ValueError, match="LP_PERF=all"):
        configured("all", "linear")


def test_texture_filtering_is_one_setting_per_process():
    configure_texture_filtering(CameraConfig().texture_filtering)
    other = "linear" if CameraConfig().texture_filtering == "nearest" else "nearest"
    with pytest.raises(ValueError, match="texture_filtering"):
        configure_texture_filtering(other)
    assert ("no_linear" in os.environ.get("LP_PERF", "").split(",")) == (
        CameraConfig().texture_filtering == "nearest")


_RENDER_IN_A_NEW_PROCESS = """
import sys
import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.framework import DiagramBuilder
from active_damping.diagrams.scenario.camera import CameraConfig, add_camera
from active_damping.systems.plant.workpiece import WorkpieceGeometry
builder = DiagramBuilder()
scene_graph = builder.AddSystem(SceneGraph())
workpiece = builder.AddSystem(WorkpieceGeometry(scene_graph, [1.0, 0.0, 0.2], [0.0, 0.0, -1.0]))
builder.Connect(workpiece.get_geometry_pose_output_port(),
                scene_graph.get_source_pose_port(workpiece.source_id()))
builder.ExportInput(workpiece.get_environment_state_input_port(), "environment_state")
camera = add_camera(builder, scene_graph, CameraConfig(texture_filtering=sys.argv[1],
                                                      rendering="inline"))
diagram = builder.Build()
context = diagram.CreateDefaultContext()
diagram.get_input_port(0).FixValue(context, [0.0, 0.0])
frame = camera.get_clean_color_image_output_port().Eval(
    camera.sensor.GetMyContextFromRoot(context)).data
np.save(sys.argv[2], frame)
"""


def test_texture_filtering_changes_the_rendered_edges(tmp_path):
    """Rendered in two new processes: bilinear filtering (with VTK's FXAA) smooths edges and
    texture, nearest filtering leaves hard steps."""
    frames = {}
    for filtering in ("linear", "nearest"):
        path = tmp_path / f"{filtering}.npy"
        environment = {k: v for k, v in os.environ.items() if k != "LP_PERF"}
        subprocess.run([sys.executable, "-c", _RENDER_IN_A_NEW_PROCESS, filtering,
                        str(path)], check=True, env=environment, timeout=120)
        frames[filtering] = np.load(path)[:, :, :3].astype(int)
    changed = np.any(frames["linear"] != frames["nearest"], axis=2)
    assert 0.001 < changed.mean() < 0.5

    def roughness(frame):
        # Mean absolute Laplacian of the grey image: hard steps at edges and texels raise it.
        grey = frame.mean(axis=2)
        laplacian = (grey[1:-1, :-2] + grey[1:-1, 2:] + grey[:-2, 1:-1] + grey[2:, 1:-1]
                     - 4.0 * grey[1:-1, 1:-1])
        return np.abs(laplacian).mean()

    assert roughness(frames["nearest"]) > 1.1 * roughness(frames["linear"])
