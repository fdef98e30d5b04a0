"""Scoring located findings against ground truth, shared by the tests and the benchmarks."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from iiw.pipelines.frames import CameraModel
from iiw.pipelines.fusion.lines import nearest_on_line
from iiw.pipelines.geometry.poses import transform_points


@dataclass(frozen=True)
class LocalizationScore:
    """truth_matched: (T,) bool, which true defects found a finding; offsets_m: (M, 3) finding minus truth,
    metres, one row per match; unmatched_findings: findings left over (false alarms or duplicates); pairs:
    (finding index, truth index) of each match, in the order of offsets_m."""

    truth_matched: np.ndarray
    offsets_m: np.ndarray
    unmatched_findings: int
    pairs: tuple[tuple[int, int], ...] = ()

    @property
    def truth_count(self) -> int:
        return len(self.truth_matched)

    @property
    def matched(self) -> int:
        return len(self.offsets_m)

    @property
    def errors_m(self) -> np.ndarray:
        """(M,) 3D distance of each match in metres."""
        return np.linalg.norm(self.offsets_m, axis=1)

    @property
    def rmse_xyz_m(self) -> np.ndarray:
        """(3,) root-mean-square error per world axis over the matches, metres (NaN without a match)."""
        if not self.matched:
            return np.full(3, np.nan)
        return np.sqrt(np.mean(np.square(self.offsets_m), axis=0))

    @property
    def recall(self) -> float:
        return self.matched / self.truth_count if self.truth_count else 0.0

    @property
    def mean_error_m(self) -> float:
        return float(np.mean(self.errors_m)) if self.matched else float("nan")


def visible_defects(
    defects: Sequence[dict], *, camera: CameraModel, camera_to_world: Sequence[np.ndarray], min_frames: int = 1
) -> list[dict]:
    """The defects whose whole polyline projects inside the image, in front of the camera, in at least `min_frames`
    frames. defects: ground-truth records with a "polyline" of world points (metres)."""
    world_to_camera = [np.linalg.inv(pose) for pose in camera_to_world]
    shown = []
    for defect in defects:
        points = np.asarray(defect["polyline"], dtype=np.float64)
        frames_seen = 0
        for transform in world_to_camera:
            p = transform_points(transform, points)
            if np.any(p[:, 2] <= 0):
                continue
            u = camera.fx * p[:, 0] / p[:, 2] + camera.cx
            v = camera.fy * p[:, 1] / p[:, 2] + camera.cy
            if np.all((u >= 0) & (u <= camera.width - 1) & (v >= 0) & (v <= camera.height - 1)):
                frames_seen += 1
        if frames_seen >= min_frames:
            shown.append(defect)
    return shown


def score_localization(
    findings: Sequence[Sequence[float]] | np.ndarray, truths: Sequence[Sequence[float]], *, gate_m: float = 0.15
) -> LocalizationScore:
    """Match findings to true positions one-to-one, closest pairs first, accepting pairs within `gate_m` metres."""
    f = np.asarray(findings, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(truths, dtype=np.float64).reshape(-1, 3)
    distances = (
        np.linalg.norm(f[:, None, :] - t[None, :, :], axis=2) if len(f) and len(t) else np.zeros((len(f), len(t)))
    )
    used_f, used_t, offsets, pairs = set(), set(), [], []
    for flat in np.argsort(distances, axis=None):
        i, j = (int(k) for k in np.unravel_index(flat, distances.shape))
        if distances[i, j] > gate_m:
            break
        if i in used_f or j in used_t:
            continue
        used_f.add(i)
        used_t.add(j)
        offsets.append(f[i] - t[j])
        pairs.append((i, j))
    matched = np.zeros(len(t), dtype=bool)
    matched[list(used_t)] = True
    return LocalizationScore(matched, np.reshape(offsets, (-1, 3)), len(f) - len(used_f), tuple(pairs))


# What a finding that is no crack can lie on, in the order a tie is settled: "background" is off the panel (beyond
# its edge or well off its plane), "nothing" is on the panel but near none of the others.
FALSE_FINDING_CAUSES = ("seam", "scratch", "paint-chip", "rivet", "edge", "background", "nothing")
# Why a crack in view went unreported, in the order a tie is settled: "merged" has a reported finding on its line
# that was matched to another crack or lies beyond the gate from its midpoint (two cracks reported as one, or a
# crack taken into something longer); "weak evidence" has a finding on its line below the reporting threshold;
# "never detected" has none at all, reported or not.
MISS_CAUSES = ("merged", "weak evidence", "never detected")
# A finding further than this from the panel's plane lies on whatever is behind the panel.
_OFF_PANEL_M = 0.05


@dataclass(frozen=True)
class FindingsScore:
    """Findings of one flight scored against its ground truth.

    cracks_shown: cracks wholly in view in some frame (the ones a finding is expected for). matched: one-to-one
    matches (finding index, index into the shown cracks). offsets_m: (M, 3) finding minus crack midpoint per
    match. duplicates: extra findings on a shown crack's line. partial: findings on a crack never wholly in
    view (neither credited nor counted false). false_by_cause: false findings by what they lie on
    (FALSE_FINDING_CAUSES). length_errors: (found - true) / true length of each matched crack longer than the
    length threshold whose finding has a length.
    """

    cracks_shown: int
    matched: tuple[tuple[int, int], ...]
    offsets_m: np.ndarray
    duplicates: int
    partial: int
    false_by_cause: dict[str, int]
    length_errors: tuple[float, ...]

    @property
    def false_findings(self) -> int:
        return sum(self.false_by_cause.values())

    @property
    def scored_findings(self) -> int:
        """Findings that count for precision: matches, duplicates and false findings."""
        return len(self.matched) + self.duplicates + self.false_findings

    @property
    def precision(self) -> float:
        """Matched findings over scored findings (a duplicate counts against it); NaN without findings."""
        return len(self.matched) / self.scored_findings if self.scored_findings else float("nan")

    @property
    def recall(self) -> float:
        return len(self.matched) / self.cracks_shown if self.cracks_shown else float("nan")

    @property
    def errors_m(self) -> np.ndarray:
        return np.linalg.norm(self.offsets_m, axis=1)


def score_findings(
    positions: Sequence[Sequence[float]],
    lengths_mm: Sequence[float | None],
    *,
    ground_truth: dict,
    shown: Sequence[dict],
    gate_m: float = 0.15,
    on_line_m: float = 0.02,
    min_length_mm: float = 20.0,
) -> FindingsScore:
    """Score findings at (N, 3) world `positions` (metres; lengths_mm: their lengths, None where unknown).

    Findings are matched one-to-one to the `shown` cracks (ground-truth records) within gate_m, closest first.
    A finding left over within on_line_m of a crack's line is a duplicate (or partial, for a crack never wholly
    in view); any other is false, put down to the nearest seam, scratch, paint chip, rivet head or panel edge of
    `ground_truth` (its "defects", "rivets" and "non_defects") within on_line_m, else to nothing.
    """
    points = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    score = score_localization(points, [d["position"] for d in shown], gate_m=gate_m)
    taken = {i for i, _ in score.pairs}
    length_errors = []
    for i, j in score.pairs:
        true_length = shown[j]["length_mm"]
        if true_length > min_length_mm and lengths_mm[i] is not None:
            length_errors.append((lengths_mm[i] - true_length) / true_length)
    cracks = [d for d in ground_truth["defects"] if d["kind"] == "crack"]
    shown_ids = {d["id"] for d in shown}
    duplicates = partial = 0
    causes = dict.fromkeys(FALSE_FINDING_CAUSES, 0)
    for i, point in enumerate(points):
        if i in taken:
            continue
        near = [(_distance_to_polyline(point, d["polyline"]), d["id"]) for d in cracks]
        distance, crack_id = min(near, default=(np.inf, None))
        if distance <= on_line_m:
            if crack_id in shown_ids:
                duplicates += 1
            else:
                partial += 1
            continue
        causes[_false_cause(point, ground_truth, on_line_m)] += 1
    return FindingsScore(
        cracks_shown=len(shown),
        matched=score.pairs,
        offsets_m=score.offsets_m,
        duplicates=duplicates,
        partial=partial,
        false_by_cause=causes,
        length_errors=tuple(float(e) for e in length_errors),
    )


def missed_causes(
    shown: Sequence[dict],
    *,
    matched: Sequence[int],
    reported: Sequence[Sequence[float]] | np.ndarray,
    weak: Sequence[Sequence[float]] | np.ndarray,
    on_line_m: float = 0.02,
) -> dict[int, str]:
    """The MISS_CAUSES of each `shown` crack (ground-truth records) whose index is not in `matched`, by index.

    reported, weak: (N, 3) and (W, 3) world positions (metres) of the reported findings and of those below the
    reporting threshold; a finding lies on a crack's line within on_line_m of it."""
    reported_points = np.asarray(reported, dtype=np.float64).reshape(-1, 3)
    weak_points = np.asarray(weak, dtype=np.float64).reshape(-1, 3)

    def any_on(points: np.ndarray, polyline: Sequence[Sequence[float]]) -> bool:
        return any(_distance_to_polyline(point, polyline) <= on_line_m for point in points)

    causes = {}
    for index in sorted(set(range(len(shown))) - set(matched)):
        line = shown[index]["polyline"]
        if any_on(reported_points, line):
            causes[index] = "merged"
        elif any_on(weak_points, line):
            causes[index] = "weak evidence"
        else:
            causes[index] = "never detected"
    return causes


