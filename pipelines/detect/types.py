"""What every detector returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Detection:
    """One flagged defect in one image.

    kind: class name ('crack', ...). confidence: 0..1.
    bbox: (x0, y0, x1, y1) integer pixels, x1 and y1 exclusive.
    mask: (y1 - y0, x1 - x0) bool, True on the defect's pixels inside the box.
    """

    kind: str
    confidence: float
    bbox: tuple[int, int, int, int]
    mask: np.ndarray

    def full_mask(self, height: int, width: int) -> np.ndarray:
        """(height, width) bool mask of the defect in image coordinates."""
        out = np.zeros((height, width), dtype=bool)
        x0, y0, x1, y1 = self.bbox
        out[y0:y1, x0:x1] = self.mask
        return out


@dataclass(frozen=True)
class Rivet:
    """A rivet found in an image: centre (x, y) in pixels, radius in pixels, arcs and edge pixels it was seen by."""

    x: float
    y: float
    radius: float
    arcs: int
    pixels: int


@dataclass(frozen=True)
class DetectorOutput:
    """Everything a detector found in one image (or light sweep), in that image's pixels.

    detections: the defects, sorted by confidence, highest first. rivets: the rivet heads the detector found on
    its way (the IIW detector searches around them), empty for detectors that do not look for rivets.
    """

    detections: tuple[Detection, ...]
    rivets: tuple[Rivet, ...] = ()
