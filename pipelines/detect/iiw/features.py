"""Feature vectors of the scale-1 edges (paper section V.C.1.e), and the extended set of the better classifier.

Magnitudes are divided by their scale's histogram threshold, so a feature reads the same whatever the
exposure and contrast of the photo (the paper worked on one camera under one light and needed no such care).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from iiw.pipelines.detect.iiw.propagation import Propagation
from iiw.pipelines.detect.iiw.wavelets import WaveletScale

PAPER_FEATURES = (
    "mean_magnitude",
    "propagation_depth",
    "linked_magnitude",
    "sign_sum_wx",
    "sign_sum_wy",
    "pixel_count",
)
EXTENDED_FEATURES = PAPER_FEATURES + (
    "line_depth",
    "coarse_to_fine_ratio",
    "log_pixel_count",
    "log_extent",
    "fill_ratio",
    "surface_level",
    "dark_side_level",
    "orientation_coherence",
)

# Across the edge, the dark side is sampled this far in (inside a crack) and this far out (beyond it), and the
# bright side this far out, in pixels along the gradient.
_INSIDE_PX, _BEYOND_PX, _BRIGHT_PX = 1.5, 5.0, 2.0
_SURFACE_WINDOW_PX = 15


@dataclass(frozen=True)
class EdgeSet:
    """The scale-1 edges of an image: labels (H, W) int32 (1..count, 0 off edges) and their count."""

    labels: np.ndarray
    count: int


def _per_edge_mean(labels: np.ndarray, count: int, values: np.ndarray) -> np.ndarray:
    ids = labels[labels > 0]
    sums = np.bincount(ids, values, minlength=count + 1)
    return sums / np.maximum(np.bincount(ids, minlength=count + 1), 1)


def surface_brightness(grey: np.ndarray) -> np.ndarray:
    """(H, W) float32 local surface brightness: the median over a window wider than any crack, floored at 1."""
    level = cv2.medianBlur(np.clip(grey + 0.5, 0, 255).astype(np.uint8), _SURFACE_WINDOW_PX).astype(np.float32)
    return np.maximum(level, 1.0)


def line_depth_map(grey: np.ndarray, scale: WaveletScale, surface: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two (H, W) float32 maps: how much darker than the surface on both sides the pixel just inside the dark side
    is, as a fraction of the surface brightness (a thin dark line's edge: > 0; a step or a bright line's edge:
    ~0), and that pixel's brightness as a fraction of the surface brightness."""
    height, width = grey.shape
    smooth = cv2.GaussianBlur(grey, (0, 0), 0.8)
    norm = np.maximum(scale.magnitude, 1e-6)
    nx, ny = scale.wx / norm, scale.wy / norm
    columns, rows = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))

    def sample(distance: float) -> np.ndarray:
        return cv2.remap(
            smooth, columns + distance * nx, rows + distance * ny, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
        )

    inside, beyond, bright = sample(-_INSIDE_PX), sample(-_BEYOND_PX), sample(_BRIGHT_PX)
    return (np.minimum(beyond, bright) - inside) / surface, inside / surface


def edge_features(
    edges: EdgeSet,
    scales: list[WaveletScale],
    thresholds: list[float],
    propagation: Propagation,
    coarse_labels: list[np.ndarray],
    *,
    grey: np.ndarray,
    extended: bool,
) -> np.ndarray:
    """(count, F) float64 feature vectors, row i for edge label i + 1, columns PAPER_FEATURES (or EXTENDED_FEATURES).

    scales: the wavelet scales 1, 2, 4; thresholds: their histogram thresholds; coarse_labels: the edge labels at
    scales 2 and 4 that `propagation` links into; grey: (H, W) float32 image.
    """
    labels, count = edges.labels, edges.count
    if count == 0:
        return np.zeros((0, len(EXTENDED_FEATURES if extended else PAPER_FEATURES)))
    one, two, four = scales
    mean_m1 = _per_edge_mean(labels, count, one.magnitude[labels > 0])[1:] / thresholds[0]
    linked = np.zeros(count)
    linked_scales = np.zeros(count)
    for scale, threshold, coarse, link in (
        (two, thresholds[1], coarse_labels[0], propagation.at_scale_2),
        (four, thresholds[2], coarse_labels[1], propagation.at_scale_4),
    ):
        coarse_count = int(coarse.max())
        coarse_mean = _per_edge_mean(coarse, coarse_count, scale.magnitude[coarse > 0]) / threshold
        has = link[1:] > 0
        linked[has] += coarse_mean[link[1:][has]]
        linked_scales += has
    linked = np.where(linked_scales > 0, linked / np.maximum(linked_scales, 1), 0.0)
    on = labels > 0
    ids = labels[on]
    sum_wx = np.bincount(ids, one.wx[on], minlength=count + 1)[1:]
    sum_wy = np.bincount(ids, one.wy[on], minlength=count + 1)[1:]
    pixels = np.bincount(ids, minlength=count + 1)[1:].astype(np.float64)
    columns = [mean_m1, propagation.depth[1:].astype(np.float64), linked, np.sign(sum_wx), np.sign(sum_wy), pixels]
    if extended:
        surface = surface_brightness(grey)
        depth_map, dark_map = line_depth_map(grey, one, surface)
        depth = _per_edge_mean(labels, count, depth_map[on])[1:]
        dark = _per_edge_mean(labels, count, dark_map[on])[1:]
        # |mean of e^(2i angle)|: 1 for an edge that keeps one orientation, near 0 for a tangle of texture.
        doubled = 2.0 * one.angle[on]
        coherence = np.hypot(
            _per_edge_mean(labels, count, np.cos(doubled))[1:], _per_edge_mean(labels, count, np.sin(doubled))[1:]
        )
        ratio = _per_edge_mean(labels, count, four.magnitude[on])[1:] / np.maximum(
            _per_edge_mean(labels, count, one.magnitude[on])[1:], 1e-6
        )
        ys, xs = np.nonzero(on)
        order = np.argsort(ids, kind="stable")
        starts = np.searchsorted(ids[order], np.arange(1, count + 1))
        extent = np.zeros(count)
        for axis in (xs[order], ys[order]):
            extent += (np.maximum.reduceat(axis, starts) - np.minimum.reduceat(axis, starts) + 1.0) ** 2
        extent = np.sqrt(extent)
        level = _per_edge_mean(labels, count, surface[on])[1:] / max(float(np.median(surface)), 1.0)
        columns += [depth, ratio, np.log1p(pixels), np.log1p(extent), extent / pixels, level, dark, coherence]
    return np.column_stack(columns)
