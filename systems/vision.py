"""Vision: image noise, a model-based edge tracker for the workpiece box, and its LeafSystem.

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

from dataclasses import dataclass, field

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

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


def _tukey_weights(residuals, threshold):
    u = residuals / threshold
    w = 1.0 - u * u
    return np.where(np.abs(u) < 1.0, w * w, 0.0)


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
            pixels of each level.
        sample_spacing: spacing of the edge samples along an edge, in pixels
            of each level.
        max_samples_per_edge: cap on samples per edge and level.
        corner_margin: fraction of each edge's length left out at each end
            (near corners the profile crosses the other edges).
        border_margin: extra margin (pixels) between a profile and the
            image border; samples closer to the border are dropped.
        profile_lines: number of parallel profiles (1 px apart along the
            edge) averaged per sample, to reduce noise.
        min_gradient: smallest intensity step accepted as an edge (grey
            levels per pixel of the level).
        iterations: IRLS iterations per round.
        final_rounds: search-and-solve rounds on the finest level.
        tukey_c: Tukey's constant in units of the robust residual scale.
        min_scale: floor of the robust residual scale (full-resolution px).
        pixel_sigma: noise of a normal distance (pixels) for Eq. (54); None
            estimates it from the weighted residuals of each frame.
        covariance_scale: factor applied to the covariance of Eq. (54), to
            account for errors correlated between neighbouring samples.
        min_edges: fewest supporting edge points for a valid measurement.
        min_model_edges: fewest box edges with at least 3 supporting points.
        min_inlier_fraction: smallest share of supporting points among the
            searched ones.
        max_sigma: largest acceptable residual scale (px).
        max_correction: largest accepted distance (m) between the prediction
            and the estimate.
        max_std: largest accepted standard deviation (m) along any direction.
    """

    def __init__(self, width, height, fx, fy, cx, cy, X_WC, box_size=0.4, R_WB=None,
                 scales=3, search_half_width=4, sample_spacing=4.0,
                 max_samples_per_edge=60, corner_margin=0.08, border_margin=2,
                 profile_lines=3, min_gradient=4.0, iterations=6, final_rounds=2,
                 tukey_c=4.685, min_scale=0.1, pixel_sigma=None, covariance_scale=1.0,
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
        if int(search_half_width) != search_half_width or search_half_width < 2:
            raise ValueError("search_half_width must be an integer >= 2")
        if not sample_spacing >= 1.0:
            raise ValueError("sample_spacing must be >= 1")
        if int(max_samples_per_edge) != max_samples_per_edge or max_samples_per_edge < 2:
            raise ValueError("max_samples_per_edge must be an integer >= 2")
        if not 0.0 <= corner_margin < 0.5:
            raise ValueError("corner_margin must be in [0, 0.5)")
        if int(profile_lines) != profile_lines or profile_lines < 1:
            raise ValueError("profile_lines must be a positive integer")
        if not min_gradient > 0:
            raise ValueError("min_gradient must be positive")
        if int(iterations) != iterations or iterations < 1:
            raise ValueError("iterations must be a positive integer")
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
        self.search_half_width = int(search_half_width)
        self.sample_spacing = float(sample_spacing)
        self.max_samples_per_edge = int(max_samples_per_edge)
        self.corner_margin = float(corner_margin)
        self.border_margin = float(border_margin)
        self.profile_lines = int(profile_lines)
        self.min_gradient = float(min_gradient)
        self.iterations = int(iterations)
        self.final_rounds = int(final_rounds)
        self.tukey_c = float(tukey_c)
        self.min_scale = float(min_scale)
        self.pixel_sigma = None if pixel_sigma is None else float(pixel_sigma)
        self.covariance_scale = float(covariance_scale)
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
        # Offsets of the parallel profile lines along the edge (pixels).
        self._line_offsets = (np.arange(self.profile_lines, dtype=float)
                              - 0.5 * (self.profile_lines - 1))
        # Profile positions along the normal; one extra at each end for the
        # central-difference gradient.
        L = self.search_half_width
        self._profile_steps = np.arange(-L - 1, L + 2, dtype=float)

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
        """Box-frame sample points and their owning edge (index into
        ``edges``), evenly spread over the part of each edge away from its
        corners; cached, since the layout repeats from frame to frame."""
        key = (edges.tobytes(), counts.tobytes())
        layout = self._layouts.get(key)
        if layout is None:
            owner = np.repeat(np.arange(edges.size), counts)
            first = np.cumsum(counts) - counts
            rank = np.arange(owner.size) - first[owner]
            t = self.corner_margin + (1.0 - 2.0 * self.corner_margin) * (
                (rank + 0.5) / counts[owner])
            start = self._corners_B[_EDGES[edges, 0]][owner]
            end = self._corners_B[_EDGES[edges, 1]][owner]
            layout = (start + (end - start) * t[:, None], owner)
            if len(self._layouts) > 512:
                self._layouts.clear()
            self._layouts[key] = layout
        return layout

    def _samples(self, position, level):
        """Edge samples at ``position`` for pyramid ``level``: full-resolution
        pixels (Nx2), Jacobian rows n^T du/dp (Nx3, pixels per metre), unit
        edge tangents and normals (Nx2) and box-edge indices (N); None if no
        edge is usable."""
        edges, _ = self.visible_edges(position)
        if edges.size == 0:
            return None
        c_C = self.R_CW @ position + self.t_CW
        corners_C = self._corners_C_at_origin + c_C
        z = corners_C[:, 2]
        if np.any(z <= 1e-3):
            return None
        u = self.fx * corners_C[:, 0] / z + self.cx
        v = self.fy * corners_C[:, 1] / z + self.cy
        start, end = _EDGES[edges, 0], _EDGES[edges, 1]
        du = u[end] - u[start]
        dv = v[end] - v[start]
        length = np.hypot(du, dv)
        scale = 0.5 ** level
        usable = length * scale * (1.0 - 2.0 * self.corner_margin)
        counts = np.clip((usable / self.sample_spacing).astype(int) + 1,
                         2, self.max_samples_per_edge)
        keep = length * scale > 4.0
        if not np.any(keep):
            return None
        edges, counts, du, dv, length = (
            edges[keep], counts[keep], du[keep], dv[keep], length[keep])
        points_B, owner = self._sample_layout(edges, counts)
        points_C = points_B @ self._R_CB.T + c_C
        x, y, z = points_C[:, 0], points_C[:, 1], points_C[:, 2]
        inv_z = 1.0 / z
        uv = np.empty((owner.size, 2))
        uv[:, 0] = self.fx * x * inv_z + self.cx
        uv[:, 1] = self.fy * y * inv_z + self.cy
        tangent = np.empty((edges.size, 2))
        tangent[:, 0] = du / length
        tangent[:, 1] = dv / length
        tangent = tangent[owner]
        nu, nv = -tangent[:, 1], tangent[:, 0]
        normal = np.column_stack([nu, nv])
        # n^T d(u, v)/d(point_C), then rotated to the world frame.
        row_C = np.empty((owner.size, 3))
        row_C[:, 0] = nu * self.fx * inv_z
        row_C[:, 1] = nv * self.fy * inv_z
        row_C[:, 2] = -(nu * self.fx * x + nv * self.fy * y) * inv_z * inv_z
        return uv, row_C @ self.R_CW, tangent, normal, edges[owner]

    # ----------------------------------------------------------- measurement
    def _search(self, image, uv_level, tangent, normal):
        """Signed sub-pixel distance (pixels of the level) along ``normal``
        from each sample to the strongest intensity step in the profile, NaN
        where no step reaches ``min_gradient``.

        The profile is the mean of ``profile_lines`` parallel lines, each
        sampled bilinearly at unit steps; the gradient is the central
        difference, and its peak is refined by a parabola through the peak
        and its two neighbours.
        """
        w = image.shape[1]
        lines = self._line_offsets[None, :, None]
        steps = self._profile_steps[None, None, :]
        px = (uv_level[:, 0, None, None] + lines * tangent[:, 0, None, None]
              + steps * normal[:, 0, None, None])
        py = (uv_level[:, 1, None, None] + lines * tangent[:, 1, None, None]
              + steps * normal[:, 1, None, None])
        # Coordinates are >= 0 inside the margins, so truncation is floor.
        x0 = px.astype(np.intp)
        y0 = py.astype(np.intp)
        ax = (px - x0).astype(np.float32)
        ay = (py - y0).astype(np.float32)
        index = y0 * w + x0
        flat = image.reshape(-1)
        v00 = flat[index]
        v01 = flat[index + 1]
        v10 = flat[index + w]
        v11 = flat[index + (w + 1)]
        top = v00 + ax * (v01 - v00)
        bottom = v10 + ax * (v11 - v10)
        profile = (top + ay * (bottom - top)).mean(axis=1)
        gradient = np.abs(profile[:, 2:] - profile[:, :-2])
        # gradient[:, k] is at step k - L; keep interior local maxima.
        centre = gradient[:, 1:-1]
        peak = ((centre >= gradient[:, :-2]) & (centre > gradient[:, 2:])
                & (centre > 2.0 * self.min_gradient))
        strength = np.where(peak, centre, 0.0)
        best = np.argmax(strength, axis=1)
        rows = np.arange(best.size)
        found = strength[rows, best] > 0.0
        a = gradient[rows, best]
        b = gradient[rows, best + 1]
        c = gradient[rows, best + 2]
        curvature = np.minimum(a - 2.0 * b + c, -1e-6)
        offset = np.clip(0.5 * (a - c) / curvature, -0.5, 0.5)
        distance = (best + (1 - self.search_half_width)) + offset
        return np.where(found, distance, np.nan)

    def _solve(self, J, d, level):
        """Tukey IRLS for dp in d = J dp; returns dp, weights, residuals, scale.

        The residual scale is re-estimated on every iteration as 1.4826 times
        the median absolute residual (floored at ``min_scale``, doubled per
        pyramid level), so the first iterations, whose residuals still hold
        the prediction error, weight nearly everything and later ones reject
        outliers.
        """
        floor = self.min_scale * 2.0 ** level
        middle = d.size // 2
        dp = np.zeros(3)
        residual = d
        scale = floor
        for _ in range(self.iterations):
            magnitude = np.abs(residual)
            scale = max(1.4826 * np.partition(magnitude, middle)[middle], floor)
            weights = _tukey_weights(residual, self.tukey_c * scale)
            Jw = J * weights[:, None]
            try:
                new_dp = np.linalg.solve(Jw.T @ J, Jw.T @ d)
            except np.linalg.LinAlgError:
                break
            residual = d - J @ new_dp
            step = np.max(np.abs(new_dp - dp))
            dp = new_dp
            if step < 1e-6:
                break
        weights = _tukey_weights(residual, self.tukey_c * scale)
        return dp, weights, residual, scale

    def _pyramid(self, image):
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[2] not in (3, 4) or image.dtype != np.uint8:
            raise ValueError("image must be an HxWx3 or HxWx4 uint8 array")
        if image.shape[0] != self.height or image.shape[1] != self.width:
            raise ValueError(
                f"image is {image.shape[1]}x{image.shape[0]}, tracker expects "
                f"{self.width}x{self.height}")
        code = cv2.COLOR_RGBA2GRAY if image.shape[2] == 4 else cv2.COLOR_RGB2GRAY
        levels = [cv2.cvtColor(np.ascontiguousarray(image), code)]
        for _ in range(1, self.scales):
            levels.append(cv2.pyrDown(levels[-1]))
        # float32 for the interpolation arithmetic.
        return [level.astype(np.float32) for level in levels]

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
        pyramid = self._pyramid(image)
        if (self.R_CW @ prediction + self.t_CW)[2] <= 0.5 * np.min(self.box_size):
            return self._invalid(prediction, "box not in front of the camera")

        position = prediction.copy()
        rounds = list(range(self.scales - 1, 0, -1)) + [0] * self.final_rounds
        margin = (self.search_half_width + 2 + self.border_margin
                  + 0.5 * (self.profile_lines - 1))
        last = None
        for level in rounds:
            samples = self._samples(position, level)
            if samples is None:
                return self._invalid(position, "no visible box edge in the image")
            uv, J, tangent, normal, edge_index = samples
            scale = 0.5 ** level
            uv_level = uv * scale
            h, w = pyramid[level].shape
            inside = ((uv_level[:, 0] >= margin) & (uv_level[:, 0] <= w - 1 - margin)
                      & (uv_level[:, 1] >= margin) & (uv_level[:, 1] <= h - 1 - margin))
            count = int(np.count_nonzero(inside))
            if count < self.min_edges:
                return self._invalid(
                    position, f"too few edge points inside the image "
                    f"({count} < {self.min_edges})")
            if count < inside.size:
                uv, J, tangent, normal, edge_index, uv_level = (
                    uv[inside], J[inside], tangent[inside], normal[inside],
                    edge_index[inside], uv_level[inside])
            distance = self._search(pyramid[level], uv_level, tangent, normal)
            found = np.isfinite(distance)
            count = int(np.count_nonzero(found))
            if count < self.min_edges:
                return self._invalid(
                    position, f"too few image edges found ({count} < {self.min_edges})")
            d = distance[found] / scale
            dp, weights, residual, robust_scale = self._solve(J[found], d, level)
            position = position + dp
            last = (J[found], d, weights, residual, robust_scale, uv[found],
                    normal[found], edge_index[found], found.size)

        J, d, weights, residual, robust_scale, uv, normal, edge_index, searched = last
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
            covariance = self.covariance_scale * sigma ** 2 * np.linalg.inv(H)
        except np.linalg.LinAlgError:
            return self._invalid(position, "singular normal equations", num_edges, **drawing)
        largest_std = float(np.sqrt(max(np.max(np.linalg.eigvalsh(covariance)), 0.0)))
        if largest_std > self.max_std:
            return self._invalid(position, f"standard deviation {largest_std:.4f} m above "
                                 f"{self.max_std:.4f} m", num_edges, **drawing)
        return TrackResult(position=position, covariance=0.5 * (covariance + covariance.T),
                           valid=True, num_edges=num_edges, reason="", **drawing)


def draw_tracking(image, tracker, result):
    """An RGB copy of ``image`` with the tracked box drawn on it.

    Model edges at the estimated position in cyan (yellow if the result is
    invalid), measured edge points green (supporting) or red (rejected), and a
    line of text with the estimate.
    """
    rgb = np.ascontiguousarray(np.asarray(image)[:, :, :3]).copy()
    shift = 4
    factor = float(1 << shift)
    colour = (0, 255, 255) if result.valid else (255, 220, 0)
    for (u0, v0), (u1, v1) in tracker.edge_segments(result.position):
        cv2.line(rgb, (int(round(u0 * factor)), int(round(v0 * factor))),
                 (int(round(u1 * factor)), int(round(v1 * factor))), colour, 1,
                 cv2.LINE_AA, shift)
    for (u, v), weight in zip(result.found, result.weights):
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        cv2.circle(rgb, (int(round(u * factor)), int(round(v * factor))), 2 << shift,
                   (0, 200, 0) if weight > 0 else (230, 0, 0), -1, cv2.LINE_AA, shift)
    x, y, z = result.position
    text = (f"valid  p=({x:.4f}, {y:.4f}, {z:.4f}) m  edges={result.num_edges}"
            if result.valid else f"invalid: {result.reason}")
    cv2.putText(rgb, text, (8, rgb.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                (255, 255, 255), 1, cv2.LINE_AA)
    return rgb


class ImageNoise(LeafSystem):
    """Adds seeded Gaussian noise to the red, green and blue channels of an image.

    Each channel of each pixel gets independent N(0, sigma^2) noise (grey
    levels), rounded and saturated to [0, 255]; alpha is copied. The noise is
    a function of ``seed`` and the context time only: re-evaluating a context
    gives the same image, and frames at different times get independent
    noise. (Drawn with OpenCV's generator, reseeded on every evaluation from
    (seed, time in microseconds), because it is several times faster than
    numpy's for a full frame.)

    .. pydrake_system::

        name: ImageNoise
        input_ports:
        - color_image
        output_ports:
        - color_image
    """

    def __init__(self, sigma, seed=0):
        super().__init__()
        if not (np.isfinite(sigma) and sigma >= 0.0):
            raise ValueError("sigma must be finite and >= 0")
        if int(seed) != seed or seed < 0:
            raise ValueError("seed must be a nonnegative integer")
        self._sigma = float(sigma)
        self._seed = int(seed)
        model = AbstractValue.Make(ImageRgba8U())
        self._input = self.DeclareAbstractInputPort("color_image", model)
        self._output = self.DeclareAbstractOutputPort(
            "color_image", lambda: AbstractValue.Make(ImageRgba8U()), self._calc,
            prerequisites_of_calc={self.time_ticket(), self._input.ticket()})

    def get_color_image_input_port(self):
        return self._input

    def get_color_image_output_port(self):
        return self._output

    def noise_seed(self, time):
        """The 32-bit generator seed of the frame at ``time`` (s)."""
        micros = int(round(float(time) * 1e6))
        return int(np.random.SeedSequence([self._seed, max(micros, 0)]).generate_state(1)[0]
                   & 0x7FFFFFFF)

    def add_noise(self, rgba, time):
        """The noisy copy of an HxWx4 uint8 array, as at ``time``."""
        if self._sigma == 0.0:
            return np.array(rgba, dtype=np.uint8, copy=True)
        rgba = np.ascontiguousarray(rgba, dtype=np.uint8)
        noise = np.empty(rgba.shape, np.int16)
        cv2.setRNGSeed(self.noise_seed(time))
        cv2.randn(noise, (0.0, 0.0, 0.0, 0.0), (self._sigma, self._sigma, self._sigma, 0.0))
        return cv2.add(rgba, noise, dtype=cv2.CV_8U)

    def _calc(self, context, output):
        image = self._input.Eval(context)
        noisy = ImageRgba8U(image.width(), image.height())
        if image.width() > 0 and image.height() > 0:
            noisy.mutable_data[:] = self.add_noise(image.data, context.get_time())
        output.set_value(noisy)


class EdgeTrackerSystem(LeafSystem):
    """Runs a BoxEdgeTracker on the camera frame once per capture and holds the result.

    Timing contract: a periodic discrete update at ``offset + k * period``
    reads the ``color_image`` input and the ``predicted_position`` input,
    tracks, and stores the result; the outputs show the stored result until
    the next update. With the camera's hold capturing at ``k * period`` and
    ``0 < offset < period`` (default 0.002 s, between the capture and the
    next 4 ms observer step), the frame tracked at t_{k-1} + offset is the one
    captured at t_{k-1}, the prediction is the one available just after the
    capture, and a consumer that samples the outputs at t_k = k * period
    (before or at the same instant as the next update) reads the tracking of
    the frame captured at t_{k-1}: a measurement of the box position at
    t_k - period. Before the first update the outputs say "invalid".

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
            result = self._tracker._invalid(prediction, "no frame")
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
