"""A crack's size from its mask: the centre line (for length along the crack) and the width across it.

crack_length_m is the first, honest estimate: the mask's extent along its principal axis at one depth, which
under-estimates curved cracks. centre_line_px follows the crack itself: the longest geodesic path through
the mask's pixels (fragments a few pixels apart are bridged), lightly smoothed so that the pixel staircase
does not count as length. Back-projected point by point (pipelines.geometry.backproject) it gives the length
along the crack in metres on any surface. Widths come from the mask's distance transform along that path.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from iiw.pipelines.frames import CameraModel

# Pixels whose centres are this close are neighbours (8-connectivity).
_NEIGHBOUR_PX = 1.5
# Arc length per centre-line point, pixels, and the number of points the line is smoothed over.
_BIN_PX = 2.0
_SMOOTHING_BINS = 3


def crack_length_m(mask: np.ndarray, *, depth_m: float, camera: CameraModel) -> float:
    """Length in metres of the defect in `mask` ((h, w) bool, True on the defect) seen at depth_m metres.

    The extent along the mask's principal axis plus one pixel, scaled by depth / f along that direction:
    exact for a straight crack facing the camera, short for a curved one. 0.0 for an empty mask.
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


def centre_line_px(mask: np.ndarray, *, bridge_px: float = 6.0) -> np.ndarray:
    """(N, 2) float64 x, y pixel coordinates (of `mask`, (h, w) bool) along the defect, end to end.

    Ordered by the longest shortest path through the mask's pixels (fragments within bridge_px joined), one point
    per _BIN_PX of that path: the centroid of the mask's pixels there, smoothed over three points. Its length
    plus end_correction_px is the crack's. (0, 2) for an empty mask.
    """
    rows, cols = np.nonzero(mask)
    points = np.column_stack([cols, rows]).astype(np.float64)
    if len(points) <= 2:
        return points
    graph = _pixel_graph(points, bridge_px=bridge_px)
    start = int(np.argmax(dijkstra(graph, indices=0)))
    distances, predecessors = dijkstra(graph, indices=start, return_predecessors=True)
    end = int(np.argmax(np.where(np.isfinite(distances), distances, -1.0)))
    path = [end]
    while path[-1] != start:
        path.append(int(predecessors[path[-1]]))
    path_points = points[path[::-1]]
    # The shortest path orders the mask along the crack but hugs one edge of a thick mask. Every mask pixel
    # takes the arc length of its nearest path point; the centre line is the centroid of the pixels in each
    # _BIN_PX stretch of arc length, which lies in the middle of the mask whatever its direction.
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path_points, axis=0), axis=1))])
    _, nearest = cKDTree(path_points).query(points)
    # Equal bins over the whole path, so that neither end gets a longer one.
    count = max(int(round(along[-1] / _BIN_PX)), 1)
    bins = np.minimum((along[nearest] * (count / max(along[-1], 1e-9))).astype(int), count - 1)
    counts = np.bincount(bins)
    filled = counts > 0
    sums = np.column_stack([np.bincount(bins, weights=points[:, k]) for k in range(2)])
    centres = sums[filled] / counts[filled][:, None]
    if len(centres) > _SMOOTHING_BINS:
        centres = uniform_filter1d(centres, size=_SMOOTHING_BINS, axis=0, mode="nearest")
    if len(centres) == 1:
        return np.vstack([path_points[0], path_points[-1]])
    return centres


def trim_end_hooks(
    line_px: np.ndarray, *, max_turn_deg: float = 45.0, reference_px: float = 10.0, max_fraction: float = 0.25
) -> np.ndarray:
    """(M, 2) centre line (N, 2) x, y with any hook at either end cut off.

    A hook is an end stretch whose every step turns more than max_turn_deg away from the crack's heading just
    inside it (the chord over the next reference_px of the line), at most max_fraction of the line long. That
    is where a mask runs on into a dark rivet groove: a crack leaves its rivet radially and the groove rings
    the rivet across it. A crack's own zig-zag swings back within a step or two, so it is never cut. Lines too
    short for a reference stretch are returned as they are.
    """
    line = np.asarray(line_px, dtype=np.float64)
    for _ in range(2):  # the last end, then (reversed) the first
        line = _trim_last_hook(line, max_turn_deg=max_turn_deg, reference_px=reference_px, max_fraction=max_fraction)[
            ::-1
        ]
    return line


