"""Ingest: read a recording, store its frames, process each (pipelines.processing), fuse, store it all at once.

The whole flight, with its processing run 1, is written in one transaction and its artefact folder is renamed
into place just before the commit, so a failed or interrupted ingest leaves no flight behind (at most an
orphaned temporary folder, which the next ingest sweeps away).
"""

from __future__ import annotations

import shutil
import time
import uuid
from collections.abc import Callable
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.structure import TsdfVolume
from iiw.pipelines.recordings import Recording
from iiw.pipelines.recordings.structure_model import StructureModel
from iiw.server.db import transaction
from iiw.server.frames.storage import FlightStore
from iiw.server.models import Camera, Flight, Frame, ProcessingRun, Structure, utcnow
from iiw.server.runs.pipeline import PipelineChoice
from iiw.server.runs.results import store_results

TEMPORARY_SUFFIX = ".partial"
STALE_PARTIAL_S = 3600.0


def ingest_recording(
    factory: sessionmaker[Session],
    *,
    recording: Recording,
    data_dir: Path,
    choice: PipelineChoice = PipelineChoice(),
    name: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    fingerprint: str | None = None,
    structure_model: StructureModel | None = None,
) -> int:
    """Store `recording` as a new complete flight and return its id. Nothing is kept if any step fails.
    structure_model: a model of the structure, already in the world frame, kept for the 3D scene.

    fingerprint: the recording's content hash (pipelines.recordings.fingerprint), stored so that a second
    ingest of the same recording can be reported (server.recordings.service.check_duplicate).
    """
    pipeline = choice.resolve()
    provenance = pipeline.provenance()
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
                pipeline=provenance,
                fusion_gate_m=choice.gate_m,
                camera=_camera_row(recording.camera),
                source_fingerprint=fingerprint,
            )
            run = ProcessingRun(
                number=1,
                status="running",
                pipeline=provenance,
                frame_count=recording.frame_count,
                created_at=flight.created_at,
            )
            flight.runs.append(run)
            session.add(flight)
            camera = recording.camera
            structure = TsdfVolume()
            processed = []
            for frame in recording.frames():
                colour_path, depth_path = store.save_frame(frame.index, frame.colour, frame.depth)
                frame_row = Frame(
                    index=frame.index,
                    timestamp=frame.timestamp,
                    body_to_world=frame.body_to_world.tolist(),
                    colour_path=colour_path,
                    depth_path=depth_path,
                    right_path=None if frame.right is None else store.save_right(frame.index, frame.right),
                )
                flight.frames.append(frame_row)
                result = pipeline.process(frame, camera=camera)
                processed.append((frame_row, result))
                depth = frame.depth if frame.depth is not None else result.stereo_depth
                if depth is not None:
                    structure.add(depth, frame.colour, camera=camera, camera_to_world=frame.camera_to_world(camera))
                if progress is not None:
                    progress(frame.index + 1, recording.frame_count)
            store.save_structure(structure.points(), structure.colours())
            if structure_model is not None:
                store.save_structure_model(structure_model.vertices, structure_model.faces)
            session.flush()
            store_results(
                session, run=run, pipeline=pipeline, results=[(frame_row.id, result) for frame_row, result in processed]
            )
            flight.frame_count = recording.frame_count
            flight.status = run.status = "complete"
            flight.completed_at = run.completed_at = utcnow()
            run.frames_done = recording.frame_count
            session.flush()
            flight_id = flight.id
            store.root.rename(final_root)
    except BaseException:
        shutil.rmtree(store.root, ignore_errors=True)
        shutil.rmtree(final_root, ignore_errors=True)
        raise
    return flight_id


def _camera_row(camera: CameraModel) -> Camera:
    return Camera(
        fx=camera.fx,
        fy=camera.fy,
        cx=camera.cx,
        cy=camera.cy,
        width=camera.width,
        height=camera.height,
        depth_scale=camera.depth_scale,
        camera_to_body=camera.camera_to_body.tolist(),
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
