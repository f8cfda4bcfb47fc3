"""Vision: a model-based edge tracker for the workpiece box, and its LeafSystem.

Image noise (``GaussianImageNoise``, ``ImageNoise``) is in ``systems.image_noise``
and the drawing of a tracking result (``draw_tracking``) in
``systems.tracking_drawing``; both are importable from this module as well.

The tracker follows Drummond and Cipolla (BMVC 1999), the method the paper
cites for its vision-based observer (Section IV-A, Fig. 2, Eq. (54)):

1. At the predicted box position, find the faces that face the camera and the
   edges they bound (for one convex box, back-face culling is exact
   visibility): silhouette edges (one visible face) and interior edges (two).
2. Sample points along each visible edge (away from its corners and from the
   image border) and search a short 1D intensity profile along the projected
   edge normal for the strongest intensity step, located to sub-pixel
   precision by a parabola through the gradient peak.
3. Each sample gives one normal distance d_i = n_i^T (u_found - u_model).
   Linearised in the box translation p, d_i = n_i^T (du/dp) dp. The
   translation is estimated by iteratively reweighted least squares with
   Tukey's biweight, so texture edges, clutter and occluders that the search
   latches onto do not pull the estimate.
4. Steps 1-3 run coarse-to-fine over an image pyramid (``scales`` levels,
   factor 2), re-predicting the edges at the current estimate on each level.
5. The measurement covariance is Eq. (54), (J^T W J)^{-1} sigma^2, with J the
   stacked rows n_i^T du/dp, W the final robust weights, and sigma the pixel
   noise of the normal distances (estimated from the weighted residuals, or
   given).

Coordinates: images have pixel centres at integer coordinates (u right, v
down); the camera frame follows Drake (+z forward, +x right, +y down).
"""

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from systems.image_noise import GaussianImageNoise, ImageNoise
from systems.tracking_drawing import draw_tracking

__all__ = ["BoxEdgeTracker", "EdgeTrackerSystem", "GaussianImageNoise", "ImageNoise",
           "TrackResult", "draw_tracking"]

# Corner k of the unit box has coordinate signs 2 * bit - 1 of k's bits 0..2.
_CORNER_SIGNS = np.array([[2 * ((k >> a) & 1) - 1 for a in range(3)]
                          for k in range(8)], dtype=float)


def _box_edges():
    """The 12 edges as (corner_i, corner_j, face_a, face_b); face 2*axis+(sign>0)."""
    edges = []
    for i in range(8):
        for axis in range(3):
            j = i | (1 << axis)
            if j == i:
                continue
            faces = [2 * other + ((i >> other) & 1) for other in range(3) if other != axis]
            edges.append((i, j, faces[0], faces[1]))
    return np.array(edges, dtype=int)


_EDGES = _box_edges()
# Axis and sign of face f: axis f // 2, sign +1 if f odd.
_FACE_AXIS = np.arange(6) // 2
_FACE_SIGN = np.where(np.arange(6) % 2 == 1, 1.0, -1.0)


