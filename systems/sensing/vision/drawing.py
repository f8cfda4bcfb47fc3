"""Drawing of a tracking result: the box edge tracker's model edges and edge points on the frame.

Coordinates: images have pixel centres at integer coordinates (u right, v
down); points are drawn with 4 fractional bits, so sub-pixel positions show.
"""

import cv2
import numpy as np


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
