"""Coarse-to-fine edge linking and propagation depth (paper section V.C.1.d).

An edge of an object that is large appears at every scale; one of a small object (a crack) fades out of the
coarser scales. Each edge is traced across scales: an edge at one scale is linked to the edge at the next
coarser scale that lies within a search neighbourhood of most of its pixels with a compatible angle. The
propagation depth of a scale-1 edge is the number of scales its chain of links reaches (1 to 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iiw.pipelines.detect.iiw.wavelets import angle_difference

# An edge is linked to a coarser one when at least this fraction of its pixels find that edge nearby.
_MIN_SUPPORT = 0.5


def link_to_coarser(
    fine_labels: np.ndarray,
    fine_count: int,
    fine_angle: np.ndarray,
    coarse_labels: np.ndarray,
    coarse_angle: np.ndarray,
    *,
    radius: int,
    max_angle_deg: float,
) -> np.ndarray:
    """(fine_count + 1,) int: for each fine edge label the coarse edge label it links to, 0 for none (index 0 unused).

    Labels are (H, W) int with 0 off edges; angles (H, W) radians. A fine pixel sees a coarse edge when a pixel
    of it within `radius` (Chebyshev) has an angle within `max_angle_deg` of its own.
    """
    links = np.zeros(fine_count + 1, dtype=np.int64)
    ys, xs = np.nonzero(fine_labels)
    if len(ys) == 0 or not coarse_labels.any():
        return links
    height, width = fine_labels.shape
    limit = np.radians(max_angle_deg)
    pixel_parts, seen_parts = [], []
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            cy, cx = ys + dy, xs + dx
            inside = (cy >= 0) & (cy < height) & (cx >= 0) & (cx < width)
            pixel = np.flatnonzero(inside)
            label = coarse_labels[cy[inside], cx[inside]]
            ok = (label > 0) & (
                angle_difference(fine_angle[ys[pixel], xs[pixel]], coarse_angle[cy[inside], cx[inside]]) < limit
            )
            pixel_parts.append(pixel[ok])
            seen_parts.append(label[ok])
    pixel_ids, seen = np.concatenate(pixel_parts), np.concatenate(seen_parts).astype(np.int64)
    if len(seen) == 0:
        return links
    coarse_total = int(coarse_labels.max()) + 1
    # Each (fine pixel, coarse edge) pair once, then counted per (fine edge, coarse edge).
    pairs = np.unique(pixel_ids * coarse_total + seen)
    fine_of_pair = fine_labels[ys[pairs // coarse_total], xs[pairs // coarse_total]].astype(np.int64)
    keys, support = np.unique(fine_of_pair * coarse_total + pairs % coarse_total, return_counts=True)
    fine, coarse = keys // coarse_total, keys % coarse_total
    # The best-supported coarse edge per fine edge: sort by support, the last write per fine edge wins.
    order = np.argsort(support, kind="stable")
    best_coarse = np.zeros(fine_count + 1, dtype=np.int64)
    best_support = np.zeros(fine_count + 1, dtype=np.int64)
    best_coarse[fine[order]] = coarse[order]
    best_support[fine[order]] = support[order]
    sizes = np.bincount(fine_labels.ravel(), minlength=fine_count + 1)
    linked = best_support >= _MIN_SUPPORT * np.maximum(sizes, 1)
    links[linked] = best_coarse[linked]
    links[0] = 0
    return links


@dataclass(frozen=True)
class Propagation:
    """For each scale-1 edge (index = label, 0 unused): depth 1..3 and the linked edge labels at scales 2 and 4."""

    depth: np.ndarray
    at_scale_2: np.ndarray
    at_scale_4: np.ndarray


def propagation_depth(
    labels: list[np.ndarray],
    counts: list[int],
    angles: list[np.ndarray],
    *,
    max_angle_deg: float,
    radius_per_scale: int = 1,
) -> Propagation:
    """Trace the edges of scales 1, 2, 4 (`labels`, `counts`, `angles` in that order) into each other.

    The search neighbourhood between scale 2^n and 2^(n+1) is 2^n * radius_per_scale pixels, since an edge
    moves further as the smoothing doubles.
    """
    to_2 = link_to_coarser(
        labels[0], counts[0], angles[0], labels[1], angles[1], radius=radius_per_scale, max_angle_deg=max_angle_deg
    )
    to_4 = link_to_coarser(
        labels[1], counts[1], angles[1], labels[2], angles[2], radius=2 * radius_per_scale, max_angle_deg=max_angle_deg
    )
    at_4 = np.where(to_2 > 0, to_4[to_2], 0)
    depth = 1 + (to_2 > 0) + (at_4 > 0)
    return Propagation(depth=depth.astype(np.int64), at_scale_2=to_2, at_scale_4=at_4)
