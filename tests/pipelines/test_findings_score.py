"""score_findings on a hand-built panel: matches, duplicates, partly seen cracks, false findings by cause."""

from __future__ import annotations

import numpy as np
import pytest

from iiw.pipelines.geometry.evaluation import missed_causes, score_findings

CRACK_A = {"id": 1, "kind": "crack", "polyline": [[1, 0, 1], [1, 0.04, 1]], "position": [1, 0.02, 1], "length_mm": 40}
CRACK_B = {"id": 2, "kind": "crack", "polyline": [[1, 0.5, 1], [1, 0.5, 1.03]], "position": [1, 0.5, 1.015]}
CRACK_B["length_mm"] = 30
HIDDEN = {"id": 3, "kind": "crack", "polyline": [[1, -0.5, 1], [1, -0.5, 1.02]], "position": [1, -0.5, 1.01]}
HIDDEN["length_mm"] = 20
SCRATCH = {"id": 4, "kind": "scratch", "polyline": [[1, 0.3, 1.2], [1, 0.4, 1.2]], "position": [1, 0.35, 1.2]}
TRUTH = {
    "defects": [CRACK_A, CRACK_B, HIDDEN, SCRATCH],
    "rivets": [{"position": [1, -0.3, 1.1]}],
    "rivet_radius_mm": 2.75,
    "non_defects": [
        {"kind": "seam", "polyline": [[1, -1, 0.8], [1, 1, 0.8]], "depth_step_mm": 0},
        {"kind": "edge", "polyline": [[1, -1, 1.4], [1, 1, 1.4]]},
        {"kind": "edge", "polyline": [[1, 1, 0.3], [1, -1, 0.3]]},
    ],
}
FINDINGS = [
    ([1, 0.021, 1.001], 41.0),  # crack A
    ([1, 0.5, 1.015], 20.0),  # crack B
    ([1, 0.035, 1.0], None),  # A again: a duplicate
    ([1, -0.5, 1.01], 19.0),  # the crack never wholly in view
    ([1, 0.2, 0.805], None),  # on the seam
    ([1, -0.3, 1.11], None),  # 10 mm from a rivet's centre
    ([1, 0.35, 1.21], None),  # on the scratch
    ([1, 0.0, 1.395], None),  # on the edge
    ([1, -0.8, 0.5], None),  # on nothing
    ([1, 0.1, 1.5], None),  # above the top edge
    ([3.5, -0.1, 0.9], None),  # on the wall behind the panel
]


def _score(findings):
    return score_findings(
        [p for p, _ in findings], [n for _, n in findings], ground_truth=TRUTH, shown=[CRACK_A, CRACK_B]
    )


def test_hand_built_findings_score_as_counted():
    score = _score(FINDINGS)
    # Closest pairs are matched first: B (0 mm off) before A.
    assert score.cracks_shown == 2 and score.matched == ((1, 1), (0, 0))
    assert score.duplicates == 1 and score.partial == 1 and score.false_findings == 7
    assert score.false_by_cause == {
        "seam": 1,
        "scratch": 1,
        "paint-chip": 0,
        "rivet": 1,
        "edge": 1,
        "background": 2,
        "nothing": 1,
    }
    assert score.precision == pytest.approx(2 / 10) and score.recall == 1.0
    np.testing.assert_allclose(score.offsets_m[1], [0, 0.001, 0.001], atol=1e-12)
    np.testing.assert_allclose(score.errors_m, [0.0, np.sqrt(2) * 0.001], atol=1e-12)
    assert score.length_errors == pytest.approx((-10 / 30, 1 / 40))


def test_a_missed_crack_lowers_recall_and_its_duplicate_becomes_the_match():
    score = _score([FINDINGS[2], *FINDINGS[4:]])
    assert score.matched == ((0, 0),) and score.duplicates == 0 and score.recall == 0.5
    assert score.precision == pytest.approx(1 / 8) and score.length_errors == ()


def test_no_findings():
    score = _score([])
    assert score.recall == 0.0 and np.isnan(score.precision) and score.false_findings == 0


CRACK_C = {"id": 5, "kind": "crack", "polyline": [[1, 0.045, 1], [1, 0.08, 1]], "position": [1, 0.0625, 1]}
CRACK_C["length_mm"] = 35
CRACK_D = {"id": 6, "kind": "crack", "polyline": [[1, 0.7, 1], [1, 0.7, 1.03]], "position": [1, 0.7, 1.015]}
CRACK_D["length_mm"] = 30


def test_each_missed_crack_is_put_down_to_why():
    # A and C lie end to end, 5 mm apart: one finding over both, at A's end next to C, is matched to A (the
    # closer midpoint), so C is missed because it was merged into A's finding. B has only a weak finding on its
    # line; D has none at all, and a weak finding 30 mm off its line is not on it.
    shown = [CRACK_A, CRACK_B, CRACK_C, CRACK_D]
    reported = [[1, 0.04, 1.0]]
    score = score_findings(reported, [80.0], ground_truth={**TRUTH, "defects": shown}, shown=shown)
    assert score.matched == ((0, 0),)
    causes = missed_causes(
        shown, matched=[j for _, j in score.matched], reported=reported, weak=[[1, 0.5, 1.01], [1, 0.73, 1.015]]
    )
    assert causes == {1: "weak evidence", 2: "merged", 3: "never detected"}


def test_a_weak_finding_on_a_crack_with_a_reported_one_leaves_it_merged_not_weak():
    causes = missed_causes([CRACK_A], matched=[], reported=[[1, 0.03, 1.0]], weak=[[1, 0.01, 1.0]])
    assert causes == {0: "merged"}
    assert missed_causes([CRACK_A], matched=[0], reported=[[1, 0.03, 1.0]], weak=[]) == {}
