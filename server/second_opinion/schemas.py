"""What the API takes and says about second opinions."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from iiw.pipelines.frames import MAX_POSITION_M
from iiw.server.models import SecondOpinion, SecondOpinionVerdict
from iiw.server.second_opinion.reliability import shipped_reliability
from iiw.server.second_opinion.tally import DetectorTally, headline, tally, target_kind


class RegionIn(BaseModel):
    # NaN and infinities name no place: refused here (422), not deep inside the geometry.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    center: list[Annotated[float, Field(ge=-MAX_POSITION_M, le=MAX_POSITION_M)]] = Field(
        min_length=3, max_length=3, description="x, y, z in metres, the flight's world frame."
    )
    radius_m: float = Field(0.02, gt=0, le=1, description="Radius of the region, metres.")


class VerdictOut(BaseModel):
    id: int
    detector: str
    params: dict[str, Any] = Field(description="The detector's parameters as run (its defaults).")
    frame_index: int
    found: bool = Field(
        description="True when one of its detections of the target's class overlaps the target on this frame."
    )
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


class ReliabilityOut(BaseModel):
    metric: str = Field(description="What was measured, e.g. 'crack pixel F1' or 'crack AP50'.")
    value: float = Field(description="The measured figure, 0 to 1.")
    source: str = Field(description="The benchmark result it comes from.")


class DetectorOpinionOut(BaseModel):
    """One detector's verdict over all the frames it looked at."""

    detector: str
    flags: bool = Field(description="True when it flags the target (a hit of its class) on at least one frame.")
    frames: int
    frames_flagged: int
    best_confidence: float | None = Field(description="Its most confident hit of the target's class.")
    other_kinds: list[str] = Field(description="Classes of its other hits on the target, which are not counted.")
    reliability: ReliabilityOut | None = Field(description="Its measured reliability; None when not benchmarked.")

    @classmethod
    def of(cls, counted: DetectorTally) -> DetectorOpinionOut:
        figure = shipped_reliability().get(counted.detector)
        return cls(
            detector=counted.detector,
            flags=counted.flags,
            frames=counted.frames,
            frames_flagged=counted.frames_flagged,
            best_confidence=counted.best_confidence,
            other_kinds=sorted(counted.other_kinds),
            reliability=None if figure is None else ReliabilityOut(**figure),
        )


class SecondOpinionOut(BaseModel):
    id: int
    flight_id: int
    finding_id: int | None
    target: dict[str, Any]
    requested_by: str
    summary: str = Field(description="As recorded: the agreement, other classes seen, detectors that could not run.")
    target_kind: str = Field(description="The class asked about: the finding's kind, a crack for a rivet or region.")
    headline: str = Field(description="'N of M detectors flag a <class>', only hits of that class counted.")
    detectors: list[DetectorOpinionOut]
    at: datetime
    verdicts: list[VerdictOut]

    @classmethod
    def of(cls, opinion: SecondOpinion) -> SecondOpinionOut:
        kind = target_kind(opinion.verdicts)
        tallies = tally(opinion.verdicts, kind=kind)
        return cls(
            id=opinion.id,
            flight_id=opinion.flight_id,
            finding_id=opinion.finding_id,
            target=opinion.target,
            requested_by=opinion.requested_by,
            summary=opinion.summary,
            target_kind=kind,
            headline=headline(tallies, kind=kind),
            detectors=[DetectorOpinionOut.of(t) for t in tallies],
            at=opinion.at,
            verdicts=[VerdictOut.of(v) for v in opinion.verdicts],
        )
