"""The box edge tracker's numerics: grey-level pyramid, edge search, robust fit.

``active_damping.systems.sensing.vision.edge_tracker`` describes the method. This module holds its numerical
steps as plain functions of arrays: the grey-level pyramid of the part of the
frame around the box, the search of short 1D intensity profiles along the
projected edge normals for the strongest intensity step (to sub-pixel
precision), and the iteratively reweighted least squares with Tukey's
biweight that turn the normal distances into a translation step.

Coordinates: images have pixel centres at integer coordinates (u right, v
down).
"""

import math

import cv2
import numpy as np


def crop_window(corners_uv, width, height, margin, align):
    """The part (x0, y0, x1, y1) of a ``width`` x ``height`` image around the
    box: the bounding box of its projected corners ``corners_uv`` (8x2,
    pixels) grown by ``margin`` pixels, with corners on multiples of
    ``align``, inside the image, and at least ``align`` pixels wide and
    high."""
    (u_low, v_low), (u_high, v_high) = (corners_uv.min(axis=0).tolist(),
                                        corners_uv.max(axis=0).tolist())
    x0 = min(max(int(math.floor((u_low - margin) / align)) * align, 0), width - align)
    y0 = min(max(int(math.floor((v_low - margin) / align)) * align, 0), height - align)
    x1 = max(min(int(math.ceil((u_high + margin) / align)) * align, width), x0 + align)
    y1 = max(min(int(math.ceil((v_high + margin) / align)) * align, height), y0 + align)
    return x0, y0, x1, y1


def grey_pyramid(image, window, scales):
    """Grey-level pyramid, ``scales`` levels finest first, of the part
    ``window`` = (x0, y0, x1, y1) of an HxWx3 or HxWx4 uint8 RGB(A) image.

    With x0 and y0 multiples of 2^(scales-1), level l maps to full resolution
    by x_0 = (x0, y0) + 2^l x_l (cv2.pyrDown centres pixel i of a level on
    pixel 2i of the one below)."""
    x0, y0, x1, y1 = window
    code = cv2.COLOR_RGBA2GRAY if image.shape[2] == 4 else cv2.COLOR_RGB2GRAY
    # cvtColor reads the strided view directly (no copy).
    levels = [cv2.cvtColor(image[y0:y1, x0:x1], code)]
    for _ in range(1, scales):
        levels.append(cv2.pyrDown(levels[-1]))
    return levels


def profile_operators(half_width, line_offsets):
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


def search_edges(image, uv_level, tangent, normal, operators, min_gradient):
    """Signed sub-pixel distance (pixels of the level) along ``normal``
    from each sample to the strongest intensity step in the profile, and
    whether a step reaching ``min_gradient`` was found.

    ``image`` is one grey pyramid level, ``uv_level`` the samples in its
    pixels, ``tangent`` and ``normal`` the unit image directions of their
    edges, ``operators`` the level's profile_operators. The profile is the
    mean of the operators' parallel lines, each sampled bilinearly at unit
    steps; the gradient is the central difference, and its peak is refined
    by a parabola through the peak and its two neighbours.
    """
    w = image.shape[1]
    # Profile point coordinates, (N, lines * steps), as one product each:
    # [u, t_u, n_u] @ [1; line offset; step].
    # float32 is ample for pixel coordinates below 10^4 (error < 1e-3 px).
    half_width, pattern, difference, m = operators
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
    found &= b > 2.0 * min_gradient
    a = flat_gradient[flat_best - 1]
    c = flat_gradient[flat_best + 1]
    # Vertex of the parabola through the peak and its neighbours.
    curvature = np.minimum(a - 2.0 * b + c, -1e-6)
    offset = np.clip(0.5 * (a - c) / curvature, -0.5, 0.5)
    return (best - half_width) + offset, found


def _tukey_weights(residuals, threshold):
    """Tukey's biweight (1 - (r/c)^2)^2 for |r| < c, else 0."""
    u = residuals * (1.0 / threshold)
    u *= u
    np.subtract(1.0, u, out=u)
    np.maximum(u, 0.0, out=u)
    u *= u
    return u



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


def tukey_irls(J, d, iterations, tukey_c, floor, tolerance):
    """Tukey IRLS for dp in d = J dp; returns dp, weights, residuals, scale.

    At most ``iterations`` iterations, fewer once no component of dp changes
    by ``tolerance`` or more (or the normal equations are not positive
    definite). The residual scale is re-estimated on every iteration as
    1.4826 times the median absolute residual (floored at ``floor``), so the
    first iterations, whose residuals still hold the prediction error, weight
    nearly everything and later ones reject outliers; Tukey's constant is
    ``tukey_c`` times the scale.
    """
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
        weights = _tukey_weights(magnitude, tukey_c * scale)
        new_dp = _solve_3x3((augmented * weights[:, None]).T @ augmented)
        if new_dp is None:
            break
        residual = d - J @ new_dp
        step = max(abs(new_dp[0] - dp[0]), abs(new_dp[1] - dp[1]), abs(new_dp[2] - dp[2]))
        dp = new_dp
        if step < tolerance:
            break
    weights = _tukey_weights(np.abs(residual), tukey_c * scale)
    return np.array(dp), weights, residual, scale

