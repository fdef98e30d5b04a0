"""Per-class AP50, precision and recall on a case worked out by hand."""

import numpy as np
import pytest

from iiw.pipelines.detect.box_evaluation import BoxScorer, box_iou


def test_iou_of_known_boxes():
    iou = box_iou(np.array([[0, 0, 10, 10]]), np.array([[1, 1, 11, 11], [5, 0, 15, 10], [20, 20, 30, 30]]))
    np.testing.assert_allclose(iou[0], [81 / 119, 50 / 150, 0.0])


def test_ap_precision_and_recall_by_hand():
    scorer = BoxScorer(num_classes=2, operating_confidence=0.65)
    # Image 1: one labelled crack; a hit (0.9) and a miss far away (0.8).
    scorer.add(
        np.array([[0, 0, 10, 10], [50, 50, 60, 60]]),
        np.array([0.9, 0.8]),
        np.array([0, 0]),
        np.array([[0, 0, 10, 10]]),
        np.array([0]),
    )
    # Image 2: two labelled cracks; a hit at IoU 0.68 (0.7), a duplicate of the same crack (0.6, a false
    # positive because that crack is taken) and a detection of class 1 where there is none.
    scorer.add(
        np.array([[1, 1, 11, 11], [0, 0, 10, 10], [20, 20, 30, 30]]),
        np.array([0.7, 0.6, 0.9]),
        np.array([0, 0, 1]),
        np.array([[0, 0, 10, 10], [20, 20, 30, 30]]),
        np.array([0, 0]),
    )
    crack, other = scorer.score()
    # Ranked: TP, FP, TP, FP of 3 labelled: precision 1, 1/2, 2/3, 1/2 at recall 1/3, 1/3, 2/3, 2/3.
    # Monotone precision: 1 up to recall 1/3, then 2/3 up to 2/3: AP = 1/3 * 1 + 1/3 * 2/3 = 5/9.
    assert crack.labelled == 3 and crack.ap == pytest.approx(5 / 9)
    # At confidence >= 0.65 the detections are 0.9 (TP), 0.8 (FP), 0.7 (TP).
    assert crack.precision == pytest.approx(2 / 3) and crack.recall == pytest.approx(2 / 3)
    assert other.labelled == 0 and other.ap == 0.0 and other.precision == 0.0
