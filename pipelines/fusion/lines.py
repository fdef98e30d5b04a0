"""Distances between crack lines (polylines in world metres), and positions along them."""

from __future__ import annotations

import numpy as np


def shape_distance(a: np.ndarray, b: np.ndarray, *, view: np.ndarray | None = None) -> float:
    """How far apart two crack lines (N, 3) and (M, 3) run, metres: the median distance from the points of
    one to the other line, taken the way round that gives the smaller value (a line that is part of the other
    one, cut off at the image border, is at distance ~0).

    view: (3,) viewing direction; distances along it are left out, since depth error moves a whole line along
    the ray while two different cracks lie apart across it.
    """
    if view is not None:
        unit = np.asarray(view, dtype=np.float64) / np.linalg.norm(view)
        across = np.eye(3) - np.outer(unit, unit)
        a, b = a @ across, b @ across
    return min(median_distance_to_line(a, b), median_distance_to_line(b, a))


def median_distance_to_line(points: np.ndarray, line: np.ndarray) -> float:
    """Median over (N, 3) points of the distance to the nearest segment of an (M, 3) polyline."""
    return float(np.median(nearest_on_line(points, line)[0]))


def nearest_on_line(points: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For (N, 3) points, the distance to the nearest point of an (M, 3) polyline and that point's arc length
    along it: two (N,) arrays."""
    if len(line) == 1:
        return np.linalg.norm(points - line[0], axis=1), np.zeros(len(points))
    start, along = line[:-1], np.diff(line, axis=0)
    t = np.clip(
        np.einsum("nmk,mk->nm", points[:, None] - start[None], along) / np.maximum((along**2).sum(axis=1), 1e-18),
        0.0,
        1.0,
    )
    gaps = np.linalg.norm(points[:, None] - (start[None] + t[..., None] * along[None]), axis=2)
    segment = np.argmin(gaps, axis=1)
    rows = np.arange(len(points))
    offsets = np.concatenate([[0.0], np.cumsum(np.linalg.norm(along, axis=1))])
    return gaps[rows, segment], offsets[segment] + t[rows, segment] * np.linalg.norm(along[segment], axis=1)
