"""What the API says about flights."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, Field
from sqlalchemy.orm import Session

from iiw.server.flights.worklist import SignoffState, recorded_at, review_counts, signoff_summary
from iiw.server.models import Flight
from iiw.server.runs.service import reported_run


def _finding_count(flight: Flight) -> int:
    """Findings of the flight's reported run (what the findings list shows by default)."""
    run = reported_run(flight)
    return 0 if run is None else len(run.findings)


class StructureOut(BaseModel):
    kind: str = Field(description="'aircraft', 'bridge', ...")
    identifier: str = Field(description="Tail number, span name, ...")


class CameraOut(BaseModel):
    fx: float
    fy: float
    cx: float
    cy: float
    width: int = Field(description="Image width in pixels.")
    height: int = Field(description="Image height in pixels.")
    depth_scale: float = Field(description="Raw depth units per metre.")
    camera_to_body: list[list[float]] = Field(description="4x4 row-major rigid transform, camera frame to body frame.")


class DomainCheckOut(BaseModel):
    in_domain: bool | None = Field(
        description="False when the recording does not look like a structure surface the detectors were built for; "
        "None when no frame had depth to judge by."
    )
    frames_checked: int
    frames_on_surface: int = Field(description="Frames whose depth lies on one smooth surface.")
    rule: str = Field(description="The rule applied (pipelines/domain.py).")


class FlightSummary(BaseModel):
    id: int
    name: str
    structure: StructureOut
    status: str = Field(description="'ingesting', 'complete' or 'failed'; only complete flights are ready.")
    ready: bool
    frame_count: int
    finding_count: int
    created_at: datetime = Field(description="When it was ingested.")
    completed_at: datetime | None
    domain_check: DomainCheckOut | None = Field(description="Checked at ingest; None for a flight not checked.")

    @classmethod
    def of(cls, flight: Flight) -> FlightSummary:
        return cls(
            id=flight.id,
            name=flight.name,
            structure=StructureOut(kind=flight.structure.kind, identifier=flight.structure.identifier),
            status=flight.status,
            ready=flight.status == "complete",
            frame_count=flight.frame_count,
            finding_count=_finding_count(flight),
            created_at=flight.created_at,
            completed_at=flight.completed_at,
            domain_check=None if flight.domain_check is None else DomainCheckOut(**flight.domain_check),
        )


class ReviewCountsOut(BaseModel):
    """Over the findings the flight reports (its findings list)."""

    findings: int
    unreviewed: int = Field(description="Findings with no disposition yet.")
    follow_up: int = Field(description="Findings that need NDI follow-up.")
    critical: int = Field(description="Findings of critical severity.")


class SignoffStateOut(BaseModel):
    state: SignoffState
    signed_by: str | None
    at: datetime | None


class RecordedOut(BaseModel):
    recorded_at: datetime = Field(description="When the flight was recorded, or ingested: see recorded_from.")
    recorded_from: Literal["recording", "ingest"] = Field(
        description="'recording': the first frame's timestamp (a Unix time); 'ingest': the recording's clock is "
        "no calendar time, so this is when it was ingested."
    )

    @classmethod
    def recorded(cls, session: Session, flight: Flight) -> RecordedOut:
        at, source = recorded_at(session, flight=flight)
        return cls(recorded_at=at, recorded_from=source)


class FlightListItem(FlightSummary, RecordedOut):
    """A flight in the worklist: what is left to review, its sign-off, and when it was recorded."""

    review: ReviewCountsOut
    signoff: SignoffStateOut

    @classmethod
    def of_flight(cls, session: Session, flight: Flight) -> FlightListItem:
        counts, signoff = review_counts(session, flight=flight), signoff_summary(session, flight=flight)
        return cls(
            **FlightSummary.of(flight).model_dump(),
            **RecordedOut.recorded(session, flight).model_dump(),
            review=ReviewCountsOut(**vars(counts)),
            signoff=SignoffStateOut(**vars(signoff)),
        )


class FlightCounts(BaseModel):
    frames: int
    detections: int
    findings: int


class FlightDetail(FlightSummary, RecordedOut):
    source_format: str
    camera: CameraOut | None = Field(description="None while a flight is still being ingested.")
    counts: FlightCounts
    pipeline: dict[str, Any] = Field(description="The filters and detector, with the exact parameters used.")
    fusion_gate_m: float = Field(description="Detections closer than this (metres) fuse into one finding.")

    @classmethod
    def of_flight(cls, session: Session, flight: Flight, *, detection_count: int) -> FlightDetail:
        camera = flight.camera
        return cls(
            **FlightSummary.of(flight).model_dump(),
            **RecordedOut.recorded(session, flight).model_dump(),
            source_format=flight.source_format,
            camera=None
            if camera is None
            else CameraOut(
                fx=camera.fx,
                fy=camera.fy,
                cx=camera.cx,
                cy=camera.cy,
                width=camera.width,
                height=camera.height,
                depth_scale=camera.depth_scale,
                camera_to_body=camera.camera_to_body,
            ),
            counts=FlightCounts(frames=flight.frame_count, detections=detection_count, findings=_finding_count(flight)),
            pipeline=flight.pipeline,
            fusion_gate_m=flight.fusion_gate_m,
        )
