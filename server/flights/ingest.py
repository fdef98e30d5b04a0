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

from sqlalchemy.orm import Session, sessionmaker

from iiw.pipelines.domain import domain_check, surface_fit
from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.geometry.structure import TsdfVolume
from iiw.pipelines.recordings import Recording
from iiw.pipelines.recordings.structure_model import StructureModel
from iiw.server.db import transaction
from iiw.server.flights.service import create_flight
from iiw.server.flights.stored import store_frame
from iiw.server.frames.storage import FlightStore
from iiw.server.models import Frame, utcnow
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

    Each frame is stored first and what is processed is the stored frame read back, so run 1 finds what any
    later run of the same pipeline over the stored frames finds.

    fingerprint: the recording's content hash (pipelines.recordings.fingerprint), stored so that a second
    ingest of the same recording can be reported (server.recordings.service.check_duplicate).
    """
    pipeline = choice.resolve()
    flights_dir = data_dir / "flights"
    sweep_partial_folders(flights_dir)
    folder = uuid.uuid4().hex
    final_root = flights_dir / folder
    store = FlightStore(data_dir, f"flights/{folder}", staging=flights_dir / f"{folder}{TEMPORARY_SUFFIX}")
    try:
        with transaction(factory) as session:
            camera = recording.camera
            flight, run = create_flight(
                session,
                name=name or recording.name,
                structure=recording.structure,
                camera=camera,
                pipeline=pipeline,
                source_path=str(Path(recording.path).resolve()),
                source_format=recording.format,
                status="ingesting",
                artefact_dir=f"flights/{folder}",
                frame_count=recording.frame_count,
                fingerprint=fingerprint,
            )
            structure = TsdfVolume()
            results = []
            surfaces = []
            for frame in recording.frames():
                images, stored = store_frame(store, frame, index=frame.index)
                flight.frames.append(
                    Frame(
                        index=frame.index,
                        timestamp=frame.timestamp,
                        body_to_world=frame.body_to_world.tolist(),
                        colour_path=images.colour_path,
                        depth_path=images.depth_path,
                        right_path=images.right_path,
                    )
                )
                result = pipeline.process(stored, camera=camera)
                results.append(result)
                depth = stored.depth if stored.depth is not None else result.stereo_depth
                if depth is not None:
                    structure.add(depth, stored.colour, camera=camera, camera_to_world=stored.camera_to_world(camera))
                    surfaces.append(surface_fit(depth, fx=camera.fx, fy=camera.fy, cx=camera.cx, cy=camera.cy))
                if progress is not None:
                    progress(frame.index + 1, recording.frame_count)
            store.save_structure(structure.points(), structure.colours())
            if structure_model is not None:
                store.save_structure_model(structure_model.vertices, structure_model.faces)
            session.flush()
            store_results(
                session,
                run=run,
                pipeline=pipeline,
                frame_ids=[row.id for row in flight.frames],
                results=results,
                fused=pipeline.fuse(results),
            )
            flight.frame_count = recording.frame_count
            flight.domain_check = domain_check(surfaces).record()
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


def sweep_partial_folders(flights_dir: Path) -> None:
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
