"""Rivet finding and regions of interest (paper section V.C.1.b).

Rivets are the only objects on the skin with circular edges. All edges are found (edge points linked through
8-neighbours as for cracks), edges shorter than a minimum
length are dropped, a circle is fitted to each remaining edge and those that fit badly (or whose radius is
not a rivet's) are dropped; arcs whose centres lie within a radius of each other are one rivet, whose centre
is the pixel-weighted mean of its arcs' fitted centres (unlike the centroid of the pixels themselves, it is not
pulled toward the side of the head whose arc was seen).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from iiw.pipelines.detect.iiw.wavelets import WaveletScale, edge_points, link_edges
from iiw.pipelines.detect.types import Rivet

# An arc must span at least this much of its circle: a short gentle curve fits a circle too, any circle.
_MIN_ARC_SPAN_RAD = np.pi / 2
_NOISE_MULTIPLE = 3.0


@dataclass(frozen=True)
class Arcs:
    """Circles fitted to the edges that passed: (K,) centre x, y, radius, RMS fit error (px) and pixel counts."""

    x: np.ndarray
    y: np.ndarray
    radius: np.ndarray
    error: np.ndarray
    pixels: np.ndarray


def fit_circles(labels: np.ndarray, count: int) -> Arcs:
    """Least-squares (Kasa) circle through the pixels of each labelled edge 1..count, all edges at once.

    Solves x^2 + y^2 + D x + E y + F = 0 per edge from its pixel moments; the error is the RMS distance of
    the edge's pixels from the circle. Index i of the result is label i + 1.
    """
    ys, xs = np.nonzero(labels)
    ids = labels[ys, xs].astype(np.int64) - 1
    x, y = xs.astype(np.float64), ys.astype(np.float64)
    # Moments about each edge's own mean keep the normal equations well conditioned.
    n = np.bincount(ids, minlength=count).astype(np.float64)
    safe_n = np.maximum(n, 1.0)
    mx = np.bincount(ids, x, minlength=count) / safe_n
    my = np.bincount(ids, y, minlength=count) / safe_n
    u, v = x - mx[ids], y - my[ids]
    z = u * u + v * v

    def moment(values: np.ndarray) -> np.ndarray:
        return np.bincount(ids, values, minlength=count)

    suu, svv, suv = moment(u * u), moment(v * v), moment(u * v)
    suz, svz, sz = moment(u * z), moment(v * z), moment(z)
    su, sv = moment(u), moment(v)
    a = np.stack([np.stack([suu, suv, su], -1), np.stack([suv, svv, sv], -1), np.stack([su, sv, n], -1)], -2)
    b = -np.stack([suz, svz, sz], -1)
    # A straight edge makes the system singular; a tiny ridge keeps it solvable and sends its radius to infinity.
    a += np.eye(3)[None] * 1e-9
    d, e, f = np.linalg.solve(a, b[..., None])[..., 0].T
    cu, cv = -d / 2, -e / 2
    radius = np.sqrt(np.maximum(cu * cu + cv * cv - f, 0.0))
    residual = np.hypot(u - cu[ids], v - cv[ids]) - radius[ids]
    error = np.sqrt(np.bincount(ids, residual * residual, minlength=count) / safe_n)
    return Arcs(mx + cu, my + cv, radius, error, n.astype(np.int64))


def _arc_span(labels: np.ndarray, arcs: Arcs) -> np.ndarray:
    """(K,) radians of its circle each edge covers, from the angles of its pixels about the fitted centre (16 bins)."""
    ys, xs = np.nonzero(labels)
    ids = labels[ys, xs].astype(np.int64) - 1
    theta = np.arctan2(ys - arcs.y[ids], xs - arcs.x[ids])
    bins = np.floor((theta + np.pi) / (2 * np.pi) * 16).astype(np.int64) % 16
    occupied = np.zeros((len(arcs.x), 16), dtype=bool)
    occupied[ids, bins] = True
    return occupied.sum(axis=1) * (2 * np.pi / 16)


def find_rivets(
    scale: WaveletScale,
    *,
    min_edge_length_px: float,
    max_arc_fit_error_px: float,
    min_radius_px: float,
    max_radius_px: float,
    percentile: float,
    max_link_angle_deg: float,
) -> list[Rivet]:
    """Rivets in one wavelet scale of an image (scale 2 in the detector), sorted by centre (y, then x).

    percentile: the magnitude histogram threshold for the edge points (see wavelets.edge_points).
    max_link_angle_deg: edge points join one edge when their angles differ by less; it keeps a head's rim
    (dark to bright) apart from the groove around it (bright to dark), which lie side by side.
    """
    points = edge_points(scale, percentile=percentile)
    # A rivet's rim is among the strongest edges in view; on bare paint the percentile falls to the noise, whose
    # maxima close into tiny rings, so the rim must also clear a few times the median magnitude (the noise).
    points &= scale.magnitude > _NOISE_MULTIPLE * float(np.median(scale.magnitude))
    labels, count = link_edges(points, scale.angle, max_angle_deg=max_link_angle_deg)
    if count <= 0:
        return []
    arcs = fit_circles(labels, count)
    keep = (
        (arcs.pixels >= min_edge_length_px)
        & (arcs.error <= max_arc_fit_error_px)
        & (arcs.radius >= min_radius_px)
        & (arcs.radius <= max_radius_px)
    )
    kept = np.flatnonzero(keep)
    if len(kept) == 0:
        return []
    remap = np.zeros(count + 1, dtype=np.int32)
    remap[kept + 1] = np.arange(1, len(kept) + 1)
    subset = Arcs(arcs.x[kept], arcs.y[kept], arcs.radius[kept], arcs.error[kept], arcs.pixels[kept])
    spans = _arc_span(remap[labels], subset)
    good = spans >= _MIN_ARC_SPAN_RAD
    subset = Arcs(*(field[good] for field in (subset.x, subset.y, subset.radius, subset.error, subset.pixels)))
    return group_arcs(subset)


def group_arcs(arcs: Arcs) -> list[Rivet]:
    """One Rivet per group of arcs whose centres lie within the larger of their radii of each other."""
    k = len(arcs.x)
    if k == 0:
        return []
    dx = arcs.x[:, None] - arcs.x[None, :]
    dy = arcs.y[:, None] - arcs.y[None, :]
    near = np.hypot(dx, dy) <= np.maximum(arcs.radius[:, None], arcs.radius[None, :])
    rows, columns = np.nonzero(near)
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, columns)), shape=(k, k))
    group_count, groups = connected_components(graph, directed=False)
    weight = arcs.pixels.astype(np.float64)
    total = np.bincount(groups, weight, minlength=group_count)
    cx = np.bincount(groups, weight * arcs.x, minlength=group_count) / total
    cy = np.bincount(groups, weight * arcs.y, minlength=group_count) / total
    radius = np.bincount(groups, weight * arcs.radius, minlength=group_count) / total
    members = np.bincount(groups, minlength=group_count)
    rivets = [
        Rivet(float(cx[g]), float(cy[g]), float(radius[g]), int(members[g]), int(total[g])) for g in range(group_count)
    ]
    return sorted(rivets, key=lambda r: (r.y, r.x))


def regions_of_interest(rivets: list[Rivet], shape: tuple[int, int], *, offset_px: float) -> np.ndarray:
    """(H, W) bool union of the squares of +-offset_px around each rivet centre, clipped to the image."""
    height, width = shape
    region = np.zeros(shape, dtype=bool)
    for rivet in rivets:
        x0, x1 = max(0, int(np.floor(rivet.x - offset_px))), min(width, int(np.ceil(rivet.x + offset_px)) + 1)
        y0, y1 = max(0, int(np.floor(rivet.y - offset_px))), min(height, int(np.ceil(rivet.y + offset_px)) + 1)
        region[y0:y1, x0:x1] = True
    return region
