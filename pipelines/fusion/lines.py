"""Distances between crack lines (polylines in world metres), and positions along them."""

from __future__ import annotations

import numpy as np

from iiw.pipelines.statistics import median

# Far above the rounding of the products of metre-scale coordinates, far below any distance that matters.
_ROUNDING_SLACK_M = 1e-9


def shape_distance(a: np.ndarray, b: np.ndarray, *, view: np.ndarray | None = None) -> float:
    """How far apart two crack lines (N, 3) and (M, 3) run, metres: the median distance from the points of
    one to the other line, taken the way round that gives the smaller value (a line that is part of the other
    one, cut off at the image border, is at distance ~0).

    view: (3,) viewing direction; distances along it are left out, since depth error moves a whole line along
    the ray while two different cracks lie apart across it.
    """
    return _nearer_way_round(*_across(a, b, view))


def boxes_apart(line: np.ndarray, others: list[np.ndarray | None], *, views: np.ndarray, distance: float) -> np.ndarray:
    """(K,) bool: whether the bounding boxes of `line` (M, 3) and of others[k] ((N_k, 3); None gives False), both
    taken across views[k] ((K, 3), not necessarily unit), lie at least `distance` metres apart. Where it says True,
    shape_distance across that view is at least `distance` too, since no point of one line is then nearer the
    other: fusion asks this of every finding near a new one at once, and most such pairs are two cracks side by
    side, so only the rest need shape_distance's median distances."""
    apart = np.zeros(len(others), dtype=bool)
    kept = [k for k, other in enumerate(others) if other is not None]
    lines = [other for other in others if other is not None]
    if not kept:
        return apart
    units = views[kept] / np.linalg.norm(views[kept], axis=1, keepdims=True)
    sizes = np.array([len(other) for other in lines])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    points = np.concatenate(lines)
    owner = units[np.repeat(np.arange(len(kept)), sizes)]
    theirs = points - np.einsum("nk,nk->n", points, owner)[:, None] * owner
    low, high = np.minimum.reduceat(theirs, starts, axis=0), np.maximum.reduceat(theirs, starts, axis=0)
    mine = line[None] - np.einsum("mk,jk->jm", line, units)[..., None] * units[:, None]  # (K', M, 3)
    gap = np.maximum(mine.min(axis=1) - high, low - mine.max(axis=1))
    # The slack covers rounding, so that True never stands for a pair whose boxes only just touch.
    apart[kept] = np.sqrt((np.maximum(gap, 0.0) ** 2).sum(axis=1)) >= distance + _ROUNDING_SLACK_M
    return apart


def _nearer_way_round(a: np.ndarray, b: np.ndarray) -> float:
    """shape_distance of two lines already taken across the view."""
    return min(median_distance_to_line(a, b), median_distance_to_line(b, a))


def _across(a: np.ndarray, b: np.ndarray, view: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Both lines with their offsets along `view` removed (unchanged without one)."""
    if view is None:
        return a, b
    unit = np.asarray(view, dtype=np.float64) / np.linalg.norm(view)
    across = np.eye(3) - np.outer(unit, unit)
    return a @ across, b @ across


def median_distance_to_line(points: np.ndarray, line: np.ndarray) -> float:
    """Median over (N, 3) points of the distance to the nearest segment of an (M, 3) polyline."""
    return float(median(np.sqrt(_squared_gaps(points, line)[1].min(axis=1))))


def nearest_on_line(points: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For (N, 3) points, the distance to the nearest point of an (M, 3) polyline and that point's arc length
    along it: two (N,) arrays."""
    t, squared = _squared_gaps(points, line)
    if len(line) == 1:
        return np.sqrt(squared[:, 0]), np.zeros(len(points))
    along = np.diff(line, axis=0)
    segment = np.argmin(squared, axis=1)
    rows = np.arange(len(points))
    lengths = np.sqrt((along * along).sum(axis=1))
    offsets = np.concatenate([[0.0], np.cumsum(lengths)])
    return np.sqrt(squared[rows, segment]), offsets[segment] + t[rows, segment] * lengths[segment]


def _squared_gaps(points: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For (N, 3) points and each segment of an (M, 3) polyline (its one point when M is 1): where along the
    segment (0..1) its nearest point lies, and the squared distance to it; two (N, max(M - 1, 1)) arrays."""
    if len(line) == 1:
        gaps = points - line[0]
        return np.zeros((len(points), 1)), (gaps * gaps).sum(axis=1)[:, None]
    start, along = line[:-1], np.diff(line, axis=0)
    t = np.clip(
        np.einsum("nmk,mk->nm", points[:, None] - start[None], along) / np.maximum((along**2).sum(axis=1), 1e-18),
        0.0,
        1.0,
    )
    gaps = points[:, None] - (start[None] + t[..., None] * along[None])
    return t, (gaps * gaps).sum(axis=2)
