"""Thinning a point cloud to a budget: one point per occupied voxel, the voxel as small as the budget allows.

A long flight's fused structure holds millions of points; a browser draws a few hundred thousand smoothly. Averaging
the points of each voxel (rather than dropping points at random) keeps the surface's shape and colour evenly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Each iteration grows the voxel at least this much, so the search ends even where the point count falls slowly.
_MIN_GROWTH = 1.05
# Voxel indices are combined into one int64 key; a grid with more cells than this is coarsened first.
_MAX_CELLS = 2.0**62


@dataclass(frozen=True)
class ThinnedPoints:
    """points: (M, 3) float32 metres; colours: (M, 3) uint8; voxel_m: the voxel edge used, metres, None when the
    cloud was within budget and is returned whole. Voxels are aligned on the input's minimum corner."""

    points: np.ndarray
    colours: np.ndarray
    voxel_m: float | None


def thin_points(points: np.ndarray, colours: np.ndarray, *, max_points: int) -> ThinnedPoints:
    """At most `max_points` points standing for (N, 3) `points` (metres) with (N, 3) uint8 `colours`.

    A cloud within budget comes back whole. Otherwise each output point is the mean position and mean colour of the
    input points in one cubic voxel, and the voxel edge grows from the estimate for a surface (the cloud's two
    longest extents shared out over the budget) until no more than `max_points` voxels are occupied.
    """
    if max_points < 1:
        raise ValueError(f"max_points must be at least 1, not {max_points}")
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    colours = np.asarray(colours, dtype=np.uint8).reshape(-1, 3)
    if len(points) <= max_points:
        return ThinnedPoints(points, colours, None)
    origin = points.min(axis=0).astype(np.float64)
    offsets = points.astype(np.float64) - origin
    extent = np.sort(offsets.max(axis=0))[::-1]
    surface = extent[0] * extent[1]
    voxel = float(np.sqrt(surface / max_points)) if surface > 0 else float(extent[0]) / max_points
    if voxel <= 0:  # every point in one place
        return ThinnedPoints(points[:1].copy(), colours[:1].copy(), 0.0)
    while True:
        if np.prod(np.floor(extent / voxel) + 1) > _MAX_CELLS:
            voxel *= 2.0
            continue
        occupied, inverse, counts = np.unique(_voxel_keys(offsets, voxel), return_inverse=True, return_counts=True)
        if len(occupied) <= max_points:
            break
        voxel *= max(float(np.sqrt(len(occupied) / max_points)), _MIN_GROWTH)
    inverse = inverse.ravel()
    means = np.column_stack([np.bincount(inverse, weights=points[:, k], minlength=len(occupied)) for k in range(3)])
    shades = np.column_stack([np.bincount(inverse, weights=colours[:, k], minlength=len(occupied)) for k in range(3)])
    return ThinnedPoints(
        (means / counts[:, None]).astype(np.float32),
        np.clip(np.rint(shades / counts[:, None]), 0, 255).astype(np.uint8),
        voxel,
    )


def _voxel_keys(offsets: np.ndarray, voxel: float) -> np.ndarray:
    """(N,) int64: one key per point naming its voxel (edge `voxel`, counted from the origin of `offsets`)."""
    cells = np.floor(offsets / voxel).astype(np.int64)
    shape = cells.max(axis=0) + 1
    return (cells[:, 0] * shape[1] + cells[:, 1]) * shape[2] + cells[:, 2]
