"""What the API says about flights."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

from iiw.server.models import Flight
from iiw.server.runs.service import latest_complete_run


def _finding_count(flight: Flight) -> int:
    """Findings of the flight's latest complete run (what the findings list shows by default)."""
    run = latest_complete_run(flight)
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


class FlightSummary(BaseModel):
    id: int
    name: str
    structure: StructureOut
    status: str = Field(description="'ingesting', 'complete' or 'failed'; only complete flights are ready.")
    ready: bool
    frame_count: int
    finding_count: int
    created_at: datetime
    completed_at: datetime | None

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
        )


class FlightCounts(BaseModel):
    frames: int
    detections: int
    findings: int


class FlightDetail(FlightSummary):
    source_format: str
    camera: CameraOut | None = Field(description="None while a flight is still being ingested.")
    counts: FlightCounts
    pipeline: dict[str, Any] = Field(description="The filters and detector, with the exact parameters used.")
    fusion_gate_m: float = Field(description="Detections closer than this (metres) fuse into one finding.")

    @classmethod
    def of_flight(cls, flight: Flight, *, detection_count: int) -> FlightDetail:
        camera = flight.camera
        return cls(
            **FlightSummary.of(flight).model_dump(),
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
