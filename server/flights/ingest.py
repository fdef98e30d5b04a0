"""Ingest: read a recording, store every frame, process the frames the run's frame policy picks, fuse, commit once.

Frames stream through: worker processes (server.flights.frame_workers) store them and process the picked ones on
every core, the results come back in frame order and are written as they come (server.runs.writer: rows flushed
in batches and let go of), so memory stays flat however long the recording. Only what fusion needs of each
processed frame (its located detections and coarse depth) is kept until the end.

The whole flight, with its processing run 1, is written in one transaction and its artefact folder is renamed
into place just before the commit, so a failed, interrupted or killed ingest leaves no flight behind (at most an
orphaned temporary folder, which the next ingest sweeps away).
"""

from __future__ import annotations

import shutil
import time
import uuid
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from sqlalchemy.orm import Session, sessionmaker

from iiw.pipelines.domain import domain_check
from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.geometry.structure import TsdfVolume
from iiw.pipelines.recordings import Recording
from iiw.pipelines.recordings.structure_model import StructureModel
from iiw.server.db import transaction
from iiw.server.flights.frame_workers import FrameWorkers
from iiw.server.flights.service import create_flight
from iiw.server.frames.storage import FlightStore
from iiw.server.models import utcnow
from iiw.server.runs.writer import RunWriter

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
    workers: int | None = None,
) -> int:
    """Store `recording` as a new complete flight and return its id. Nothing is kept if any step fails.
    structure_model: a model of the structure, already in the world frame, kept for the 3D scene.

    Each frame is stored first and what is processed is the stored frame read back, so run 1 finds what any
    later run of the same pipeline over the stored frames finds. Which frames are processed is the choice's frame
    policy (pipelines.frame_policy); every frame is stored. The run's provenance lists the frames processed.

    fingerprint: the recording's content hash (pipelines.recordings.fingerprint), stored so that a second
    ingest of the same recording can be reported (server.recordings.service.check_duplicate).
    workers: processes that store and process frames (server.flights.frame_workers.FrameWorkers; 0: this one).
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
            writer = RunWriter(session, run=run, pipeline=pipeline)
            structure = TsdfVolume()
            fusion = pipeline.fusion()
            surfaces = []
            frames = 0
            with FrameWorkers(
                recording=recording, store=store, pipeline=pipeline, structure=structure, workers=workers
            ) as pool:
                picked = pipeline.select(
                    ((encoded.posed(), encoded) for encoded in pool.stored()),
                    camera=camera,
                    submit=pool.process,
                    result_of=lambda processed: processed.result,
                )
                for encoded, _decision, processed in picked:
                    writer.add_frame(encoded)
                    frames += 1
                    if processed is not None:
                        writer.add_result(processed.result)
                        # Fusion reads observations, rivets and coarse depth; the rows hold the detections. It
                        # joins each frame's observations to the findings now, while the workers process frames.
                        fusion.add(replace(processed.result, detections=()))
                        structure.merge(processed.voxels)
                        if processed.surface is not None:
                            surfaces.append(processed.surface)
                    if progress is not None:
                        progress(frames, recording.frame_count)
            store.save_structure(structure.points(), structure.colours())
            if structure_model is not None:
                store.save_structure_model(structure_model.vertices, structure_model.faces)
            writer.finish(results=fusion.results, fused=fusion.finish())
            provenance = dict(run.pipeline)
            provenance["frame_policy"] = {
                **provenance["frame_policy"],
                "processed_frames": [result.index for result in fusion.results],
            }
            run.pipeline = provenance
            flight.frame_count = frames
            flight.domain_check = domain_check(surfaces).record()
            flight.status = run.status = "complete"
            flight.completed_at = run.completed_at = utcnow()
            run.frames_done = frames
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
