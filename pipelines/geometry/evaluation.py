"""Scoring located findings against ground truth, shared by the tests and the benchmarks."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.poses import transform_points


@dataclass(frozen=True)
class LocalizationScore:
    """truth_matched: (T,) bool, which true defects found a finding; offsets_m: (M, 3) finding minus truth,
    metres, one row per match; unmatched_findings: findings left over (false alarms or duplicates)."""

    truth_matched: np.ndarray
    offsets_m: np.ndarray
    unmatched_findings: int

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
    findings: Sequence[Sequence[float]], truths: Sequence[Sequence[float]], *, gate_m: float = 0.15
) -> LocalizationScore:
    """Match findings to true positions one-to-one, closest pairs first, accepting pairs within `gate_m` metres."""
    f = np.asarray(findings, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(truths, dtype=np.float64).reshape(-1, 3)
    distances = (
        np.linalg.norm(f[:, None, :] - t[None, :, :], axis=2) if len(f) and len(t) else np.zeros((len(f), len(t)))
    )
    used_f, used_t, offsets = set(), set(), []
    for flat in np.argsort(distances, axis=None):
        i, j = np.unravel_index(flat, distances.shape)
        if distances[i, j] > gate_m:
            break
        if i in used_f or j in used_t:
            continue
        used_f.add(i)
        used_t.add(j)
        offsets.append(f[i] - t[j])
    matched = np.zeros(len(t), dtype=bool)
    matched[list(used_t)] = True
    return LocalizationScore(matched, np.reshape(offsets, (-1, 3)), len(f) - len(used_f))