def _trim_last_hook(line: np.ndarray, *, max_turn_deg: float, reference_px: float, max_fraction: float):
    steps = np.diff(line, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    total = float(lengths.sum())
    if len(line) < 4 or total < 2 * reference_px:
        return line
    from_end = np.cumsum(lengths[::-1])[::-1]  # arc length from each step's start to the line's end
    cos_limit = np.cos(np.radians(max_turn_deg))
    cut = len(line) - 1  # index of the last point kept
    for k in range(len(steps) - 1, -1, -1):
        if from_end[k] > max_fraction * total:
            break
        # The heading just inside step k: the chord over reference_px of line before it.
        before = np.concatenate([[0.0], np.cumsum(lengths[:k][::-1])])
        start = k - int(np.searchsorted(before, reference_px))
        if start < 0:
            break
        heading = line[k] - line[start]
        if steps[k] @ heading > cos_limit * lengths[k] * np.linalg.norm(heading):
            break  # this step follows the crack: the hook, if any, starts after it
        cut = k
    return line[: cut + 1]


def end_correction_px(mean_width_px: float) -> float:
    """Pixels to add to the length of centre_line_px's line for the crack's length: its end points sit about
    (_BIN_PX + 1) px inside the mask's extreme pixels, which lie (w - 1) / 2 beyond each end of a crack
    drawn w px wide (calibrated on straight lines of 1-7 px at 0-60 degrees: within 4 %)."""
    return (_BIN_PX + 1.0) - max(mean_width_px - 1.0, 0.0)


def _pixel_graph(points: np.ndarray, *, bridge_px: float):
    """Sparse symmetric graph of pixel neighbours, weighted by distance, with each pair of separate fragments
    joined at its closest pixels when they are within bridge_px (and all fragments joined in the end, nearest
    first, so that one path can cross the whole detection)."""
    tree = cKDTree(points)
    pairs = tree.query_pairs(_NEIGHBOUR_PX, output_type="ndarray")
    weights = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
    n = len(points)
    neighbours = _symmetric(pairs[:, 0], pairs[:, 1], weights, n)
    count, labels = connected_components(neighbours, directed=False)
    if count == 1:
        return neighbours
    members = [np.flatnonzero(labels == k) for k in range(count)]
    bridges = []
    for i in range(count):
        tree_i = cKDTree(points[members[i]])
        for j in range(i + 1, count):
            gaps, nearest = tree_i.query(points[members[j]])
            best = int(np.argmin(gaps))
            bridges.append((float(gaps[best]), int(members[i][nearest[best]]), int(members[j][best]), i, j))
    # Kruskal over the fragments: join the closest first, so far-off fragments hang on at their nearest point.
    parent = list(range(count))

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    joined = []
    for gap, a, b, i, j in sorted(bridges):
        if root(i) != root(j) or gap <= bridge_px:
            parent[root(i)] = root(j)
            joined.append((a, b, gap))
    a, b, gap = np.array(joined).T
    return _symmetric(np.r_[pairs[:, 0], a], np.r_[pairs[:, 1], b], np.r_[weights, gap], n)


def _symmetric(rows: np.ndarray, cols: np.ndarray, weights: np.ndarray, n: int):
    r, c, w = rows.astype(np.int64), cols.astype(np.int64), weights.astype(float)
    return coo_matrix((np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n)).tocsr()


def widths_px(mask: np.ndarray, line_px: np.ndarray, *, window_px: float = 4.0) -> np.ndarray:
    """(N,) float64 width in pixels of the mask across each point of its centre line (N, 2) x, y.

    Each mask pixel is given to its nearest line point; a point's width is the pixel count given to the line
    within window_px of it (along the line) over that stretch's length: area over length, which holds for
    any direction of the line, unlike a distance transform on the pixel grid.
    """
    rows, cols = np.nonzero(mask)
    if len(line_px) == 0 or rows.size == 0:
        return np.zeros(len(line_px))
    if len(line_px) == 1:
        return np.array([float(np.sqrt(rows.size))])
    _, nearest = cKDTree(line_px).query(np.column_stack([cols, rows]).astype(np.float64))
    area = np.bincount(nearest, minlength=len(line_px)).astype(np.float64)
    steps = np.linalg.norm(np.diff(line_px, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(steps)])
    cumulative_area = np.concatenate([[0.0], np.cumsum(area)])
    low = np.searchsorted(along, along - window_px, side="left")
    high = np.searchsorted(along, along + window_px, side="right")
    # A stretch of k line points covers k pixel lengths of mask (half a step beyond each end point).
    span = along[high - 1] - along[low] + np.where(high - low > 1, steps.mean(), 1.0)
    return (cumulative_area[high] - cumulative_area[low]) / np.maximum(span, 1e-9)


def polyline_length(points: np.ndarray) -> float:
    """Length of an (N, D) polyline (sum of its segment lengths), in the points' units."""
    points = np.asarray(points, dtype=np.float64)
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def point_at_half_length(points: np.ndarray) -> np.ndarray:
    """(D,) point halfway along an (N, D) polyline, by arc length (its only point if N = 1)."""
    points = np.asarray(points, dtype=np.float64)
    if len(points) == 1:
        return points[0].copy()
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    ends = np.concatenate([[0.0], np.cumsum(steps)])
    if ends[-1] == 0:
        return points[0].copy()
    return np.array([np.interp(ends[-1] / 2, ends, points[:, k]) for k in range(points.shape[1])])
