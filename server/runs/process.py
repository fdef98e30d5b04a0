"""Re-processing a flight's stored frames as a new numbered run.

A run is created (status running) in one short transaction, so the console can show it and its progress at
once; its frames are then processed outside any transaction, with frames_done committed as it goes; finally all
its detections and findings are written, and the run marked complete, in one transaction. A run that fails is
marked failed with its one-line error and keeps no results.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from iiw.pipelines.errors import PipelineError
from iiw.pipelines.frames import CameraModel
from iiw.server.db import transaction
from iiw.server.errors import BadInput, Conflict, DomainError
from iiw.server.executor.service import FrameExecutor, InProcessExecutor
from iiw.server.executor.storage import FrameStorage, StoredFrame
from iiw.server.flights.service import get_flight
from iiw.server.models import Camera, Flight, Frame, ProcessingRun, utcnow
from iiw.server.runs.pipeline import Pipeline, PipelineChoice
from iiw.server.runs.results import store_results


@dataclass(frozen=True)
class StartedRun:
    """A run just created: its flight, number and database id, and the pipeline it will apply."""

    flight_id: int
    number: int
    run_id: int
    pipeline: Pipeline


def start_run(factory: sessionmaker[Session], *, flight_ref: int | str, choice: PipelineChoice) -> StartedRun:
    """Validate `choice` and record a new running run of the flight (numbered after its last one)."""
    pipeline = choice.resolve()
    try:
        return _record_run(factory, flight_ref=flight_ref, pipeline=pipeline)
    except IntegrityError:
        raise Conflict("another run of this flight was started at the same moment; start this one again") from None


def _record_run(factory: sessionmaker[Session], *, flight_ref: int | str, pipeline: Pipeline) -> StartedRun:
    with transaction(factory) as session:
        flight = get_flight(session, flight_ref)
        if flight.status != "complete":
            raise Conflict(f"flight {flight.name!r} is {flight.status}; only a complete flight can be processed again")
        mono = session.scalar(
            select(func.count(Frame.id)).where(Frame.flight_id == flight.id, Frame.right_path.is_(None))
        )
        if pipeline.chain.needs_right and mono:
            stereo = ", ".join(s.entry.name for s in pipeline.chain.steps if s.needs_right)
            raise BadInput(
                f"{stereo} need(s) a stereo pair, and {mono} frame(s) of flight {flight.name!r} have no right image"
            )
        last = session.scalar(select(func.max(ProcessingRun.number)).where(ProcessingRun.flight_id == flight.id))
        run = ProcessingRun(
            flight=flight,
            number=(last or 0) + 1,
            status="running",
            pipeline=pipeline.provenance(),
            frame_count=flight.frame_count,
            created_at=utcnow(),
        )
        session.add(run)
        session.flush()
        return StartedRun(flight_id=flight.id, number=run.number, run_id=run.id, pipeline=pipeline)


def execute_run(
    factory: sessionmaker[Session],
    *,
    started: StartedRun,
    data_dir: Path,
    progress: Callable[[int, int], None] | None = None,
    executor: FrameExecutor | None = None,
) -> None:
    """Process every stored frame of the run's flight and store the results; on failure mark the run failed and
    raise again. `executor` processes the frames (default: in this process, from `data_dir`; see
    server.executor for a Dask cluster); the results are written here, by the coordinator."""
    executor = executor or InProcessExecutor(FrameStorage(str(data_dir)))
    try:
        with factory() as session:
            flight = session.get(Flight, started.flight_id)
            camera = camera_model(flight.camera)
            frames = list(flight.frames)
        processed = []
        results = executor.process([StoredFrame.of(row) for row in frames], pipeline=started.pipeline, camera=camera)
        for done, (frame_row, result) in enumerate(zip(frames, results, strict=True), start=1):
            processed.append((frame_row.id, result))
            with transaction(factory) as session:
                session.get(ProcessingRun, started.run_id).frames_done = done
            if progress is not None:
                progress(done, len(frames))
        with transaction(factory) as session:
            run = session.get(ProcessingRun, started.run_id)
            store_results(session, run=run, pipeline=started.pipeline, results=processed)
            run.status = "complete"
            run.completed_at = utcnow()
    except BaseException as error:
        _mark_failed(factory, run_id=started.run_id, error=error)
        raise


def camera_model(row: Camera) -> CameraModel:
    """The pipelines' camera model of a stored camera."""
    return CameraModel(
        fx=row.fx,
        fy=row.fy,
        cx=row.cx,
        cy=row.cy,
        width=row.width,
        height=row.height,
        depth_scale=row.depth_scale,
        camera_to_body=np.asarray(row.camera_to_body, dtype=np.float64),
    )


def _mark_failed(factory: sessionmaker[Session], *, run_id: int, error: BaseException) -> None:
    if isinstance(error, (DomainError, PipelineError)):
        message = str(error)
    elif isinstance(error, KeyboardInterrupt):
        message = "interrupted"
    else:
        message = f"internal error ({type(error).__name__})"
    with transaction(factory) as session:
        run = session.get(ProcessingRun, run_id)
        run.status, run.error, run.completed_at = "failed", message, utcnow()
