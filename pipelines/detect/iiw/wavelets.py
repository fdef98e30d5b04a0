"""Multiscale edges with the Mallat-Zhong wavelets (paper section V.C.1.c).

The scaling function is a cubic spline and the wavelet its derivative, a quadratic spline; their discrete
filters at scale 1 are h0 = {0.125, 0.375, 0.375, 0.125} and g0 = {-2, 2}. The filters at dyadic scale 2^n
insert 2^n - 1 zeros between the coefficients (the "a trous" algorithm), so the image is never subsampled and
every scale stays registered pixel for pixel. Per scale: Wx by filtering rows with g, Wy by filtering columns
with g, the next smoothed image by h along both; magnitude and angle; a threshold from each magnitude
image's histogram; the modulus maxima above it are edge points, linked through 8-neighbours whose angles
differ by less than a maximum angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

H0 = np.array([0.125, 0.375, 0.375, 0.125])
G0 = np.array([-2.0, 2.0])
# Dyadic scales 2^0, 2^1, 2^2.
SCALES = (1, 2, 4)

# Offsets (dy, dx) of half the 8-neighbourhood: the other half are the same pairs seen from the other pixel.
_HALF_NEIGHBOURHOOD = ((0, 1), (1, -1), (1, 0), (1, 1))


def a_trous(kernel: np.ndarray, level: int) -> np.ndarray:
    """`kernel` with 2^level - 1 zeros inserted between its coefficients (the filter at scale 2^level)."""
    kernel = np.asarray(kernel, dtype=np.float64)
    gap = 2**level
    out = np.zeros((len(kernel) - 1) * gap + 1)
    out[::gap] = kernel
    return out


@dataclass(frozen=True)
class WaveletScale:
    """The wavelet transform at one dyadic scale; all arrays (H, W) float32.

    wx, wy: responses along x (columns) and y (rows), in grey levels (g0 = {-2, 2} gives twice the step
    across a sharp edge). magnitude: sqrt(wx^2 + wy^2). angle: atan2(wy, wx) in radians, pointing from dark
    to bright.
    """

    scale: int
    wx: np.ndarray
    wy: np.ndarray
    magnitude: np.ndarray
    angle: np.ndarray


def wavelet_transform(grey: np.ndarray, *, levels: int = len(SCALES)) -> list[WaveletScale]:
    """The dyadic wavelet transform of an (H, W) float32 grey image at scales 1, 2, ..., 2^(levels - 1)."""
    smoothed: np.ndarray = np.ascontiguousarray(grey, dtype=np.float32)
    identity = np.array([1.0], dtype=np.float32)
    out = []
    for level in range(levels):
        g = a_trous(G0, level).astype(np.float32)
        h = a_trous(H0, level).astype(np.float32)
        border = cv2.BORDER_REFLECT
        wx = cv2.sepFilter2D(smoothed, cv2.CV_32F, g, identity, borderType=border)
        wy = cv2.sepFilter2D(smoothed, cv2.CV_32F, identity, g, borderType=border)
        out.append(WaveletScale(2**level, wx, wy, cv2.magnitude(wx, wy), np.arctan2(wy, wx)))
        smoothed = cv2.sepFilter2D(smoothed, cv2.CV_32F, h, h, borderType=border)
    return out


def histogram_threshold(magnitude: np.ndarray, *, percentile: float, region: np.ndarray | None = None) -> float:
    """The magnitude below which `percentile` per cent of the region's pixels lie (its histogram's quantile).

    region: (H, W) bool pixels whose histogram counts (all when None). Never below a hair above zero, so an
    image with no texture at all has no edges.
    """
    values = magnitude if region is None else magnitude[region]
    if values.size == 0:
        return float("inf")
    return max(float(np.percentile(values, percentile)), 1e-3)


def modulus_maxima(scale: WaveletScale) -> np.ndarray:
    """(H, W) bool: pixels whose magnitude is at least that of both neighbours along the gradient direction.

    The direction is quantised to the nearest of the 4 neighbour axes (0, 45, 90, 135 degrees). A neighbour
    whose gradient points the other way does not compete: across a line one pixel wide the two edges (dark to
    bright, then bright to dark) are adjacent, and each is a maximum of its own.
    """
    magnitude = scale.magnitude
    padded = np.pad(magnitude, 1, mode="edge")
    padded_angle = np.pad(scale.angle, 1, mode="edge")
    height, width = magnitude.shape
    sector = np.rint((np.mod(scale.angle, np.pi)) / (np.pi / 4)).astype(np.int8) % 4
    maxima = np.zeros(magnitude.shape, dtype=bool)

    def rival(dy: int, dx: int) -> np.ndarray:
        window = (slice(1 + dy, 1 + dy + height), slice(1 + dx, 1 + dx + width))
        same_way = angle_difference(padded_angle[window], scale.angle) < np.pi / 2
        return np.where(same_way, padded[window], 0.0)

    for index, (dy, dx) in enumerate(((0, 1), (1, 1), (1, 0), (1, -1))):
        ahead, behind = rival(dy, dx), rival(-dy, -dx)
        here = sector == index
        maxima |= here & (magnitude >= ahead) & (magnitude > behind)
    return maxima & (magnitude > 0)


def edge_points(scale: WaveletScale, *, percentile: float, region: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool edge points of one scale: modulus maxima above the histogram threshold, inside `region`."""
    threshold = histogram_threshold(scale.magnitude, percentile=percentile, region=region)
    points = modulus_maxima(scale) & (scale.magnitude > threshold)
    return points if region is None else points & region


