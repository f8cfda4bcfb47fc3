"""Tests of BoxEdgeTracker on synthetic images, draw_tracking and EdgeTrackerSystem.

The synthetic images are drawn with OpenCV from the tracker's own camera model
(supersampled 8x, then area-averaged, so edges are anti-aliased and sit where
the pinhole model puts them): three shaded faces with texture blobs and
strokes inside them, a background with a gradient, and Gaussian pixel noise.
"""

import numpy as np
import pytest
import cv2
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from active_damping.systems.sensing.vision.tracker_system import (
    BoxEdgeTracker,
    EdgeTrackerSystem,
    TrackResult,
    draw_tracking,
)

WIDTH, HEIGHT = 640, 480
FOCAL = 579.4
BOX_CENTRE = np.array([1.0, 0.0, 0.2])
NORMAL = np.array([0.0, 0.0, -1.0])
SUPERSAMPLE = 8


def look_at(position, target):
    z = np.asarray(target, float) - position
    z /= np.linalg.norm(z)
    y = -(np.array([0.0, 0.0, 1.0]) - z[2] * z)
    y /= np.linalg.norm(y)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    X[:3, 3] = position
    return X


def camera_pose(distance=1.5, azimuth=np.deg2rad(-60), elevation=np.deg2rad(35)):
    direction = np.array([np.cos(elevation) * np.cos(azimuth),
                          np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    return look_at(BOX_CENTRE + distance * direction, BOX_CENTRE + [0.0, 0.0, 0.1])


def make_tracker(distance=1.5, **options):
    return BoxEdgeTracker(WIDTH, HEIGHT, FOCAL, FOCAL, 319.5, 239.5, camera_pose(distance),
                          **options)


# cv2.fillConvexPoly also fills the pixels its boundary passes through, which
# grows a polygon by about one pixel across (half a pixel per edge); faces are
# shrunk by this much first (measured: noise-free drawings then track to
# < 0.1 mm at 1-2 m, against up to 1.5 mm without).
FILL_GROWTH = 1.0


def _to_supersampled(uv):
    return SUPERSAMPLE * (np.asarray(uv) + 0.5) - 0.5


def _shrink(polygon, distance):
    """A convex polygon (Kx2, any orientation) with its edges moved inward."""
    centre = polygon.mean(axis=0)
    lines = []
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        direction = (b - a) / np.linalg.norm(b - a)
        normal = np.array([-direction[1], direction[0]])
        if normal @ (centre - a) < 0:
            normal = -normal
        lines.append((normal, normal @ a + distance))
    vertices = []
    for (n0, c0), (n1, c1) in zip(lines[-1:] + lines[:-1], lines):
        vertices.append(np.linalg.solve(np.array([n0, n1]), [c0, c1]))
    return np.array(vertices)


def _fixed_point(points):
    return np.round(np.asarray(points) * 16.0).astype(np.int32)  # 4 fractional bits


def draw_box(tracker, position, noise_sigma=6.0, seed=0, occluder=None):
    """RGB image of the box at ``position`` seen by ``tracker``'s camera."""
    rng = np.random.default_rng(seed)
    s = SUPERSAMPLE
    canvas = np.empty((HEIGHT * s, WIDTH * s), np.uint8)
    canvas[:] = np.linspace(185, 225, WIDTH * s, dtype=np.uint8)[None, :]
    half = 0.5 * tracker.box_size
    p_BC = tracker.R_WB.T @ (tracker.p_WC - position)
    shades = {0: 95, 1: 130, 2: 160}
    for axis in range(3):
        for sign in (-1.0, 1.0):
            if sign * p_BC[axis] <= half[axis]:
                continue
            u_axis, v_axis = [a for a in range(3) if a != axis]
            corners = []
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                point = np.zeros(3)
                point[axis] = sign * half[axis]
                point[u_axis] = a * half[u_axis]
                point[v_axis] = b * half[v_axis]
                corners.append(position + tracker.R_WB @ point)
            uv, _ = tracker.project(np.array(corners))
            polygon = _shrink(_to_supersampled(uv), 0.5 * FILL_GROWTH)
            cv2.fillConvexPoly(canvas, _fixed_point(polygon), shades[axis], cv2.LINE_8, 4)
            # Texture inside the face, at least 10% of the side from its border.
            for _ in range(6):
                a, b = rng.uniform(-0.8, 0.8, 2)
                point = np.zeros(3)
                point[axis] = sign * half[axis]
                point[u_axis] = a * half[u_axis]
                point[v_axis] = b * half[v_axis]
                end = point.copy()
                end[u_axis] = np.clip(a + rng.uniform(-0.3, 0.3), -0.8, 0.8) * half[u_axis]
                end[v_axis] = np.clip(b + rng.uniform(-0.3, 0.3), -0.8, 0.8) * half[v_axis]
                ends, _ = tracker.project(position + np.array([point, end]) @ tracker.R_WB.T)
                q = _fixed_point(_to_supersampled(ends))
                shade = int(np.clip(shades[axis] + rng.choice([-50, 45]), 0, 255))
                cv2.line(canvas, tuple(q[0]), tuple(q[1]), shade, 3 * s, cv2.LINE_8, 4)
    if occluder is not None:
        (u0, v0), (u1, v1) = occluder
        cv2.rectangle(canvas, (int(u0 * s), int(v0 * s)), (int(u1 * s), int(v1 * s)), 25, -1)
    grey = cv2.resize(canvas, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA).astype(float)
    grey += rng.normal(0.0, noise_sigma, grey.shape)
    grey = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    return np.dstack([grey, grey, grey])


def depth_axis(tracker):
    return tracker.X_WC[:3, 2]


def assert_accurate(tracker, result, truth, vertical=0.3e-3, depth=1.0e-3):
    assert result.valid, result.reason
    error = result.position - truth
    assert abs(NORMAL @ error) < vertical, error
    assert abs(depth_axis(tracker) @ error) < depth, error
    assert np.linalg.norm(error) < max(vertical, depth) * 2.0, error


@pytest.mark.parametrize("distance", [1.0, 1.5, 2.0])
def test_accuracy_from_exact_prediction(distance):
    tracker = make_tracker(distance)
    truth = BOX_CENTRE + NORMAL * 0.012
    result = tracker.track(draw_box(tracker, truth, seed=int(distance * 10)), truth)
    assert_accurate(tracker, result, truth)
    assert result.num_edges >= 100
    assert result.covariance.shape == (3, 3)
    np.testing.assert_allclose(result.covariance, result.covariance.T)
    assert np.all(np.linalg.eigvalsh(result.covariance) > 0.0)


@pytest.mark.parametrize("offset", [
    [0.015, 0.0, 0.0], [0.0, -0.015, 0.0], [0.0, 0.0, 0.015], [0.0, 0.0, -0.015],
    0.015 * np.array([1.0, 1.0, -1.0]) / np.sqrt(3),
    0.015 * np.array([-1.0, 1.0, 1.0]) / np.sqrt(3),
])
def test_converges_from_offset_predictions(offset):
    tracker = make_tracker(1.5)
    truth = BOX_CENTRE + NORMAL * -0.02
    image = draw_box(tracker, truth, seed=3)
    result = tracker.track(image, truth + np.asarray(offset))
    assert_accurate(tracker, result, truth)


@pytest.mark.parametrize("scales", [1, 2, 4])
def test_other_pyramid_depths(scales):
    tracker = make_tracker(1.5, scales=scales)
    truth = BOX_CENTRE + NORMAL * 0.005
    offset = [0.002, 0.0, -0.002] if scales == 1 else [0.01, -0.005, 0.0]
    result = tracker.track(draw_box(tracker, truth, seed=6), truth + np.array(offset))
    assert_accurate(tracker, result, truth)


def test_covariance_matches_scatter_over_noise():
    """Eq. (54): the reported covariance predicts the spread of estimates."""
    tracker = make_tracker(1.5)
    truth = BOX_CENTRE.copy()
    estimates, variances = [], []
    for seed in range(12):
        result = tracker.track(draw_box(tracker, truth, noise_sigma=10.0, seed=seed), truth)
        assert result.valid
        estimates.append(NORMAL @ result.position)
        variances.append(NORMAL @ result.covariance @ NORMAL)
    spread = np.std(estimates, ddof=1)
    reported = np.sqrt(np.mean(variances))
    # Texture differs between seeds too, so the spread is not pure noise;
    # the reported figure must be of the right order, not a wild guess.
    assert 0.3 * reported < spread < 3.0 * reported


def _occluded_frame(tracker, truth):
    """A tool-like dark bar from the top of the image over the far part of
    the top face; its lower border runs near the far edges, so searches there
    find it instead of the box."""
    corners = truth + np.array([[sx * 0.2, sy * 0.2, 0.2] for sx in (-1, 1) for sy in (-1, 1)])
    uv, depth = tracker.project(corners)
    far_u, far_v = uv[np.argmax(depth)]
    occluder = ((far_u - 60.0, 0.0), (far_u + 60.0, far_v + 23.0))
    return draw_box(tracker, truth, seed=5, occluder=occluder)


def test_rejects_partial_occlusion_of_the_top_face():
    truth = BOX_CENTRE.copy()
    prediction = truth + [0.004, -0.003, 0.006]
    tracker = make_tracker(1.5)
    image = _occluded_frame(tracker, truth)
    result = tracker.track(image, prediction)
    assert_accurate(tracker, result, truth)
    assert np.count_nonzero(result.weights == 0.0) >= 5
    assert result.inlier_fraction < 0.95
    # The same frame without the robust weights (Tukey's c huge: least
    # squares) is pulled off by the occluder: the test frame is a real one.
    least_squares = make_tracker(1.5, tukey_c=1e6).track(image, prediction)
    assert abs(NORMAL @ (least_squares.position - truth)) > 0.4e-3


def test_invalid_when_the_box_leaves_the_view():
    tracker = make_tracker(1.5)
    lateral = tracker.X_WC[:3, 0]  # image right
    # Half in view, half out: still tracked from the edges left in view.
    half_out = BOX_CENTRE + 0.75 * lateral
    result = tracker.track(draw_box(tracker, half_out, seed=1), half_out)
    assert result.valid, result.reason
    assert np.linalg.norm(result.position - half_out) < 1e-3
    # Out of view.
    gone = BOX_CENTRE + 1.5 * lateral
    result = tracker.track(draw_box(tracker, gone, seed=1), gone)
    assert not result.valid
    assert "too few" in result.reason
    # A frame with no box at the predicted place.
    empty = draw_box(tracker, BOX_CENTRE + [0.0, 0.0, -5.0], seed=2)
    result = tracker.track(empty, BOX_CENTRE)
    assert not result.valid
    assert "edge" in result.reason or "inlier" in result.reason or "residual" in result.reason


def test_invalid_when_the_box_is_behind_the_camera():
    tracker = make_tracker(1.5)
    behind = tracker.p_WC + (tracker.p_WC - BOX_CENTRE)
    result = tracker.track(np.zeros((HEIGHT, WIDTH, 3), np.uint8), behind)
    assert not result.valid
    assert "front of the camera" in result.reason


def test_visible_edges_three_faces():
    tracker = make_tracker(1.5)
    edges, silhouette = tracker.visible_edges(BOX_CENTRE)
    assert edges.size == 9
    assert np.count_nonzero(silhouette) == 6
    assert tracker.edge_segments(BOX_CENTRE).shape == (9, 2, 2)


def test_accepts_rgba_and_draws():
    tracker = make_tracker(1.5)
    image = draw_box(tracker, BOX_CENTRE, seed=4)
    rgba = np.dstack([image, np.full((HEIGHT, WIDTH), 255, np.uint8)])
    result = tracker.track(rgba, BOX_CENTRE)
    assert isinstance(result, TrackResult) and result.valid
    drawing = draw_tracking(rgba, tracker, result)
    assert drawing.shape == (HEIGHT, WIDTH, 3) and drawing.dtype == np.uint8
    assert np.count_nonzero(np.any(drawing != image, axis=2)) > 500


@pytest.mark.parametrize("kwargs, name", [
    (dict(width=0), "width"), (dict(fx=-1.0), "fx"), (dict(cy=np.nan), "cy"),
    (dict(X_WC=np.eye(3)), "X_WC"), (dict(box_size=-0.4), "box_size"),
    (dict(R_WB=2 * np.eye(3)), "R_WB"), (dict(scales=0), "scales"),
    (dict(search_half_width=(4, 4)), "search_half_width"),
    (dict(pixel_sigma=0.0), "pixel_sigma"), (dict(min_edges=1), "min_edges"),
])
def test_constructor_rejects_bad_input(kwargs, name):
    arguments = dict(width=WIDTH, height=HEIGHT, fx=FOCAL, fy=FOCAL, cx=319.5, cy=239.5,
                     X_WC=camera_pose())
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=name):
        BoxEdgeTracker(**arguments)


def test_track_rejects_bad_image_and_prediction():
    tracker = make_tracker()
    with pytest.raises(ValueError, match="image"):
        tracker.track(np.zeros((10, 10, 3), np.uint8), BOX_CENTRE)
    with pytest.raises(ValueError, match="predicted_position"):
        tracker.track(np.zeros((HEIGHT, WIDTH, 3), np.uint8), [1.0, np.nan, 0.0])


# ----------------------------------------------------------- EdgeTrackerSystem

class CountingTracker(BoxEdgeTracker):
    calls = 0

    def track(self, image, predicted_position):
        CountingTracker.calls += 1
        return super().track(image, predicted_position)


def _tracker_system_context(truth, prediction, period=0.04, offset=0.002):
    tracker = CountingTracker(WIDTH, HEIGHT, FOCAL, FOCAL, 319.5, 239.5, camera_pose())
    system = EdgeTrackerSystem(tracker, period=period, offset=offset)
    context = system.CreateDefaultContext()
    image = ImageRgba8U(WIDTH, HEIGHT)
    image.mutable_data[:, :, :3] = draw_box(tracker, truth, seed=9)
    image.mutable_data[:, :, 3] = 255
    system.get_color_image_input_port().FixValue(context, AbstractValue.Make(image))
    system.get_predicted_position_input_port().FixValue(context, prediction)
    return system, context


def test_edge_tracker_system_tracks_once_per_period():
    truth = BOX_CENTRE + NORMAL * 0.01
    system, context = _tracker_system_context(truth, truth + [0.005, 0.0, -0.005])
    assert system.get_measurement_valid_output_port().Eval(context)[0] == 0.0
    CountingTracker.calls = 0
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.001)
    assert CountingTracker.calls == 0
    assert system.get_measurement_valid_output_port().Eval(context)[0] == 0.0
    simulator.AdvanceTo(0.04)
    assert CountingTracker.calls == 1
    assert system.get_measurement_valid_output_port().Eval(context)[0] == 1.0
    position = system.get_position_measurement_output_port().Eval(context)
    np.testing.assert_allclose(position, truth, atol=0.5e-3)
    covariance = system.get_measurement_covariance_output_port().Eval(context).reshape(3, 3)
    np.testing.assert_allclose(covariance, covariance.T)
    assert 0.0 < covariance[2, 2] < (0.3e-3) ** 2
    assert system.get_num_edges_output_port().Eval(context)[0] >= 100
    simulator.AdvanceTo(0.121)
    assert CountingTracker.calls == 3


def test_edge_tracker_system_has_no_direct_feedthrough():
    system = EdgeTrackerSystem(make_tracker())
    for i in range(system.num_input_ports()):
        for o in range(system.num_output_ports()):
            assert not system.HasDirectFeedthrough(i, o)


def test_edge_tracker_system_reports_invalid_frames():
    truth = BOX_CENTRE
    system, context = _tracker_system_context(truth + [0.0, 0.0, -5.0], truth)
    Simulator(system, context).AdvanceTo(0.01)
    assert system.get_measurement_valid_output_port().Eval(context)[0] == 0.0


def test_edge_tracker_system_rejects_bad_arguments():
    with pytest.raises(ValueError, match="tracker"):
        EdgeTrackerSystem(object())
    with pytest.raises(ValueError, match="period"):
        EdgeTrackerSystem(make_tracker(), period=0.0)
    with pytest.raises(ValueError, match="offset"):
        EdgeTrackerSystem(make_tracker(), offset=-1.0)
