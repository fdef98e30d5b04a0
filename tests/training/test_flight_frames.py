"""The sample-flight frames the learned detectors train on: their crack masks lie on the cracks the frames show."""

from __future__ import annotations

import cv2
import numpy as np

from training.iiw_sets import flight_frames


def _crack_contrast(image: np.ndarray, mask: np.ndarray) -> float:
    """Mean grey under the mask minus the mean grey of a ring 3-4 px outside it (cracks are dark: negative)."""
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float64)
    marked = mask.astype(np.uint8)
    near = cv2.dilate(marked, np.ones((5, 5), np.uint8)) > 0
    ring = (cv2.dilate(marked, np.ones((9, 9), np.uint8)) > 0) & ~near
    return float(grey[mask].mean() - grey[ring].mean())


def test_randomised_flight_masks_follow_the_rendered_pose_not_the_recorded_one():
    # Seeds 41 and 42 draw a navigation error: masks drawn from the recorded poses sit 1-3 px off their cracks,
    # only 13-19 grey levels darker than around them, against 40-58 where they lie on the cracks.
    frames = list(flight_frames([41, 42], frames=1, randomised=True))
    assert len(frames) == 4  # line and zigzag of each seed
    for example, _ in frames:
        assert example.cracks.any(), example.name
        assert _crack_contrast(example.image, example.cracks) < -30, example.name
