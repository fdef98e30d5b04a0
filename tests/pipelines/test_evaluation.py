"""Scoring findings against ground truth: numbers worked out by hand."""

from __future__ import annotations

import numpy as np

from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.evaluation import score_localization, visible_defects


def test_matching_is_one_to_one_closest_first_within_the_gate():
    truths = [[0, 0, 0], [1, 0, 0], [5, 5, 5]]
    findings = [[0.03, 0.04, 0.0], [0.0, 0.1, 0.0], [1.0, 0.0, 0.12], [9, 9, 9]]
    score = score_localization(findings, truths, gate_m=0.15)
    # (0,0,0) takes the finding 0.05 away; the one 0.10 away is then left over; (1,0,0) matches at 0.12.
    assert score.truth_count == 3 and score.matched == 2
    assert score.truth_matched.tolist() == [True, True, False]
    assert np.allclose(sorted(score.errors_m), [0.05, 0.12])
    assert score.unmatched_findings == 2
    assert np.isclose(score.recall, 2 / 3)
    assert np.isclose(score.mean_error_m, 0.085)
    assert np.allclose(score.rmse_xyz_m, np.sqrt([0.03**2 / 2, 0.04**2 / 2, 0.12**2 / 2]))


def test_nothing_to_match():
    score = score_localization([], [[0, 0, 0]])
    assert score.matched == 0 and score.recall == 0 and np.isnan(score.mean_error_m)


def test_visible_defects_needs_the_whole_polyline_in_view():
    camera = CameraModel(fx=100, fy=100, cx=50, cy=50, width=101, height=101)
    at_origin = np.eye(4)
    # At z = 1 m the image spans x, y in [-0.5, 0.5] m.
    inside = {"polyline": [[-0.4, 0.0, 1.0], [0.4, 0.0, 1.0]]}
    half_out = {"polyline": [[0.4, 0.0, 1.0], [0.6, 0.0, 1.0]]}
    behind = {"polyline": [[0.0, 0.0, -1.0], [0.1, 0.0, -1.0]]}
    assert visible_defects([inside, half_out, behind], camera=camera, camera_to_world=[at_origin]) == [inside]
    moved = np.eye(4)
    moved[0, 3] = 0.3  # camera 0.3 m to the right: the second defect is now fully in view, the first is not
    assert visible_defects([inside, half_out], camera=camera, camera_to_world=[moved]) == [half_out]
    assert visible_defects([inside, half_out], camera=camera, camera_to_world=[at_origin, moved], min_frames=2) == []
