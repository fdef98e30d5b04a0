"""What the API takes and says about second opinions."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from iiw.server.models import SecondOpinion, SecondOpinionVerdict


class RegionIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    center: list[float] = Field(min_length=3, max_length=3, description="x, y, z in metres, the flight's world frame.")
    radius_m: float = Field(0.02, gt=0, le=1, description="Radius of the region, metres.")


class VerdictOut(BaseModel):
    id: int
    detector: str
    params: dict[str, Any] = Field(description="The detector's parameters as run (its defaults).")
    frame_index: int
    found: bool = Field(description="True when one of its detections overlaps the target on this frame.")
    confidence: float | None
    evidence: dict[str, Any] = Field(description="The target box, the overlapping detections, the frame's count.")

    @classmethod
    def of(cls, verdict: SecondOpinionVerdict) -> VerdictOut:
        return cls(
            id=verdict.id,
            detector=verdict.detector,
            params=verdict.params,
            frame_index=verdict.frame_index,
            found=verdict.found,
            confidence=verdict.confidence,
            evidence=verdict.evidence,
        )


class SecondOpinionOut(BaseModel):
    id: int
    flight_id: int
    finding_id: int | None
    target: dict[str, Any]
    requested_by: str
    summary: str
    at: datetime
    verdicts: list[VerdictOut]

    @classmethod
    def of(cls, opinion: SecondOpinion) -> SecondOpinionOut:
        return cls(
            id=opinion.id,
            flight_id=opinion.flight_id,
            finding_id=opinion.finding_id,
            target=opinion.target,
            requested_by=opinion.requested_by,
            summary=opinion.summary,
            at=opinion.at,
            verdicts=[VerdictOut.of(v) for v in opinion.verdicts],
        )
