"""What the API says about findings and the detections (observations) fused into them."""

from __future__ import annotations

from datetime import datetime
from typing import Any

import numpy as np
from pydantic import BaseModel, Field

from iiw.server.findings.service import position_sigma_mm
from iiw.server.models import Detection, Finding


class FindingOut(BaseModel):
    id: int
    flight_id: int
    kind: str
    position: list[float] = Field(description="x, y, z in metres, world frame of the flight's poses.")
    confidence: float
    observations: int = Field(description="Number of detections fused into the finding.")
    length_mm: float | None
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

    @classmethod
    def of(cls, finding: Finding) -> FindingOut:
        return cls(
            id=finding.id,
            flight_id=finding.flight_id,
            kind=finding.kind,
            position=[finding.x, finding.y, finding.z],
            confidence=finding.confidence,
            observations=finding.observation_count,
            length_mm=finding.length_mm,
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
