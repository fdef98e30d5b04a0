"""Ingest: read a recording, run the pipeline on every frame, locate and fuse detections, store it all at once.

The whole flight is written in one transaction and its artefact folder is renamed into place just before the
commit, so a failed or interrupted ingest leaves no flight behind (at most an orphaned temporary folder, which
the next ingest sweeps away).
"""
from __future__ import annotations

import shutil
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from pipelines import registry
from pipelines.frames import CameraModel
from pipelines.geometry.backproject import Observation, locate_detection
from pipelines.geometry.fusion import fuse_observations
from pipelines.geometry.structure import StructureAccumulator
from pipelines.recordings import Recording
from server.db import transaction
from server.frames.storage import FlightStore, encode_mask_png
from server.models import Camera, Detection, Finding, Flight, Frame, Structure, utcnow

TEMPORARY_SUFFIX = ".partial"
DEFAULT_DETECTOR = "baseline"
DEFAULT_GATE_M = 0.15
STALE_PARTIAL_S = 3600.0


@dataclass(frozen=True)
class PipelineChoice:
    """The detector (and its parameters) an ingest runs on every frame; stored with the flight as provenance."""

    detector: str = DEFAULT_DETECTOR
    params: dict[str, Any] = field(default_factory=dict)
    gate_m: float = DEFAULT_GATE_M
    # False gives the ACIS rule exactly as published (the benchmark compares both).
    keep_same_frame_apart: bool = True


