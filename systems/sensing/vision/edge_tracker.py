"""The model-based edge tracker for the workpiece box, and the result of one tracking.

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

The geometry (step 1, the projection and du/dp) is in ``active_damping.systems.sensing.vision.box_model``,
the numerics of steps 2-4 in ``active_damping.systems.sensing.vision.edge_search``; the tracker here runs
them coarse to fine, accepts or rejects the estimate and computes Eq. (54).

Coordinates: images have pixel centres at integer coordinates (u right, v
down); the camera frame follows Drake (+z forward, +x right, +y down).
"""

from dataclasses import dataclass, field

import numpy as np

from active_damping.systems.sensing.vision import box_model, edge_search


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
        X_WC, size, R_WB = box_model.checked_camera_and_box(width, height, fx, fy, cx, cy, X_WC,
                                                            box_size, R_WB)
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
        self.R_CW = X_WC[:3, :3].T.copy()
        self.p_WC = X_WC[:3, 3].copy()
        self.t_CW = -self.R_CW @ self.p_WC
        self.box_size = size
        self.R_WB = R_WB.copy()
        self.scales = int(scales)
        self.search_half_widths = tuple(map(int, widths))
        self.sample_spacing = float(sample_spacing)
        self.max_samples_per_edge = int(max_samples_per_edge)
        self.max_samples = int(max_samples)
        self.corner_margin = float(corner_margin)
        self.border_margin = float(border_margin)
        self.crop_margin = None if crop_margin is None else float(crop_margin)
        self.profile_lines = tuple(map(int, lines))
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

        self._corners_B = box_model.box_corners(size)
        self._half = 0.5 * size
        self._R_CB = self.R_CW @ self.R_WB
        self._corners_C_at_origin = self._corners_B @ self._R_CB.T
        self._p_BC_at_origin = self.R_WB.T @ self.p_WC
        self._layouts = {}
        self._level_layouts = {}
        self._focal = np.array([self.fx, self.fy])
        self._centre = np.array([self.cx, self.cy])
        # Offsets of the parallel profile lines along the edge (pixels).
        self._operators = [
            edge_search.profile_operators(width, np.arange(count, dtype=float) - 0.5 * (count - 1))
            for width, count in zip(self.search_half_widths, self.profile_lines)]

    # ----------------------------------------------------------------- model
    def project(self, points_W):
        """Full-resolution pixel coordinates (Nx2) and depths (N) of world points."""
        return box_model.project(points_W, self.R_CW, self.t_CW, self.fx, self.fy,
                                 self.cx, self.cy)

    def visible_edges(self, position):
        """Indices (into the 12 box edges) of the edges visible at ``position``,
        and for each whether it is a silhouette edge (one adjacent face
        visible) rather than an interior one (two)."""
        p_BC = self._p_BC_at_origin - self.R_WB.T @ np.asarray(position, dtype=float)
        return box_model.visible_edges(p_BC, self._half)

    def edge_segments(self, position):
        """Projected endpoints (Kx2x2, full-resolution pixels) of the visible
        edges at ``position`` (for drawing)."""
        edges, _ = self.visible_edges(position)
        corners_W = np.asarray(position, dtype=float) + self._corners_B @ self.R_WB.T
        uv, z = self.project(corners_W)
        return box_model.edge_segments(edges, uv, z)

    def _corner_pixels(self, position):
        """Full-resolution pixels (8x2) of the box corners at ``position``;
        None if a corner is not in front of the camera."""
        return box_model.corner_pixels(
            self._corners_C_at_origin + (self.R_CW @ position + self.t_CW),
            self._focal, self._centre)

    def _sample_layout(self, edges, counts):
        """Box-frame sample points, the camera-frame direction of their edge
        and their box-edge index, evenly spread over the part of each edge
        away from its corners; cached, since layouts repeat between frames."""
        key = (edges.tobytes(), counts.tobytes())
        layout = self._layouts.get(key)
        if layout is None:
            layout = box_model.sample_layout(self._corners_B, self._R_CB, edges, counts,
                                             self.corner_margin)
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
        uv = self._corner_pixels(position)
        if uv is None:
            return None
        length = box_model.edge_pixel_lengths(uv, edges)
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
        return box_model.project_samples(layout, self._R_CB, self.R_CW,
                                         self.R_CW @ position + self.t_CW,
                                         self._focal, self._centre)

    # ----------------------------------------------------------- measurement
    def _search(self, image, uv_level, tangent, normal, level):
        """Signed sub-pixel distance (pixels of the level) along ``normal``
        from each sample to the strongest intensity step in its profile on
        pyramid level ``level``, and whether a step was found (see
        edge_search.search_edges)."""
        return edge_search.search_edges(image, uv_level, tangent, normal,
                                        self._operators[level], self.min_gradient)

    def _solve(self, J, d, level):
        """Tukey IRLS for dp in d = J dp on pyramid level ``level``; returns
        dp, weights, residuals, scale (see edge_search.tukey_irls).

        The residual scale floor ``min_scale`` and the tolerance double per level."""
        return edge_search.tukey_irls(
            J, d, self.iterations if level == 0 else self.coarse_iterations, self.tukey_c,
            floor=self.min_scale * 2.0 ** level, tolerance=1e-6 * 2.0 ** level)

    def _pyramid(self, image, prediction):
        """Grey-level pyramid (finest first) of the part of ``image`` around
        the box at ``prediction``, and the full-resolution pixel coordinates
        of that part's origin.

        The crop is the box's projected bounding box grown by
        ``crop_margin`` pixels, its origin a multiple of 2^(scales-1) so that
        level l maps to full resolution by x_0 = origin + 2^l x_l (see
        edge_search.grey_pyramid)."""
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[2] not in (3, 4) or image.dtype != np.uint8:
            raise ValueError("image must be an HxWx3 or HxWx4 uint8 array")
        if image.shape[0] != self.height or image.shape[1] != self.width:
            raise ValueError(
                f"image is {image.shape[1]}x{image.shape[0]}, tracker expects "
                f"{self.width}x{self.height}")
        window = (0, 0, self.width, self.height)
        if self.crop_margin is not None:
            uv = self._corner_pixels(prediction)
            if uv is not None:
                window = edge_search.crop_window(uv, self.width, self.height, self.crop_margin,
                                                 2 ** (self.scales - 1))
        levels = edge_search.grey_pyramid(image, window, self.scales)
        return levels, np.array(window[:2], dtype=float)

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