def angle_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| wrapped to 0..pi, radians."""
    return np.abs(np.mod(a - b + np.pi, 2 * np.pi) - np.pi)


def link_edges(points: np.ndarray, angle: np.ndarray, *, max_angle_deg: float) -> tuple[np.ndarray, int]:
    """Edges: 8-connected groups of edge points whose neighbouring angles differ by less than `max_angle_deg`.

    points: (H, W) bool; angle: (H, W) radians. Returns ((H, W) int32 labels, 1..count on edge points and 0
    elsewhere, count).
    """
    height, width = points.shape
    index = np.full(points.shape, -1, dtype=np.int64)
    count = int(points.sum())
    if count == 0:
        return np.zeros(points.shape, dtype=np.int32), 0
    index[points] = np.arange(count)
    limit = np.radians(max_angle_deg)
    source_parts, target_parts = [], []
    for dy, dx in _HALF_NEIGHBOURHOOD:
        y0, y1 = 0, height - dy
        x0, x1 = max(0, -dx), width - max(0, dx)
        here = (slice(y0, y1), slice(x0, x1))
        there = (slice(y0 + dy, y1 + dy), slice(x0 + dx, x1 + dx))
        both = points[here] & points[there]
        turn = angle_difference(angle[here][both], angle[there][both])
        close = turn < limit
        source_parts.append(index[here][both][close])
        target_parts.append(index[there][both][close])
    sources, targets = np.concatenate(source_parts), np.concatenate(target_parts)
    graph = coo_matrix((np.ones(len(sources), dtype=np.int8), (sources, targets)), shape=(count, count))
    group_count, groups = connected_components(graph, directed=False)
    labels = np.zeros(points.shape, dtype=np.int32)
    labels[points] = groups + 1
    return labels, int(group_count)


def scale_edges(
    scale: WaveletScale,
    *,
    percentile: float,
    max_angle_deg: float,
    region: np.ndarray | None = None,
    low_fraction: float = 1.0,
) -> tuple[np.ndarray, int, float]:
    """Linked edges of one scale: labels (H, W) int32 1..count, their count and the histogram threshold.

    With low_fraction < 1 the threshold has hysteresis: modulus maxima down to low_fraction times the threshold
    join an edge, and an edge is kept when some point of it reaches the threshold itself. A crack's edge on a
    textured surface dips below the threshold here and there; without this it breaks into short pieces.
    """
    threshold = histogram_threshold(scale.magnitude, percentile=percentile, region=region)
    maxima = modulus_maxima(scale)
    if region is not None:
        maxima &= region
    weak = maxima & (scale.magnitude > low_fraction * threshold)
    labels, count = link_edges(weak, scale.angle, max_angle_deg=max_angle_deg)
    if count == 0:
        return labels, 0, threshold
    strong = np.zeros(count + 1, dtype=bool)
    strong[labels[weak & (scale.magnitude > threshold)]] = True
    strong[0] = False
    renumber = np.zeros(count + 1, dtype=np.int32)
    renumber[strong] = np.arange(1, int(strong.sum()) + 1)
    return renumber[labels], int(strong.sum()), threshold
