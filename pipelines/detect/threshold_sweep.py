"""ODS and OIS F-measures of a crack-probability map over a set of images, as the crack and edge literature
reports them (CrackForest, DeepCrack; after the BSDS benchmark), with the same tolerant pixel matching as the
2 px pixel F1 (pipelines/detect/evaluation.py).

- ODS (optimal dataset scale): one threshold for the whole set, the one whose pooled precision and recall give
  the best F.
- OIS (optimal image scale): each image at its own best threshold, the counts then pooled into one F.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from iiw.pipelines.detect.evaluation import PixelScore

THRESHOLDS = tuple(round(t, 2) for t in np.arange(0.05, 0.96, 0.05))


def f_measure(score: PixelScore) -> float:
    """Harmonic mean of a score's precision and recall (0 where both are 0)."""
    p, r = score.precision, score.recall
    return 2 * p * r / (p + r) if p + r else 0.0


def _pooled(scores: list[PixelScore]) -> PixelScore:
    total = PixelScore()
    for score in scores:
        total.reported += score.reported
        total.reported_near_truth += score.reported_near_truth
        total.truth += score.truth
        total.truth_near_reported += score.truth_near_reported
    return total


@dataclass
class ThresholdSweep:
    """Per image and threshold, the pixel counts of `probability >= threshold` against the truth."""

    thresholds: tuple[float, ...] = THRESHOLDS
    tolerance_px: int = 2
    _images: list[list[PixelScore]] = field(default_factory=list)

    def add(self, probability: np.ndarray, expected: np.ndarray) -> None:
        """One image: (H, W) float crack probability in 0..1 and its (H, W) bool crack mask."""
        if probability.shape != expected.shape:
            raise ValueError(f"probability {probability.shape} and mask {expected.shape} differ in shape")
        scores = []
        for threshold in self.thresholds:
            score = PixelScore()
            score.add(probability >= threshold, expected, tolerance_px=self.tolerance_px)
            scores.append(score)
        self._images.append(scores)

    def at(self, threshold: float) -> PixelScore:
        """The pooled counts of every image at one of the swept thresholds."""
        index = self.thresholds.index(threshold)
        return _pooled([scores[index] for scores in self._images])

    def ods(self) -> tuple[float, float]:
        """(F, threshold): the best F of one threshold for all images, and that threshold."""
        best = max(self.thresholds, key=lambda t: f_measure(self.at(t)))
        return f_measure(self.at(best)), best

    def ois(self) -> float:
        """F of the counts pooled with each image at its own best threshold. Between thresholds of equal F (an
        image with no crack has F 0 at all of them) the one reporting the fewest false pixels is its best."""
        return f_measure(_pooled([max(scores, key=_best_for_image) for scores in self._images]))


def _best_for_image(score: PixelScore) -> tuple[float, int]:
    return f_measure(score), -(score.reported - score.reported_near_truth)
