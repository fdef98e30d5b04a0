"""What the API says about findings and the detections (observations) fused into them."""
from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from server.models import Detection, Finding


class FindingOut(BaseModel):
    id: int
    flight_id: int
    kind: str
    position: list[float] = Field(description="x, y, z in metres, world frame of the flight's poses.")
    confidence: float
    observations: int = Field(description="Number of detections fused into the finding.")
    length_mm: float | None
    status: str
    updated_at: datetime

    @classmethod
    def of(cls, finding: Finding) -> FindingOut:
        return cls(
            id=finding.id, flight_id=finding.flight_id, kind=finding.kind,
            position=[finding.x, finding.y, finding.z], confidence=finding.confidence,
            observations=finding.observation_count, length_mm=finding.length_mm, status=finding.status,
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

    @classmethod
    def of(cls, detection: Detection) -> ObservationOut:
        located = detection.x is not None and detection.y is not None and detection.z is not None
        return cls(
            detection_id=detection.id, frame_index=detection.frame.index,
            bbox=(detection.x0, detection.y0, detection.x1, detection.y1), confidence=detection.confidence,
            position=[detection.x, detection.y, detection.z] if located else None,
            length_mm=detection.length_mm, truncated=detection.truncated,
        )


class FindingDetail(FindingOut):
    observation_list: list[ObservationOut] = Field(description="The fused detections, in frame order.")
    best_detection_id: int | None = Field(description="The most confident observation.")
    best_frame_index: int | None = Field(description="Frame of the most confident observation.")

    @classmethod
    def of_finding(cls, finding: Finding) -> FindingDetail:
        observations = sorted((ObservationOut.of(d) for d in finding.detections), key=lambda o: o.frame_index)
        best = max(observations, key=lambda o: o.confidence, default=None)
        return cls(
            **FindingOut.of(finding).model_dump(),
            observation_list=observations,
            best_detection_id=None if best is None else best.detection_id,
            best_frame_index=None if best is None else best.frame_index,
        )