@dataclass
class TrackResult:
    """The outcome of one ``BoxEdgeTracker.track`` call.

    ``position`` is the estimated world position of the box centre (the
    prediction when the tracker failed early), ``covariance`` its 3x3
    covariance (m^2, Eq. (54)), ``valid`` whether it is a usable measurement
    (``reason`` says why not), ``num_edges`` the number of edge points that
    support the final estimate (nonzero robust weight on the finest scale).
    ``sigma`` is the pixel noise used in Eq. (54) (pixels), ``inlier_fraction``
    the share of searched edge points that support the estimate. ``points``,
    ``found`` and ``weights`` are the finest-scale edge samples (model point,
    measured edge point, both Nx2 full-resolution pixels; robust weight),
    for drawing.
    """

    position: np.ndarray
    covariance: np.ndarray
    valid: bool
    num_edges: int
    reason: str = ""
    sigma: float = float("nan")
    inlier_fraction: float = 0.0
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    found: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    weights: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _solve_3x3(normal_matrix):
    """x (a 3-tuple) with H x = g for the 4x4 [[H, g], [g^T, .]] (Cholesky of
    the 3x3 H in Python floats: cheaper than a LAPACK call for one tiny
    system); None if H is not positive definite."""
    (a, b, c, g0), (_, e, f, g1), (_, _, i, g2), _ = normal_matrix.tolist()
    if a <= 0.0:
        return None
    l00 = a ** 0.5
    l10 = b / l00
    l20 = c / l00
    d11 = e - l10 * l10
    if d11 <= 1e-12 * a:
        return None
    l11 = d11 ** 0.5
    l21 = (f - l20 * l10) / l11
    d22 = i - l20 * l20 - l21 * l21
    if d22 <= 1e-12 * a:
        return None
    l22 = d22 ** 0.5
    y0 = g0 / l00
    y1 = (g1 - l10 * y0) / l11
    y2 = (g2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return (x0, x1, x2)


def _profile_operators(half_width, line_offsets):
    """Matrices that turn a sample into its profile and gradient.

    ``pattern`` (6 x 2m, m = lines x steps): [u, v, t_u, t_v, n_u, n_v] @
    pattern = [x | y] coordinates of the profile points, at unit steps
    -L-1..L+1 along the normal n on each line offset along the tangent t.
    ``difference`` (m x 2L+1): profile values @ difference = the central
    difference, at steps -L..L, of the mean of the lines.
    """
    steps = np.arange(-half_width - 1, half_width + 2, dtype=float)
    lines = line_offsets.size
    m = lines * steps.size
    pattern = np.zeros((6, 2 * m))
    for axis in range(2):
        block = slice(axis * m, (axis + 1) * m)
        pattern[axis, block] = 1.0
        pattern[2 + axis, block] = np.repeat(line_offsets, steps.size)
        pattern[4 + axis, block] = np.tile(steps, lines)
    difference = np.zeros((steps.size, steps.size - 2))
    difference[2:, :] += np.eye(steps.size - 2)
    difference[:-2, :] -= np.eye(steps.size - 2)
    difference = np.tile(difference, (lines, 1)) / lines
    return half_width, pattern.astype(np.float32), difference.astype(np.float32), m


def _tukey_weights(residuals, threshold):
    """Tukey's biweight (1 - (r/c)^2)^2 for |r| < c, else 0."""
    u = residuals * (1.0 / threshold)
    u *= u
    np.subtract(1.0, u, out=u)
    np.maximum(u, 0.0, out=u)
    u *= u
    return u


class BoxEdgeTracker:
    """Tracks the translation of a box of known size and orientation by its edges.

    Args:
        width, height: image size (pixels).
        fx, fy, cx, cy: pinhole intrinsics (pixels; pixel centres at integers).
        X_WC: 4x4 pose of the camera in the world (Drake camera convention).
        box_size: side of the cube (m), or three sides (x, y, z in the box frame).
        R_WB: 3x3 orientation of the box in the world (default identity).
        scales: number of pyramid levels, coarse to fine (factor 2 each).
        search_half_width: profile half-length along the edge normal, in
            pixels of each level; one integer, or one per level (finest
            first).
        sample_spacing: spacing of the edge samples along an edge, in pixels
            of each level.
        max_samples_per_edge: cap on samples per edge and level.
        max_samples: cap on samples per level (the spacing grows to meet it,
            which bounds the cost when the box is close).
        corner_margin: fraction of each edge's length left out at each end
            (near corners the profile crosses the other edges).
        border_margin: extra margin (pixels) between a profile and the
            image border; samples closer to the border are dropped.
        crop_margin: the image is processed only inside the box's predicted
            bounding box grown by this many pixels (None: the whole image).
        profile_lines: number of parallel profiles (1 px apart along the
            edge) averaged per sample, to reduce noise; one integer, or one
            per level (finest first). Default: 3 on the finest level, 1 on
            the coarser ones, which the pyramid has already smoothed.
        min_gradient: smallest intensity step accepted as an edge (grey
            levels per pixel of the level).
        iterations: IRLS iterations per round on the finest level.
        coarse_iterations: IRLS iterations per round on coarser levels.
        final_rounds: search-and-solve rounds on the finest level.
        tukey_c: Tukey's constant in units of the robust residual scale.
        min_scale: floor of the robust residual scale (full-resolution px).
        pixel_sigma: noise of a normal distance (pixels) for Eq. (54); None
            estimates it from the weighted residuals of each frame.
        covariance_scale: factor applied to the covariance of Eq. (54), to
            account for errors correlated between neighbouring samples.
        position_std_floor: standard deviation (m) of an isotropic error
            added to Eq. (54) for what pixel noise does not explain (the
            systematic error of edge locations in rendered images, a few
            hundredths of a millimetre; with 0.01 mm the mean NEES in
            benchmarks/vision_benchmark.py is close to 3).
        min_edges: fewest supporting edge points for a valid measurement.
        min_model_edges: fewest box edges with at least 3 supporting points.
        min_inlier_fraction: smallest share of supporting points among the
            searched ones.
        max_sigma: largest acceptable residual scale (px).
        max_correction: largest accepted distance (m) between the prediction
            and the estimate.
        max_std: largest accepted total standard deviation (m), the square
            root of the covariance's trace.
    """

    def __init__(self, width, height, fx, fy, cx, cy, X_WC, box_size=0.4, R_WB=None,
                 scales=3, search_half_width=4, sample_spacing=4.0,
                 max_samples_per_edge=60, max_samples=250, corner_margin=0.08, border_margin=2,
                 crop_margin=64,
                 profile_lines=None, min_gradient=4.0, iterations=4, coarse_iterations=2,
                 final_rounds=1,
                 tukey_c=4.685, min_scale=0.1, pixel_sigma=None, covariance_scale=1.0,
                 position_std_floor=1e-5,
                 min_edges=30, min_model_edges=3, min_inlier_fraction=0.35,
                 max_sigma=2.0, max_correction=0.06, max_std=0.01):
        if int(width) != width or width < 16:
            raise ValueError("width must be an integer >= 16")
        if int(height) != height or height < 16:
            raise ValueError("height must be an integer >= 16")
        for name, value in (("fx", fx), ("fy", fy)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive")
        for name, value in (("cx", cx), ("cy", cy)):
            if not np.isfinite(value):
                raise ValueError(f"{name} must be finite")
        X_WC = np.asarray(X_WC, dtype=float)
        if X_WC.shape != (4, 4) or not np.allclose(X_WC[3], [0, 0, 0, 1]):
            raise ValueError("X_WC must be a 4x4 homogeneous transform")
        R_WC = X_WC[:3, :3]
        if not np.allclose(R_WC.T @ R_WC, np.eye(3), atol=1e-6) or np.linalg.det(R_WC) < 0:
            raise ValueError("X_WC must have a rotation matrix block")
        size = np.broadcast_to(np.asarray(box_size, dtype=float), (3,)).copy()
        if not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise ValueError("box_size must be positive")
        R_WB = np.eye(3) if R_WB is None else np.asarray(R_WB, dtype=float)
        if (R_WB.shape != (3, 3) or not np.allclose(R_WB.T @ R_WB, np.eye(3), atol=1e-6)
                or np.linalg.det(R_WB) < 0):
            raise ValueError("R_WB must be a 3x3 rotation matrix")
        if int(scales) != scales or not 1 <= scales <= 5:
            raise ValueError("scales must be an integer in [1, 5]")
        widths = np.atleast_1d(np.asarray(search_half_width))
        if widths.size == 1:
            widths = np.repeat(widths, scales)
        if (widths.shape != (scales,) or np.any(widths != np.round(widths))
                or np.any(widths < 2)):
            raise ValueError("search_half_width must be an integer >= 2 or one per scale")
        if not sample_spacing >= 1.0:
            raise ValueError("sample_spacing must be >= 1")
        if int(max_samples_per_edge) != max_samples_per_edge or max_samples_per_edge < 2:
            raise ValueError("max_samples_per_edge must be an integer >= 2")
        if crop_margin is not None and not crop_margin >= 16:
            raise ValueError("crop_margin must be >= 16 pixels or None")
        if int(max_samples) != max_samples or max_samples < 10:
            raise ValueError("max_samples must be an integer >= 10")
        if not 0.0 <= corner_margin < 0.5:
            raise ValueError("corner_margin must be in [0, 0.5)")
        if profile_lines is None:
            profile_lines = [3] + [1] * (int(scales) - 1)
        lines = np.atleast_1d(np.asarray(profile_lines))
        if lines.size == 1:
            lines = np.repeat(lines, scales)
        if lines.shape != (scales,) or np.any(lines != np.round(lines)) or np.any(lines < 1):
            raise ValueError("profile_lines must be a positive integer or one per scale")
        if not min_gradient > 0:
            raise ValueError("min_gradient must be positive")
        if int(iterations) != iterations or iterations < 1:
            raise ValueError("iterations must be a positive integer")
        if int(coarse_iterations) != coarse_iterations or coarse_iterations < 1:
            raise ValueError("coarse_iterations must be a positive integer")
        if int(final_rounds) != final_rounds or final_rounds < 1:
            raise ValueError("final_rounds must be a positive integer")
        if not tukey_c > 0:
            raise ValueError("tukey_c must be positive")
        if not min_scale > 0:
            raise ValueError("min_scale must be positive")
        if pixel_sigma is not None and not pixel_sigma > 0:
            raise ValueError("pixel_sigma must be positive or None")
        if not covariance_scale > 0:
            raise ValueError("covariance_scale must be positive")
        if not position_std_floor >= 0:
            raise ValueError("position_std_floor must be >= 0")
        if int(min_edges) != min_edges or min_edges < 3:
            raise ValueError("min_edges must be an integer >= 3")
        if not 0.0 <= min_inlier_fraction <= 1.0:
            raise ValueError("min_inlier_fraction must be in [0, 1]")

        self.width, self.height = int(width), int(height)
        self.fx, self.fy, self.cx, self.cy = float(fx), float(fy), float(cx), float(cy)
        self.X_WC = X_WC.copy()
        self.R_CW = R_WC.T.copy()
        self.p_WC = X_WC[:3, 3].copy()
        self.t_CW = -self.R_CW @ self.p_WC
        self.box_size = size
        self.R_WB = R_WB.copy()
        self.scales = int(scales)
        self.search_half_widths = tuple(int(width) for width in widths)
        self.sample_spacing = float(sample_spacing)
        self.max_samples_per_edge = int(max_samples_per_edge)
        self.max_samples = int(max_samples)
        self.corner_margin = float(corner_margin)
        self.border_margin = float(border_margin)
        self.crop_margin = None if crop_margin is None else float(crop_margin)
        self.profile_lines = tuple(int(count) for count in lines)
        self.min_gradient = float(min_gradient)
        self.iterations = int(iterations)
        self.coarse_iterations = int(coarse_iterations)
        self.final_rounds = int(final_rounds)
        self.tukey_c = float(tukey_c)
        self.min_scale = float(min_scale)
        self.pixel_sigma = None if pixel_sigma is None else float(pixel_sigma)
        self.covariance_scale = float(covariance_scale)
        self.position_std_floor = float(position_std_floor)
        self.min_edges = int(min_edges)
        self.min_model_edges = int(min_model_edges)
        self.min_inlier_fraction = float(min_inlier_fraction)
        self.max_sigma = float(max_sigma)
        self.max_correction = float(max_correction)
        self.max_std = float(max_std)

        self._corners_B = 0.5 * size[None, :] * _CORNER_SIGNS
        self._half = 0.5 * size
        self._R_CB = self.R_CW @ self.R_WB
        self._corners_C_at_origin = self._corners_B @ self._R_CB.T
        self._p_BC_at_origin = self.R_WB.T @ self.p_WC
        self._layouts = {}
        self._level_layouts = {}
        self._focal = np.array([self.fx, self.fy])
        self._centre = np.array([self.cx, self.cy])
        self._perpendicular = np.array([-1.0, 1.0])
        # Offsets of the parallel profile lines along the edge (pixels).
        self._operators = [
            _profile_operators(width, np.arange(count, dtype=float) - 0.5 * (count - 1))
            for width, count in zip(self.search_half_widths, self.profile_lines)]

    # ----------------------------------------------------------------- model
    def project(self, points_W):
        """Full-resolution pixel coordinates (Nx2) and depths (N) of world points."""
        points_C = np.asarray(points_W, dtype=float) @ self.R_CW.T + self.t_CW
        z = points_C[:, 2]
        safe_z = np.where(z > 1e-9, z, np.nan)
        u = self.fx * points_C[:, 0] / safe_z + self.cx
        v = self.fy * points_C[:, 1] / safe_z + self.cy
        return np.column_stack([u, v]), z

    def visible_edges(self, position):
        """Indices (into the 12 box edges) of the edges visible at ``position``,
        and for each whether it is a silhouette edge (one adjacent face
        visible) rather than an interior one (two)."""
        p_BC = self._p_BC_at_origin - self.R_WB.T @ np.asarray(position, dtype=float)
        face_visible = _FACE_SIGN * p_BC[_FACE_AXIS] > self._half[_FACE_AXIS]
        a = face_visible[_EDGES[:, 2]]
        b = face_visible[_EDGES[:, 3]]
        visible = np.flatnonzero(a | b)
        return visible, (a ^ b)[visible]

    def edge_segments(self, position):
        """Projected endpoints (Kx2x2, full-resolution pixels) of the visible
        edges at ``position`` (for drawing)."""
        edges, _ = self.visible_edges(position)
        corners_W = np.asarray(position, dtype=float) + self._corners_B @ self.R_WB.T
        uv, z = self.project(corners_W)
        segments = np.stack([uv[_EDGES[edges, 0]], uv[_EDGES[edges, 1]]], axis=1)
        in_front = (z[_EDGES[edges, 0]] > 0) & (z[_EDGES[edges, 1]] > 0)
        return segments[in_front]

    def _sample_layout(self, edges, counts):
        """Box-frame sample points, the camera-frame direction of their edge
        and their box-edge index, evenly spread over the part of each edge
        away from its corners; cached, since layouts repeat between frames."""
        key = (edges.tobytes(), counts.tobytes())
        layout = self._layouts.get(key)
        if layout is None:
            owner = np.repeat(np.arange(edges.size), counts)
            first = np.cumsum(counts) - counts
            rank = np.arange(owner.size) - first[owner]
            t = self.corner_margin + (1.0 - 2.0 * self.corner_margin) * (
                (rank + 0.5) / counts[owner])
            start = self._corners_B[_EDGES[edges, 0]]
            end = self._corners_B[_EDGES[edges, 1]]
            direction = (end - start) / np.linalg.norm(end - start, axis=1)[:, None]
            points_B = start[owner] + (end - start)[owner] * t[:, None]
            layout = (points_B, direction[owner] @ self._R_CB.T, edges[owner])
            if len(self._layouts) > 512:
                self._layouts.clear()
            self._layouts[key] = layout
        return layout

    def _layouts_at(self, prediction):
        """Per pyramid level (finest first), the sample layout of the edges
        visible at ``prediction``, about ``sample_spacing`` level pixels
        apart (fewer if there would be more than ``max_samples``); None if
        no edge is visible.

        Visibility is decided at the exact prediction; the number of samples
        per edge, which only needs to be about right, is computed once per
        set of visible edges and 2 cm cell of the prediction and cached.
        """
        edges, _ = self.visible_edges(prediction)
        if edges.size == 0:
            return None
        key = (edges.tobytes(),) + tuple(int(round(x * 50.0)) for x in prediction.tolist())
        layouts = self._level_layouts.get(key)
        if layouts is None:
            layouts = self._compute_layouts(edges, np.array(key[1:], dtype=float) / 50.0)
            if len(self._level_layouts) > 4096:
                self._level_layouts.clear()
            self._level_layouts[key] = layouts
        return layouts

    def _compute_layouts(self, edges, position):
        corners_C = self._corners_C_at_origin + (self.R_CW @ position + self.t_CW)
        if corners_C[:, 2].min() <= 1e-3:
            return None
        uv = corners_C[:, :2] / corners_C[:, 2:3] * self._focal + self._centre
        segment = uv[_EDGES[edges, 1]] - uv[_EDGES[edges, 0]]
        length = np.sqrt(np.einsum("ij,ij->i", segment, segment))
        layouts = []
        for level in range(self.scales):
            level_length = length * 0.5 ** level
            keep = level_length > 4.0
            if not keep.any():
                layouts.append(None)
                continue
            usable = level_length[keep] * (1.0 - 2.0 * self.corner_margin)
            spacing = max(self.sample_spacing, usable.sum() / self.max_samples)
            counts = np.minimum(np.maximum((usable / spacing).astype(int) + 1, 2),
                                self.max_samples_per_edge)
            layouts.append(self._sample_layout(edges[keep], counts))
        return layouts

    def _samples(self, position, layout):
        """The samples of ``layout`` with the box at ``position``:
        full-resolution pixels (Nx2), Jacobian rows n^T du/dp (Nx3, pixels per
        metre), unit image tangents and normals of their edges (Nx2)."""
        points_B, direction_C, _ = layout
        points_C = points_B @ self._R_CB.T + (self.R_CW @ position + self.t_CW)
        inv_z = 1.0 / points_C[:, 2:3]
        xy = points_C[:, :2] * inv_z
        uv = xy * self._focal + self._centre
        # Image direction of the projected edge through each sample.
        tangent = (direction_C[:, :2] - xy * direction_C[:, 2:3]) * self._focal
        tangent /= np.sqrt(np.einsum("ij,ij->i", tangent, tangent))[:, None]
        normal = tangent[:, ::-1] * self._perpendicular
        # n^T d(u, v)/d(point_C) = [n_u fx, n_v fy, -n.(uv - c)] / z, rotated to world.
        rows_C = np.empty((uv.shape[0], 3))
        rows_C[:, :2] = normal * self._focal * inv_z
        rows_C[:, 2] = -np.einsum("ij,ij->i", normal, uv - self._centre) * inv_z[:, 0]
        return uv, rows_C @ self.R_CW, tangent, normal

    # ----------------------------------------------------------- measurement
    def _search(self, image, uv_level, tangent, normal, level):
        """Signed sub-pixel distance (pixels of the level) along ``normal``
        from each sample to the strongest intensity step in the profile, and
        whether a step reaching ``min_gradient`` was found.

        The profile is the mean of ``profile_lines`` parallel lines, each
        sampled bilinearly at unit steps; the gradient is the central
        difference, and its peak is refined by a parabola through the peak
        and its two neighbours.
        """
        w = image.shape[1]
        # Profile point coordinates, (N, lines * steps), as one product each:
        # [u, t_u, n_u] @ [1; line offset; step].
        # float32 is ample for pixel coordinates below 10^4 (error < 1e-3 px).
        half_width, pattern, difference, m = self._operators[level]
        points = np.hstack([uv_level, tangent, normal]).astype(np.float32) @ pattern
        # Coordinates are >= 0 inside the margins, so truncation is floor.
        corner = points.astype(np.int32)
        fraction = points - corner
        ax = fraction[:, :m]
        ay = fraction[:, m:]
        index = corner[:, m:] * w + corner[:, :m]
        flat = image.reshape(-1)
        v00 = np.take(flat, index).astype(np.float32)
        v01 = np.take(flat, index + 1).astype(np.float32)
        v10 = np.take(flat, index + w).astype(np.float32)
        v11 = np.take(flat, index + (w + 1)).astype(np.float32)
        top = v00 + ax * (v01 - v00)
        bottom = v10 + ax * (v11 - v10)
        # Mean over the lines and central difference along the profile, as
        # one product: gradient[:, k] = profile[k + 1] - profile[k - 1].
        gradient = np.abs((top + ay * (bottom - top)) @ difference)
        # gradient[:, k] is at step k - L. The strongest step must lie inside
        # the window (not at its ends, where the true peak may be outside).
        size = gradient.shape[1]
        best = np.argmax(gradient, axis=1)
        flat_best = best + np.arange(0, gradient.size, size)
        flat_gradient = gradient.reshape(-1)
        found = (best > 0) & (best < size - 1)
        flat_best[~found] = 1
        b = flat_gradient[flat_best]
        found &= b > 2.0 * self.min_gradient
        a = flat_gradient[flat_best - 1]
        c = flat_gradient[flat_best + 1]
        # Vertex of the parabola through the peak and its neighbours.
        curvature = np.minimum(a - 2.0 * b + c, -1e-6)
        offset = np.clip(0.5 * (a - c) / curvature, -0.5, 0.5)
        return (best - half_width) + offset, found

    def _solve(self, J, d, level):
        """Tukey IRLS for dp in d = J dp; returns dp, weights, residuals, scale.

        The residual scale is re-estimated on every iteration as 1.4826 times
        the median absolute residual (floored at ``min_scale``, doubled per
        pyramid level), so the first iterations, whose residuals still hold
        the prediction error, weight nearly everything and later ones reject
        outliers.
        """
        floor = self.min_scale * 2.0 ** level
        tolerance = 1e-6 * 2.0 ** level
        iterations = self.iterations if level == 0 else self.coarse_iterations
        middle = d.size // 2
        # [J | d]: one product gives the normal equations J^T W J and J^T W d.
        augmented = np.empty((d.size, 4))
        augmented[:, :3] = J
        augmented[:, 3] = d
        dp = (0.0, 0.0, 0.0)
        residual = d
        scale = floor
        for _ in range(iterations):
            magnitude = np.abs(residual)
            scale = max(1.4826 * float(np.partition(magnitude, middle)[middle]), floor)
            weights = _tukey_weights(magnitude, self.tukey_c * scale)
            new_dp = _solve_3x3((augmented * weights[:, None]).T @ augmented)
            if new_dp is None:
                break
            residual = d - J @ new_dp
            step = max(abs(new_dp[0] - dp[0]), abs(new_dp[1] - dp[1]), abs(new_dp[2] - dp[2]))
            dp = new_dp
            if step < tolerance:
                break
        weights = _tukey_weights(np.abs(residual), self.tukey_c * scale)
        return np.array(dp), weights, residual, scale

    def _pyramid(self, image, prediction):
        """Grey-level pyramid (finest first) of the part of ``image`` around
        the box at ``prediction``, and the full-resolution pixel coordinates
        of that part's origin.

        The crop is the box's projected bounding box grown by
        ``crop_margin`` pixels, its origin a multiple of 2^(scales-1) so that
        level l maps to full resolution by x_0 = origin + 2^l x_l (cv2.pyrDown
        centres pixel i of a level on pixel 2i of the one below)."""
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[2] not in (3, 4) or image.dtype != np.uint8:
            raise ValueError("image must be an HxWx3 or HxWx4 uint8 array")
        if image.shape[0] != self.height or image.shape[1] != self.width:
            raise ValueError(
                f"image is {image.shape[1]}x{image.shape[0]}, tracker expects "
                f"{self.width}x{self.height}")
        x0, y0, x1, y1 = 0, 0, self.width, self.height
        if self.crop_margin is not None:
            corners_C = self._corners_C_at_origin + (self.R_CW @ prediction + self.t_CW)
            if corners_C[:, 2].min() > 1e-3:
                uv = corners_C[:, :2] / corners_C[:, 2:3] * self._focal + self._centre
                (u_low, v_low), (u_high, v_high) = uv.min(axis=0).tolist(), uv.max(axis=0).tolist()
                align = 2 ** (self.scales - 1)
                margin = self.crop_margin
                x0 = min(max(int(math.floor((u_low - margin) / align)) * align, 0),
                         self.width - align)
                y0 = min(max(int(math.floor((v_low - margin) / align)) * align, 0),
                         self.height - align)
                x1 = max(min(int(math.ceil((u_high + margin) / align)) * align, self.width),
                         x0 + align)
                y1 = max(min(int(math.ceil((v_high + margin) / align)) * align, self.height),
                         y0 + align)
        code = cv2.COLOR_RGBA2GRAY if image.shape[2] == 4 else cv2.COLOR_RGB2GRAY
        # cvtColor reads the strided view directly (no copy).
        levels = [cv2.cvtColor(image[y0:y1, x0:x1], code)]
        for _ in range(1, self.scales):
            levels.append(cv2.pyrDown(levels[-1]))
        return levels, np.array([x0, y0], dtype=float)

    def _invalid(self, position, reason, num_edges=0, **extra):
        return TrackResult(position=np.array(position, dtype=float),
                           covariance=np.eye(3), valid=False, num_edges=int(num_edges),
                           reason=reason, **extra)

    def track(self, image, predicted_position):
        """Estimates the box centre (world, m) in ``image`` (HxWx3 or HxWx4
        uint8 RGB(A)) starting from ``predicted_position``; see TrackResult."""
        prediction = np.asarray(predicted_position, dtype=float).reshape(-1)
        if prediction.shape != (3,) or not np.all(np.isfinite(prediction)):
            raise ValueError("predicted_position must be a finite 3-vector")
        if (self.R_CW @ prediction + self.t_CW)[2] <= 0.5 * np.min(self.box_size):
            self._pyramid(image, prediction)  # validates the image
            return self._invalid(prediction, "box not in front of the camera")
        pyramid, origin = self._pyramid(image, prediction)

        layouts = self._layouts_at(prediction)
        if layouts is None:
            return self._invalid(prediction, "no visible box edge")
        position = prediction.copy()
        rounds = list(range(self.scales - 1, 0, -1)) + [0] * self.final_rounds
        last = None
        for level in rounds:
            layout = layouts[level]
            if layout is None:
                continue
            uv, J, tangent, normal = self._samples(position, layout)
            edge_index = layout[2]
            scale = 0.5 ** level
            uv_level = (uv - origin) * scale
            h, w = pyramid[level].shape
            margin = (self.search_half_widths[level] + 2 + self.border_margin
                      + 0.5 * (self.profile_lines[level] - 1))
            low = uv_level.min(axis=0)
            high = uv_level.max(axis=0)
            if (low[0] < margin or low[1] < margin or high[0] > w - 1 - margin
                    or high[1] > h - 1 - margin):
                inside = ((uv_level >= margin) & (uv_level <= (w - 1 - margin, h - 1 - margin))
                          ).all(axis=1)
                count = int(np.count_nonzero(inside))
                if count < self.min_edges:
                    if level > 0:
                        continue  # too coarse to help; try the next level
                    return self._invalid(
                        position, f"too few edge points inside the image "
                        f"({count} < {self.min_edges})")
                uv, J, tangent, normal, edge_index, uv_level = (
                    uv[inside], J[inside], tangent[inside], normal[inside],
                    edge_index[inside], uv_level[inside])
            distance, found = self._search(pyramid[level], uv_level, tangent, normal, level)
            count = int(np.count_nonzero(found))
            if count < self.min_edges:
                if level > 0:
                    continue
                return self._invalid(
                    position, f"too few image edges found ({count} < {self.min_edges})")
            if count < found.size:
                J, distance = J[found], distance[found]
            d = distance * (1.0 / scale)
            dp, weights, residual, robust_scale = self._solve(J, d, level)
            position = position + dp
            last = (J, d, weights, residual, robust_scale, uv, normal, edge_index, found)
        if last is None:
            return self._invalid(prediction, "box edges too short in the image")

        J, d, weights, residual, robust_scale, uv, normal, edge_index, found = last
        searched = found.size
        if np.count_nonzero(found) < searched:
            uv, normal, edge_index = uv[found], normal[found], edge_index[found]
        found_uv = uv + normal * d[:, None]
        support = weights > 0.0
        num_edges = int(np.count_nonzero(support))
        weight_sum = float(np.sum(weights))
        if self.pixel_sigma is None:
            sigma = float(np.sqrt(np.sum(weights * residual ** 2) / max(weight_sum - 3.0, 1.0)))
            sigma = max(sigma, 1e-3)
        else:
            sigma = self.pixel_sigma
        H = (J * weights[:, None]).T @ J
        inlier_fraction = num_edges / max(searched, 1)
        drawing = dict(sigma=sigma, inlier_fraction=inlier_fraction, points=uv,
                       found=found_uv, weights=weights)
        if num_edges < self.min_edges:
            return self._invalid(position, f"too few supporting edge points "
                                 f"({num_edges} < {self.min_edges})", num_edges, **drawing)
        model_edges = np.count_nonzero(np.bincount(edge_index[support], minlength=12) >= 3)
        if model_edges < self.min_model_edges:
            return self._invalid(position, f"too few box edges supported "
                                 f"({model_edges} < {self.min_model_edges})", num_edges, **drawing)
        if inlier_fraction < self.min_inlier_fraction:
            return self._invalid(position, f"inlier fraction {inlier_fraction:.2f} below "
                                 f"{self.min_inlier_fraction:.2f}", num_edges, **drawing)
        if robust_scale > self.max_sigma:
            return self._invalid(position, f"residual scale {robust_scale:.2f} px above "
                                 f"{self.max_sigma:.2f} px", num_edges, **drawing)
        correction = float(np.linalg.norm(position - prediction))
        if correction > self.max_correction:
            return self._invalid(position, f"estimate {correction:.3f} m from the "
                                 f"prediction (limit {self.max_correction:.3f} m)",
                                 num_edges, **drawing)
        try:
            covariance = (self.covariance_scale * sigma ** 2 * np.linalg.inv(H)
                          + self.position_std_floor ** 2 * np.eye(3))
        except np.linalg.LinAlgError:
            return self._invalid(position, "singular normal equations", num_edges, **drawing)
        # sqrt(trace) bounds the largest standard deviation from above.
        total_std = float(np.sqrt(max(np.trace(covariance), 0.0)))
        if total_std > self.max_std:
            return self._invalid(position, f"standard deviation {total_std:.4f} m above "
                                 f"{self.max_std:.4f} m", num_edges, **drawing)
        return TrackResult(position=position, covariance=0.5 * (covariance + covariance.T),
                           valid=True, num_edges=num_edges, reason="", **drawing)


class EdgeTrackerSystem(LeafSystem):
    """Runs a BoxEdgeTracker on the camera frame once per capture and holds the result.

    Timing contract: a periodic discrete update at ``offset + k * period``
    reads the ``color_image`` input and the ``predicted_position`` input,
    tracks, and stores the result; the outputs show the stored result until
    the next update. With a camera that captures at ``k * period`` and holds
    the frame until the next capture, and ``0 < offset < period``, the frame
    tracked at t_{k-1} + offset is the one captured at t_{k-1}, and a consumer
    that samples the outputs at t_k = k * period (before or at the same
    instant as the next update) reads the tracking of the frame captured at
    t_{k-1}: a measurement of the box position at t_k - period. Before the
    first update the outputs say "invalid".
    Connect ``predicted_position`` to the best available estimate of the box
    centre at the capture time. With the paper's observer that is its
    ``capture_position_prediction`` for a tracker in the last observer step
    of the period (``offset`` 0.038 s with 4 ms steps: the paper scenario,
    which leaves the background camera the time to render), or its
    ``workpiece_position`` for one in the first step (e.g. 0.002 s: the
    prediction for the end of the step that starts at the capture); see
    ``diagrams.contact_transition.tracking_prior``.

    The covariance is Eq. (54) (m^2, row-major 3x3). On an invalid frame the
    stored position is the tracker's last iterate (or the prediction) and the
    covariance is the identity; consumers must check ``measurement_valid``.

    .. pydrake_system::

        name: EdgeTrackerSystem
        input_ports:
        - color_image
        - predicted_position
        output_ports:
        - position_measurement
        - measurement_covariance
        - measurement_valid
        - num_edges
    """

    def __init__(self, tracker, period=0.04, offset=0.002):
        super().__init__()
        if not isinstance(tracker, BoxEdgeTracker):
            raise ValueError("tracker must be a BoxEdgeTracker")
        if not (np.isfinite(period) and period > 0.0):
            raise ValueError("period must be positive")
        if not (np.isfinite(offset) and offset >= 0.0):
            raise ValueError("offset must be >= 0")
        self._tracker = tracker
        self._image_port = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U()))
        self._prediction_port = self.DeclareVectorInputPort("predicted_position", 3)
        # State: position (3), covariance (9), valid (1), num_edges (1).
        initial = np.concatenate([np.zeros(3), np.eye(3).reshape(-1), [0.0, 0.0]])
        self._state_index = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
        state = {self.xd_ticket()}
        self._position_port = self.DeclareVectorOutputPort(
            "position_measurement", 3,
            lambda context, out: out.SetFromVector(self._state(context)[0:3]),
            prerequisites_of_calc=state)
        self._covariance_port = self.DeclareVectorOutputPort(
            "measurement_covariance", 9,
            lambda context, out: out.SetFromVector(self._state(context)[3:12]),
            prerequisites_of_calc=state)
        self._valid_port = self.DeclareVectorOutputPort(
            "measurement_valid", 1,
            lambda context, out: out.SetFromVector(self._state(context)[12:13]),
            prerequisites_of_calc=state)
        self._num_edges_port = self.DeclareVectorOutputPort(
            "num_edges", 1,
            lambda context, out: out.SetFromVector(self._state(context)[13:14]),
            prerequisites_of_calc=state)

    def tracker(self):
        return self._tracker

    def _state(self, context):
        return context.get_discrete_state(self._state_index).get_value()

    def _update(self, context, discrete_state):
        image = self._image_port.Eval(context)
        prediction = self._prediction_port.Eval(context)
        if image.width() != self._tracker.width or image.height() != self._tracker.height:
            result = TrackResult(position=np.array(prediction), covariance=np.eye(3),
                                 valid=False, num_edges=0, reason="no frame")
        else:
            result = self._tracker.track(image.data, prediction)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(np.concatenate([
            result.position, np.asarray(result.covariance).reshape(-1),
            [1.0 if result.valid else 0.0, float(result.num_edges)]]))

    def get_color_image_input_port(self):
        return self._image_port

    def get_predicted_position_input_port(self):
        return self._prediction_port

    def get_position_measurement_output_port(self):
        return self._position_port

    def get_measurement_covariance_output_port(self):
        return self._covariance_port

    def get_measurement_valid_output_port(self):
        return self._valid_port

    def get_num_edges_output_port(self):
        return self._num_edges_port
