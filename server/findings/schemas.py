"""What the API says about findings and the detections (observations) fused into them."""

from __future__ import annotations

from datetime import datetime
from typing import Any

import numpy as np
from pydantic import BaseModel, Field

from iiw.server.findings.service import position_sigma_mm, weak_evidence
from iiw.server.models import Detection, Finding


class EvidenceOut(BaseModel):
    """Which frames saw a finding, and which could have (pipelines.evidence): frame indices, in order."""

    frames_in_view: int = Field(description="Frames that could have seen it: those that did and those that missed it.")
    frames_detected: int = Field(description="Frames with a detection fused into it.")
    detected: list[int] = Field(description="The frames that saw it.")
    missed: list[int] = Field(description="In view, unoccluded and resolved, yet no detection of it.")
    occluded: list[int] = Field(description="In view, but the frame's depth disagrees with the crack line there.")
    unresolved: list[int] = Field(description="In view, but too far away for the detector to resolve its width.")


class FindingOut(BaseModel):
    id: int
    flight_id: int
    kind: str
    position: list[float] = Field(description="x, y, z in metres, world frame of the flight's poses.")
    confidence: float = Field(
        description="The calibrated probability that it is a real defect, from its evidence (of findings at 0.8, "
        "about 80 % are real)."
    )
    detector_confidence: float | None = Field(None, description="The most confident of its detections' own scores.")
    weak_evidence: bool = Field(
        False, description="Its confidence is below its run's reporting threshold: listed only on request (all=true)."
    )
    evidence: EvidenceOut | None = Field(
        None, description="Frames that saw it and could have (null for findings stored before evidence was kept)."
    )
    observations: int = Field(description="Number of detections fused into the finding.")
    length_mm: float | None
    length_sigma_mm: float | None = Field(
        None,
        description="1-sigma uncertainty of length_mm: the robust spread of the lengths its views measured "
        "(null from a single view, the ACIS method, or a finding stored before it was kept).",
    )
    covariance: list[list[float]] | None = Field(
        None, description="3x3 covariance of the position, m^2 (IIW localization; null from the ACIS method)."
    )
    position_sigma_mm: list[float] | None = Field(
        None, description="Standard deviation of x, y, z in millimetres: the covariance's diagonal, rooted."
    )
    width_max_mm: float | None = Field(None, description="Widest point across the crack, from mask and depth.")
    width_mean_mm: float | None = Field(None, description="Mean width across the crack.")
    polyline: list[list[float]] | None = Field(
        None, description="The crack's line as [[x, y, z], ...], metres, world frame."
    )
    status: str
    disposition: str | None = Field(description="The inspector's verdict (see /api/review-vocabulary).")
    severity: str | None
    notes: str | None
    version: int = Field(description="Send it back with a review; a review made on an older version gets 409.")
    updated_at: datetime
    run: int = Field(description="The number of the processing run that found it.")
    not_found_again_in: int | None = Field(
        None,
        description="Not found again: the reported run (its number) that did not find this finding of an earlier "
        "reported run, whose list keeps it with its review; null while its own run found it.",
    )

    @classmethod
    def of(cls, finding: Finding) -> FindingOut:
        return cls(
            id=finding.id,
            flight_id=finding.flight_id,
            kind=finding.kind,
            position=[finding.x, finding.y, finding.z],
            confidence=finding.confidence,
            detector_confidence=finding.detector_confidence,
            weak_evidence=weak_evidence(finding),
            evidence=finding.evidence,
            observations=finding.observation_count,
            length_mm=finding.length_mm,
            length_sigma_mm=finding.length_sigma_mm,
            covariance=finding.covariance,
            position_sigma_mm=position_sigma_mm(finding),
            width_max_mm=finding.width_max_mm,
            width_mean_mm=finding.width_mean_mm,
            polyline=finding.polyline,
            status=finding.status,
            disposition=finding.disposition,
            severity=finding.severity,
            notes=finding.notes,
            version=finding.version,
            updated_at=finding.updated_at,
            run=finding.run.number,
            not_found_again_in=finding.not_found_again_in,
        )


class ObservationOut(BaseModel):
    detection_id: int
    frame_index: int
    bbox: tuple[int, int, int, int] = Field(description="x0, y0, x1, y1 in pixels, x1 and y1 exclusive.")
    confidence: float
    position: list[float] | None = Field(description="World position of this observation, metres.")
    length_mm: float | None
    truncated: bool
    detector: str = Field(description="The registered detector that flagged it.")
    params: dict[str, Any] = Field(description="The detector's parameters, exactly as run.")

    @classmethod
    def of(cls, detection: Detection) -> ObservationOut:
        located = detection.x is not None and detection.y is not None and detection.z is not None
        return cls(
            detection_id=detection.id,
            frame_index=detection.frame.index,
            bbox=(detection.x0, detection.y0, detection.x1, detection.y1),
            confidence=detection.confidence,
            position=[detection.x, detection.y, detection.z] if located else None,
            length_mm=detection.length_mm,
            truncated=detection.truncated,
            detector=detection.detector,
            params=detection.params,
        )


class FindingDetail(FindingOut):
    observation_list: list[ObservationOut] = Field(description="The fused detections, in frame order.")
    best_detection_id: int | None = Field(description="The most confident observation.")
    best_frame_index: int | None = Field(description="Frame of the most confident observation.")
    frame_indices: list[int] = Field(description="The frames that saw it, in order.")
    position_spread_mm: list[float] | None = Field(
        description="Per-axis standard deviation (x, y, z, mm) of its observations' positions; None below two."
    )

    @classmethod
    def of_finding(cls, finding: Finding) -> FindingDetail:
        observations = sorted((ObservationOut.of(d) for d in finding.detections), key=lambda o: o.frame_index)
        best = max(observations, key=lambda o: o.confidence, default=None)
        return cls(
            **FindingOut.of(finding).model_dump(),
            observation_list=observations,
            best_detection_id=None if best is None else best.detection_id,
            best_frame_index=None if best is None else best.frame_index,
            frame_indices=sorted({o.frame_index for o in observations}),
            position_spread_mm=_spread_mm([o.position for o in observations if o.position is not None]),
        )


def _spread_mm(positions: list[list[float]]) -> list[float] | None:
    if len(positions) < 2:
        return None
    return [float(v) * 1000.0 for v in np.std(np.asarray(positions), axis=0, ddof=1)]
