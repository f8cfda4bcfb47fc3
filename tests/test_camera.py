"""Tests of diagrams/camera.py: the rendered camera, its capture timing, the tracker on its frames."""

import numpy as np
import pytest
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from diagrams.camera import (
    CameraConfig,
    add_camera,
    look_at,
    make_tracker,
    tracker_intrinsics,
)
from systems.vision import BoxEdgeTracker, EdgeTrackerSystem
from systems.workpiece import WorkpieceGeometry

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
])
def test_config_validation(changes, name):
    with pytest.raises(ValueError, match=name):
        CameraConfig(**changes).validate()


def test_tracker_matches_the_camera():
    config = CameraConfig(width=320, height=240, fov_y=0.9)
    tracker = make_tracker(config)
    assert isinstance(tracker, BoxEdgeTracker)
    assert (tracker.width, tracker.height) == (320, 240)
    fx, fy, cx, cy = tracker_intrinsics(config)
    assert (tracker.fx, tracker.fy, tracker.cx, tracker.cy) == (fx, fy, cx, cy)
    np.testing.assert_allclose(tracker.X_WC, config.X_WC().GetAsMatrix4())


def _scene(config, z_trajectory=None):
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    workpiece = builder.AddSystem(WorkpieceGeometry(scene_graph, NOMINAL, NORMAL))
    builder.Connect(workpiece.get_geometry_pose_output_port(),
                    scene_graph.get_source_pose_port(workpiece.source_id()))
    camera = add_camera(builder, scene_graph, config)
    if z_trajectory is None:
        builder.ExportInput(workpiece.get_environment_state_input_port(), "environment_state")
    else:
        source = builder.AddSystem(TrajectorySource(z_trajectory))
        builder.Connect(source.get_output_port(), workpiece.get_environment_state_input_port())
    return builder, camera


def test_rendered_frame_is_tracked_with_the_rendering_intrinsics():
    config = CameraConfig(noise_sigma=0.0)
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


def test_system_in_a_diagram_tracks_the_frame_of_the_previous_capture():
    """Box moving at 0.25 m/s: the value held at t_k is the box at t_k - 0.04."""
    config = CameraConfig(noise_sigma=8.0, seed=2)
    speed = -0.25
    times = [0.0, 1.0]
    z = np.array([[0.012, 0.012 + speed], [speed, speed]])
    builder, camera = _scene(config, PiecewisePolynomial.FirstOrderHold(times, z))
    offset = np.array([0.004, -0.003, 0.005])
    positions = np.column_stack([NOMINAL + NORMAL * z1 + offset for z1 in z[0]])
    prediction = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.FirstOrderHold(times, positions)))
    tracker_system = builder.AddSystem(EdgeTrackerSystem(make_tracker(config), period=0.04,
                                                         offset=0.002))
    builder.Connect(camera.get_color_image_output_port(),
                    tracker_system.get_color_image_input_port())
    builder.Connect(prediction.get_output_port(),
                    tracker_system.get_predicted_position_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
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