def _false_cause(point: np.ndarray, ground_truth: dict, within_m: float) -> str:
    """What the ground truth has within within_m of a false finding at `point`, nearest first."""
    candidates = []
    for record in ground_truth.get("non_defects", []):
        candidates.append((_distance_to_polyline(point, record["polyline"]), record["kind"]))
    for record in ground_truth["defects"]:
        if record["kind"] != "crack":
            candidates.append((_distance_to_polyline(point, record["polyline"]), record["kind"]))
    rivets = np.array([r["position"] for r in ground_truth.get("rivets", [])]).reshape(-1, 3)
    if len(rivets):
        rim = ground_truth.get("rivet_radius_mm", 0.0) / 1000
        candidates.append((max(float(np.linalg.norm(rivets - point, axis=1).min()) - rim, 0.0), "rivet"))
    near = [(d, FALSE_FINDING_CAUSES.index(kind)) for d, kind in candidates if d <= within_m]
    if near:
        return FALSE_FINDING_CAUSES[min(near)[1]]
    return "background" if _off_panel(point, ground_truth) else "nothing"


def _off_panel(point: np.ndarray, ground_truth: dict) -> bool:
    """Whether a point lies off the panel: outside the outline its "edge" records draw, or off its plane (the
    plane x = const of a sample panel, taken from the rivets)."""
    edges = [np.asarray(r["polyline"]) for r in ground_truth.get("non_defects", []) if r["kind"] == "edge"]
    if edges:
        corners = np.concatenate(edges)
        if np.any(point[1:] < corners[:, 1:].min(axis=0)) or np.any(point[1:] > corners[:, 1:].max(axis=0)):
            return True
    rivets = np.array([r["position"] for r in ground_truth.get("rivets", [])]).reshape(-1, 3)
    return bool(len(rivets)) and abs(point[0] - float(np.median(rivets[:, 0]))) > _OFF_PANEL_M


def _distance_to_polyline(point: np.ndarray, polyline: Sequence[Sequence[float]]) -> float:
    """Distance in metres from a (3,) point to the nearest segment of an (M, 3) polyline."""
    return float(nearest_on_line(point[None], np.asarray(polyline, dtype=np.float64).reshape(-1, 3))[0][0])
