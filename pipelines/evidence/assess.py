"""The step after fusion: each fused finding's evidence over the flight's frames and its calibrated confidence."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.evidence.calibration import CalibrationModel, load_calibration
from iiw.pipelines.evidence.features import evidence_features
from iiw.pipelines.evidence.visibility import Evidence, FrameView, finding_evidence
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.params import LocalizationParams


@dataclass(frozen=True)
class Assessment:
    """One finding's evidence, its features (FEATURE_NAMES order, (F,) float64) and the calibrated probability
    that it is a real defect. detector_confidence: the most confident of its detections' own scores."""

    evidence: Evidence
    features: np.ndarray
    confidence: float
    detector_confidence: float


def finding_features(
    findings: Sequence,
    *,
    observations: Sequence[Observation],
    frames: Sequence[int],
    views: Sequence[FrameView],
    params: LocalizationParams,
) -> list[tuple[Evidence, np.ndarray]]:
    """The Evidence and features of each finding (FusedCrack or Cluster: anything with members, position,
    length_m and, for the multi-view fusion's, polyline and width_mean_m), in order.

    observations, frames: every fused observation and its frame index (members index both). views: the
    FrameView of every frame of the flight.
    """
    if len(frames) != len(observations):
        raise ParameterError(f"frames has {len(frames)} entries for {len(observations)} observations")
    found = []
    # The structure inspected is the near surface: where the background shows (beyond a panel's edge) it can give
    # more observations than the structure, so not their median but their near quartile.
    flight_range_m = float(np.percentile([o.depth_m for o in observations], 25)) if observations else 1.0
    for finding in findings:
        polyline = getattr(finding, "polyline", None)
        line = np.asarray(finding.position, dtype=np.float64)[None] if polyline is None else np.asarray(polyline)
        evidence = finding_evidence(
            line,
            detected=[frames[m] for m in finding.members],
            views=views,
            width_m=getattr(finding, "width_mean_m", None),
            margin_px=params.view_margin_px,
            min_width_px=params.min_resolved_width_px,
            depth_noise_per_m2=params.depth_noise_per_m2,
        )
        members = [observations[m] for m in finding.members]
        features = evidence_features(
            evidence,
            members=members,
            position=np.asarray(finding.position),
            length_m=finding.length_m,
            flight_range_m=flight_range_m,
        )
        found.append((evidence, features))
    return found


def assess_findings(
    findings: Sequence,
    *,
    observations: Sequence[Observation],
    frames: Sequence[int],
    views: Sequence[FrameView],
    params: LocalizationParams,
    model: CalibrationModel | None = None,
) -> list[Assessment]:
    """The Assessment of each finding, in order (arguments: finding_features). model: the calibration (default:
    the shipped one)."""
    model = model or load_calibration()
    assessed = finding_features(findings, observations=observations, frames=frames, views=views, params=params)
    return [
        Assessment(
            evidence=evidence,
            features=features,
            confidence=float(model.probability(features)),
            detector_confidence=max(observations[m].confidence for m in finding.members),
        )
        for finding, (evidence, features) in zip(findings, assessed, strict=True)
    ]
