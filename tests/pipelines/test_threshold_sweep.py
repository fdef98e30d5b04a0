"""ODS and OIS F-measures against counts worked out by hand on two 10 x 10 probability maps."""

from __future__ import annotations

import numpy as np
import pytest

from iiw.pipelines.detect.threshold_sweep import ThresholdSweep


def _two_images() -> list[tuple[np.ndarray, np.ndarray]]:
    # A: its 10 crack pixels (column 2) at 0.8, 10 background pixels (column 7) at 0.4.
    truth_a = np.zeros((10, 10), bool)
    truth_a[:, 2] = True
    prob_a = np.zeros((10, 10))
    prob_a[:, 2], prob_a[:, 7] = 0.8, 0.4
    # B: its 10 crack pixels (column 5) faint at 0.3, 5 background pixels (row 0, columns 0-4) at 0.9.
    truth_b = np.zeros((10, 10), bool)
    truth_b[:, 5] = True
    prob_b = np.zeros((10, 10))
    prob_b[:, 5], prob_b[0, :5] = 0.3, 0.9
    return [(prob_a, truth_a), (prob_b, truth_b)]


def test_ods_takes_the_best_shared_threshold_and_ois_each_images_own():
    sweep = ThresholdSweep(thresholds=(0.25, 0.35, 0.6, 0.85), tolerance_px=0)
    for probability, truth in _two_images():
        sweep.add(probability, truth)
    # At 0.25: 35 reported, 20 of them cracks; all 20 crack pixels found: P 4/7, R 1, F 8/11.
    # At 0.35: P 10/25, R 10/20 (F 4/9); at 0.6: P 10/15, R 1/2 (F 4/7); at 0.85: nothing right (F 0).
    f, threshold = sweep.ods()
    assert threshold == 0.25
    assert f == pytest.approx(8 / 11)
    # OIS: A at 0.6 (10 reported, all right, all found), B at 0.25 (15 reported, 10 right, all found):
    # P 20/25, R 20/20, F 8/9.
    assert sweep.ois() == pytest.approx(8 / 9)
    assert sweep.at(0.6).precision == pytest.approx(10 / 15)


def test_an_image_without_cracks_takes_the_threshold_reporting_least():
    sweep = ThresholdSweep(thresholds=(0.25, 0.35, 0.6, 0.85), tolerance_px=0)
    for probability, truth in _two_images():
        sweep.add(probability, truth)
    clean = np.zeros((10, 10))
    clean[4, :] = 0.5  # 10 false pixels up to threshold 0.35, none from 0.6 on
    sweep.add(clean, np.zeros((10, 10), bool))
    assert sweep.ois() == pytest.approx(8 / 9)  # as without the clean image: it adds nothing at 0.6
    # One threshold for all: 0.25 now pays for the clean image's 10 pixels (P 20/45, R 1), still the best.
    assert sweep.ods() == (pytest.approx(8 / 13), 0.25)


def test_pixels_within_the_tolerance_count_as_found():
    truth = np.zeros((20, 20), bool)
    truth[:, 10] = True
    probability = np.zeros((20, 20))
    probability[:, 11] = 0.9  # one pixel beside the true crack
    strict, tolerant = ThresholdSweep(tolerance_px=0), ThresholdSweep(tolerance_px=2)
    strict.add(probability, truth)
    tolerant.add(probability, truth)
    assert strict.ods()[0] == 0.0
    assert tolerant.ods()[0] == pytest.approx(1.0)
    assert tolerant.ois() == pytest.approx(1.0)


def test_a_map_and_mask_of_different_shapes_are_refused():
    with pytest.raises(ValueError, match="differ in shape"):
        ThresholdSweep().add(np.zeros((4, 4)), np.zeros((4, 5), bool))