def ingest_recording(
    factory: sessionmaker[Session],
    *,
    recording: Recording,
    data_dir: Path,
    choice: PipelineChoice = PipelineChoice(),
    name: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> int:
    """Store `recording` as a new complete flight and return its id. Nothing is kept if any step fails."""
    detector = registry.get("detector", choice.detector)
    params = detector.validate(choice.params)
    pipeline = {
        "filters": [],
        "detector": {"name": detector.name, "params": params.model_dump(), "schema": detector.schema()},
        "fusion": {"method": "acis-duplicate-rejection", "gate_m": choice.gate_m, "same_frame_kept_apart": choice.keep_same_frame_apart},
    }
    flights_dir = data_dir / "flights"
    _sweep_partial_folders(flights_dir)
    folder = uuid.uuid4().hex
    final_root = flights_dir / folder
    store = FlightStore(data_dir, f"flights/{folder}", staging=flights_dir / f"{folder}{TEMPORARY_SUFFIX}")
    try:
        with transaction(factory) as session:
            flight = Flight(
                name=_unique_name(session, name or recording.name),
                structure=_structure(session, recording.structure),
                source_path=str(Path(recording.path).resolve()),
                source_format=recording.format,
                status="ingesting",
                created_at=utcnow(),
                artefact_dir=f"flights/{folder}",
                pipeline=pipeline,
                fusion_gate_m=choice.gate_m,
                camera=_camera_row(recording.camera),
            )
            session.add(flight)
            rows, observations = _process_frames(
                session, flight=flight, recording=recording, detector=detector, params=params,
                store=store, progress=progress,
            )
            _store_findings(flight=flight, rows=rows, observations=observations, choice=choice)
            flight.frame_count = recording.frame_count
            flight.status = "complete"
            flight.completed_at = utcnow()
            session.flush()
            flight_id = flight.id
            store.root.rename(final_root)
    except BaseException:
        shutil.rmtree(store.root, ignore_errors=True)
        shutil.rmtree(final_root, ignore_errors=True)
        raise
    return flight_id


def _process_frames(session, *, flight, recording, detector, params, store, progress):
    """Detect and locate on every frame; returns the detection rows and their observations, in the same order."""
    camera = recording.camera
    structure = StructureAccumulator()
    rows: list[Detection] = []
    observations: list[Observation | None] = []
    params_record = params.model_dump()
    for frame in recording.frames():
        colour_path, depth_path = store.save_frame(frame.index, frame.colour, frame.depth)
        frame_row = Frame(
            index=frame.index, timestamp=frame.timestamp, body_to_world=frame.body_to_world.tolist(),
            colour_path=colour_path, depth_path=depth_path,
        )
        flight.frames.append(frame_row)
        for detection in detector.run(frame.colour, params):
            observation = None
            if frame.depth is not None:
                observation = locate_detection(
                    detection, depth=frame.depth, camera=camera, body_to_world=frame.body_to_world
                )
            row = _detection_row(detection, observation, detector=detector.name, params=params_record)
            frame_row.detections.append(row)
            rows.append(row)
            observations.append(observation)
        if frame.depth is not None:
            structure.add(frame.depth, frame.colour, camera=camera, camera_to_world=frame.camera_to_world(camera))
        if progress is not None:
            progress(frame.index + 1, recording.frame_count)
    store.save_structure(structure.points(), structure.colours())
    session.flush()
    return rows, observations


def _store_findings(*, flight, rows, observations, choice: PipelineChoice) -> None:
    located = [(row, obs) for row, obs in zip(rows, observations) if obs is not None]
    frames = [row.frame.index for row, _ in located] if choice.keep_same_frame_apart else None
    clusters = fuse_observations([obs for _, obs in located], gate_m=choice.gate_m, frames=frames)
    for cluster in clusters:
        x, y, z = (float(v) for v in cluster.position)
        finding = Finding(
            kind=cluster.kind, x=x, y=y, z=z,
            length_mm=None if cluster.length_m is None else float(cluster.length_m) * 1000.0,
            confidence=float(cluster.confidence), observation_count=len(cluster.members), status="new",
        )
        finding.detections = [located[i][0] for i in cluster.members]
        flight.findings.append(finding)


def _detection_row(detection, observation: Observation | None, *, detector: str, params: dict) -> Detection:
    x0, y0, x1, y1 = (int(v) for v in detection.bbox)
    row = Detection(
        detector=detector, params=params, kind=detection.kind, confidence=float(detection.confidence),
        x0=x0, y0=y0, x1=x1, y1=y1, mask_png=encode_mask_png(detection.mask), truncated=False,
    )
    if observation is not None:
        row.x, row.y, row.z = (float(v) for v in observation.position)
        row.depth_m = float(observation.depth_m)
        row.length_mm = float(observation.length_m) * 1000.0
        row.truncated = bool(observation.truncated)
    return row


def _camera_row(camera: CameraModel) -> Camera:
    return Camera(
        fx=camera.fx, fy=camera.fy, cx=camera.cx, cy=camera.cy, width=camera.width, height=camera.height,
        depth_scale=camera.depth_scale, camera_to_body=camera.camera_to_body.tolist(),
    )


def _structure(session: Session, description: dict[str, str]) -> Structure:
    kind, identifier = description["kind"], description["identifier"]
    existing = session.scalar(select(Structure).where(Structure.kind == kind, Structure.identifier == identifier))
    return existing or Structure(kind=kind, identifier=identifier)


def _unique_name(session: Session, wanted: str) -> str:
    """`wanted`, or `wanted (2)`, `wanted (3)`... when a flight of that name exists already."""
    taken = set(session.scalars(select(Flight.name).where(Flight.name.startswith(wanted))))
    if wanted not in taken:
        return wanted
    n = 2
    while f"{wanted} ({n})" in taken:
        n += 1
    return f"{wanted} ({n})"


def _sweep_partial_folders(flights_dir: Path) -> None:
    """Remove the artefact folders of ingests that died before committing.

    A folder still being written by a concurrent ingest is recent, so only folders idle for an hour go.
    """
    if not flights_dir.is_dir():
        return
    cutoff = time.time() - STALE_PARTIAL_S
    for leftover in flights_dir.glob(f"*{TEMPORARY_SUFFIX}"):
        newest = max((p.stat().st_mtime for p in (leftover, leftover / "frames") if p.exists()), default=0.0)
        if newest < cutoff:
            shutil.rmtree(leftover, ignore_errors=True)
