"""Scoring a detector's crack pixels against a ground-truth mask, shared by the tests and the benchmarks."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


def within(mask: np.ndarray, pixels: int) -> np.ndarray:
    """(H, W) bool: the pixels within `pixels` (Chebyshev distance) of a True pixel of `mask`."""
    size = 2 * pixels + 1
    return cv2.dilate(mask.astype(np.uint8), np.ones((size, size), np.uint8)).astype(bool)


@dataclass
class PixelScore:
    """Pixel counts accumulated over images: reported pixels near the truth, and true pixels near a report."""

    reported: int = 0
    reported_near_truth: int = 0
    truth: int = 0
    truth_near_reported: int = 0

    def add(self, predicted: np.ndarray, expected: np.ndarray, *, tolerance_px: int = 2) -> None:
        """Count one image: predicted and expected are (H, W) bool crack masks."""
        self.reported += int(predicted.sum())
        self.reported_near_truth += int((predicted & within(expected, tolerance_px)).sum())
        self.truth += int(expected.sum())
        self.truth_near_reported += int((expected & within(predicted, tolerance_px)).sum())

    @property
    def precision(self) -> float:
        return self.reported_near_truth / self.reported if self.reported else 0.0

    @property
    def recall(self) -> float:
        return self.truth_near_reported / self.truth if self.truth else 0.0
