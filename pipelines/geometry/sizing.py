"""A first, honest estimate of a crack's length from its mask and its depth.

The mask's pixels are projected on their principal axis (the direction of largest spread); the extent
along it, plus one pixel for the width of the end pixels, is the length in pixels. It is scaled to metres
by depth / f along that direction, i.e. the crack is assumed to lie on a plane facing the camera at the
detection's depth. A straight crack is measured well; a curved or branching crack is under-estimated
(its end-to-end extent, not its path length), and a crack on an inclined surface is under-estimated by
the cosine of the inclination.
"""
from __future__ import annotations

import numpy as np

from pipelines.frames import CameraModel


def crack_length_m(mask: np.ndarray, *, depth_m: float, camera: CameraModel) -> float:
    """Length in metres of the defect in `mask` ((h, w) bool, True on the defect) seen at depth_m metres.

    0.0 for an empty mask.
    """
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        return 0.0
    pixels = np.column_stack([cols, rows]).astype(np.float64)
    centred = pixels - pixels.mean(axis=0)
    _, eigenvectors = np.linalg.eigh(centred.T @ centred)
    axis = eigenvectors[:, -1]
    along = centred @ axis
    length_px = along.max() - along.min() + 1.0
    metres_per_pixel = depth_m * np.hypot(axis[0] / camera.fx, axis[1] / camera.fy)
    return float(length_px * metres_per_pixel)
