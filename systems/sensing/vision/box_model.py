"""Box model: the workpiece box's corners, edges and faces, their visibility and projection.

The box has a known size and orientation and is seen by a pinhole camera of
known pose; only its translation is tracked (``active_damping.systems.sensing.vision.edge_tracker``). The
tables below index its 8 corners, 12 edges and 6 faces in the box frame. At a
given box position the faces that face the camera, and the edges they bound,
are the visible ones (for one convex box, back-face culling is exact
visibility): silhouette edges (one visible face) and interior edges (two).
Samples are spread along the visible edges away from the corners; their
projection gives, besides the pixels, the image tangent and normal of their
edge and the derivative of the normal image displacement with respect to the
box translation, the rows the tracker's least squares are made of.

Coordinates: images have pixel centres at integer coordinates (u right, v
down); the camera frame follows Drake (+z forward, +x right, +y down).
"""

import numpy as np

# Corner k of the unit box has coordinate signs 2 * bit - 1 of k's bits 0..2.
CORNER_SIGNS = np.array([[2 * ((k >> a) & 1) - 1 for a in range(3)]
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


EDGES = _box_edges()
# Axis and sign of face f: axis f // 2, sign +1 if f odd.
FACE_AXIS = np.arange(6) // 2
FACE_SIGN = np.where(np.arange(6) % 2 == 1, 1.0, -1.0)
# Turns an image tangent (t_u, t_v) into its normal (-t_v, t_u).
_PERPENDICULAR = np.array([-1.0, 1.0])


def box_corners(size):
    """The 8 corners (8x3, box frame, m) of a box with sides ``size`` (x, y, z),
    in the order of CORNER_SIGNS."""
    return 0.5 * size[None, :] * CORNER_SIGNS


def checked_camera_and_box(width, height, fx, fy, cx, cy, X_WC, box_size, R_WB):
    """Checks a pinhole camera (image size and intrinsics in pixels, pose
    X_WC in the world) and a box (sides, orientation R_WB in the world, None
    for the identity), raising ValueError that names the first bad argument;
    returns X_WC (4x4), the sides (3) and R_WB (3x3) as float arrays."""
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
    return X_WC, size, R_WB


def project(points_W, R_CW, t_CW, fx, fy, cx, cy):
    """Full-resolution pixel coordinates (Nx2) and depths (N) of world points,
    for the camera with p_C = R_CW p_W + t_CW and pinhole intrinsics fx, fy,
    cx, cy (pixels); points not in front of the camera get NaN pixels."""
    points_C = np.asarray(points_W, dtype=float) @ R_CW.T + t_CW
    z = points_C[:, 2]
    safe_z = np.where(z > 1e-9, z, np.nan)
    u = fx * points_C[:, 0] / safe_z + cx
    v = fy * points_C[:, 1] / safe_z + cy
    return np.column_stack([u, v]), z


def corner_pixels(corners_C, focal, centre):
    """Full-resolution pixel coordinates (8x2) of the box corners ``corners_C``
    (8x3, camera frame), for ``focal`` = (fx, fy) and ``centre`` = (cx, cy);
    None if a corner is less than 1 mm in front of the camera."""
    if corners_C[:, 2].min() <= 1e-3:
        return None
    return corners_C[:, :2] / corners_C[:, 2:3] * focal + centre


def visible_edges(p_BC, half_size):
    """Indices (into the 12 box edges) of the edges visible from a camera at
    ``p_BC`` (box frame, from the box centre) on a box with half-sides
    ``half_size``, and for each whether it is a silhouette edge (one adjacent
    face visible) rather than an interior one (two)."""
    face_visible = FACE_SIGN * p_BC[FACE_AXIS] > half_size[FACE_AXIS]
    a = face_visible[EDGES[:, 2]]
    b = face_visible[EDGES[:, 3]]
    visible = np.flatnonzero(a | b)
    return visible, (a ^ b)[visible]


def edge_segments(edges, corners_uv, corners_z):
    """Projected endpoints (Kx2x2) of those of ``edges`` whose two corners are
    in front of the camera, from the corners' pixels (8x2) and depths (8)."""
    segments = np.stack([corners_uv[EDGES[edges, 0]], corners_uv[EDGES[edges, 1]]], axis=1)
    in_front = (corners_z[EDGES[edges, 0]] > 0) & (corners_z[EDGES[edges, 1]] > 0)
    return segments[in_front]


def edge_pixel_lengths(corners_uv, edges):
    """Lengths (pixels) of the projections of ``edges``, from the corners' pixels (8x2)."""
    segment = corners_uv[EDGES[edges, 1]] - corners_uv[EDGES[edges, 0]]
    return np.sqrt(np.einsum("ij,ij->i", segment, segment))


def sample_layout(corners_B, R_CB, edges, counts, corner_margin):
    """Sample points along box edges: ``counts[k]`` points evenly spread over
    the part of edge ``edges[k]`` that leaves ``corner_margin`` of its length
    free at each end (near corners a search across the edge crosses the other
    edges).

    Returns the points (Nx3, box frame), the camera-frame direction of their
    edge (Nx3; ``R_CB`` rotates the box frame to the camera's) and their
    box-edge index (N).
    """
    owner = np.repeat(np.arange(edges.size), counts)
    first = np.cumsum(counts) - counts
    rank = np.arange(owner.size) - first[owner]
    t = corner_margin + (1.0 - 2.0 * corner_margin) * (
        (rank + 0.5) / counts[owner])
    start = corners_B[EDGES[edges, 0]]
    end = corners_B[EDGES[edges, 1]]
    direction = (end - start) / np.linalg.norm(end - start, axis=1)[:, None]
    points_B = start[owner] + (end - start)[owner] * t[:, None]
    return points_B, direction[owner] @ R_CB.T, edges[owner]


def project_samples(layout, R_CB, R_CW, p_C, focal, centre):
    """The samples of ``layout`` (see sample_layout) with the box centre at
    ``p_C`` in the camera frame: full-resolution pixels (Nx2), Jacobian rows
    n^T du/dp with respect to the box's world translation p (Nx3, pixels per
    metre), unit image tangents and normals of their edges (Nx2)."""
    points_B, direction_C, _ = layout
    points_C = points_B @ R_CB.T + p_C
    inv_z = 1.0 / points_C[:, 2:3]
    xy = points_C[:, :2] * inv_z
    uv = xy * focal + centre
    # Image direction of the projected edge through each sample.
    tangent = (direction_C[:, :2] - xy * direction_C[:, 2:3]) * focal
    tangent /= np.sqrt(np.einsum("ij,ij->i", tangent, tangent))[:, None]
    normal = tangent[:, ::-1] * _PERPENDICULAR
    # n^T d(u, v)/d(point_C) = [n_u fx, n_v fy, -n.(uv - c)] / z, rotated to world.
    rows_C = np.empty((uv.shape[0], 3))
    rows_C[:, :2] = normal * focal * inv_z
    rows_C[:, 2] = -np.einsum("ij,ij->i", normal, uv - centre) * inv_z[:, 0]
    return uv, rows_C @ R_CW, tangent, normal
