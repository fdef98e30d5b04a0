"""Light-sweep reasoning: cracks from scratches (paper section V.C.1.a).

Under low-angle light swung around a spot (the inspector's flashlight, CIMP's rotating lamp), light falls into a
crack and never comes back, whatever the direction: a crack pixel is about as dark in every image of the sweep
as its median, give or take the lamp's fall-off. A scratch's polished walls mirror the light back when it comes
from across the scratch: in some image its pixels shine several times brighter than their median. So a line is
a scratch when, close to it, the brightest image outshines the median image by more than a glint ratio.
"""

from __future__ import annotations

import cv2
import numpy as np

# A line's reported pixels sit on its edges, which may lie on the paint beside a scratch: the glint is looked
# for this many pixels around them.
_REACH_PX = 2
# The glint of a line is this quantile of its pixels' glint: a scratch glints along much of its length, a crack
# crossing a stray bright speck does not.
_GLINT_QUANTILE = 0.8


def glint_map(stack: np.ndarray) -> np.ndarray:
    """(H, W) float32: brightest over median brightness of each pixel across an (N, H, W) float32 grey stack."""
    return (stack.max(axis=0) / np.maximum(np.median(stack, axis=0), 1.0)).astype(np.float32)


def line_glints(stack: np.ndarray, labels: np.ndarray, count: int) -> np.ndarray:
    """(count,) glint of each labelled line (labels 1..count in an (H, W) int image): the _GLINT_QUANTILE of the
    glint map over the line's pixels and those within _REACH_PX of them."""
    size = 2 * _REACH_PX + 1
    reach = cv2.dilate(labels.astype(np.float32), np.ones((size, size), np.uint8)).astype(np.int64)
    glint = glint_map(stack)
    ids, values = reach[reach > 0], glint[reach > 0]
    order = np.lexsort((values, ids))
    ids, values = ids[order], values[order]
    starts = np.searchsorted(ids, np.arange(1, count + 1))
    ends = np.searchsorted(ids, np.arange(1, count + 1), side="right")
    picks = np.clip(starts + (_GLINT_QUANTILE * (ends - starts - 1)).astype(np.int64), 0, max(len(values) - 1, 0))
    return np.where(ends > starts, values[picks] if len(values) else 1.0, 1.0)


def scratches(stack: np.ndarray, labels: np.ndarray, count: int, *, glint_ratio: float) -> np.ndarray:
    """(count,) bool: which labelled lines glint by more than `glint_ratio` over the sweep.

    A single image (N = 1) is no sweep and calls nothing a scratch.
    """
    if len(stack) < 2 or count == 0:
        return np.zeros(count, dtype=bool)
    return line_glints(stack, labels, count) > glint_ratio
