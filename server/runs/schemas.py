"""What the API says about processing runs and their comparison, and what it accepts to start one."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from iiw.pipelines.flight import DEFAULT_DETECTOR
from iiw.server.findings.schemas import FindingOut
from iiw.server.models import ProcessingRun
from iiw.server.runs.compare import RunComparison


class ChainStep(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(description="A registered filter (GET /api/pipelines).")
    params: dict[str, Any] = Field(default_factory=dict, description="Its parameters; missing ones take defaults.")


class RunRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    chain: list[ChainStep] | None = Field(None, description="Filters in order; default: the flight's saved chain.")
    detector: str = Field(DEFAULT_DETECTOR, description="A registered detector.")
    params: dict[str, Any] = Field(default_factory=dict, description="The detector's parameters.")
    gate_mm: float | None = Field(None, gt=0, description="Fusion gate in mm; default: the flight's.")
    promote: bool = Field(
        False,
        description="Make it the flight's reported run once it completes (leads only); otherwise it stays a "
        "candidate until a lead promotes it.",
    )


class RunOut(BaseModel):
    number: int
    status: str = Field(description="'running', 'complete' or 'failed'.")
    reported: bool = Field(description="The run the flight reports (findings list, exports, report); else a candidate.")
    frames_done: int
    frame_count: int
    finding_count: int = Field(description="Findings of the run (0 until it completes).")
    error: str | None = Field(description="Why a failed run failed.")
    pipeline: dict[str, Any] = Field(description="Filters, detector (with parameters and schemas) and fusion used.")
    created_at: datetime
    completed_at: datetime | None

    @classmethod
    def of(cls, run: ProcessingRun) -> RunOut:
        return cls(
            number=run.number,
            status=run.status,
            reported=run.number == run.flight.reported_run,
            frames_done=run.frames_done,
            frame_count=run.frame_count,
            finding_count=len(run.findings),
            error=run.error,
            pipeline=run.pipeline,
            created_at=run.created_at,
            completed_at=run.completed_at,
        )


class MatchOut(BaseModel):
    base: FindingOut
    other: FindingOut
    distance_m: float


class ComparisonOut(BaseModel):
    base: RunOut
    other: RunOut
    gate_m: float = Field(description="Findings of the same kind this close (metres) are the same defect.")
    matched: list[MatchOut]
    gained: list[FindingOut] = Field(description="In the other run only.")
    lost: list[FindingOut] = Field(description="In the base run only.")

    @classmethod
    def of(cls, comparison: RunComparison) -> ComparisonOut:
        return cls(
            base=RunOut.of(comparison.base),
            other=RunOut.of(comparison.other),
            gate_m=comparison.gate_m,
            matched=[
                MatchOut(base=FindingOut.of(m.base), other=FindingOut.of(m.other), distance_m=m.distance_m)
                for m in comparison.matched
            ],
            gained=[FindingOut.of(f) for f in comparison.gained],
            lost=[FindingOut.of(f) for f in comparison.lost],
        )


class PromotionOut(BaseModel):
    run: RunOut
    previous: int = Field(description="The run reported before.")
    carried: int = Field(description="Reviews carried over to the matching findings of the promoted run.")
    not_found_again: int = Field(description="Findings of the old list the promoted run did not find again (kept).")
