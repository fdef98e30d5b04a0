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

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from iiw.pipelines.errors import PipelineError
from iiw.pipelines.flight import FlightPipeline, PipelineChoice
from iiw.server.db import transaction
from iiw.server.errors import BadInput, Conflict, DomainError
from iiw.server.executor.service import FrameExecutor, InProcessExecutor
from iiw.server.executor.storage import FrameStorage, StoredFrame
from iiw.server.flights.cameras import camera_model
from iiw.server.flights.service import get_flight
from iiw.server.models import Flight, Frame, ProcessingRun, utcnow
from iiw.server.runs.results import store_results


@dataclass(frozen=True)
class StartedRun:
    """A run just created: its flight, number and database id, and the pipeline it will apply."""

    flight_id: int
    number: int
    run_id: int
    pipeline: FlightPipeline


def start_run(factory: sessionmaker[Session], *, flight_ref: int | str, choice: PipelineChoice) -> StartedRun:
    """Validate `choice` and record a new running run of the flight (numbered after its last one)."""
    pipeline = choice.resolve()
    try:
        return _record_run(factory, flight_ref=flight_ref, pipeline=pipeline)
    except IntegrityError:
        raise Conflict("another run of this flight was started at the same moment; start this one again") from None


def _record_run(factory: sessionmaker[Session], *, flight_ref: int | str, pipeline: FlightPipeline) -> StartedRun:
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
    server.executor for a Dask cluster); the pipeline fuses their results here, on the coordinator, which
    writes them."""
    executor = executor or InProcessExecutor(FrameStorage(str(data_dir)))
    try:
        with factory() as session:
            flight = session.get_one(Flight, started.flight_id)
            camera = camera_model(flight.camera)
            frames = list(flight.frames)
        results = []
        processed = executor.process([StoredFrame.of(row) for row in frames], pipeline=started.pipeline, camera=camera)
        for done, result in enumerate(processed, start=1):
            results.append(result)
            with transaction(factory) as session:
                session.get_one(ProcessingRun, started.run_id).frames_done = done
            if progress is not None:
                progress(done, len(frames))
        with transaction(factory) as session:
            run = session.get_one(ProcessingRun, started.run_id)
            store_results(
                session,
                run=run,
                pipeline=started.pipeline,
                frame_ids=[row.id for row in frames],
                results=results,
                fused=started.pipeline.fuse(results),
            )
            run.status = "complete"
            run.completed_at = utcnow()
    except BaseException as error:
        _mark_failed(factory, run_id=started.run_id, error=error)
        raise


def _mark_failed(factory: sessionmaker[Session], *, run_id: int, error: BaseException) -> None:
    if isinstance(error, (DomainError, PipelineError)):
        message = str(error)
    elif isinstance(error, KeyboardInterrupt):
        message = "interrupted"
    else:
        message = f"internal error ({type(error).__name__})"
    with transaction(factory) as session:
        run = session.get_one(ProcessingRun, run_id)
        run.status, run.error, run.completed_at = "failed", message, utcnow()


def rerun_choice(
    flight: Flight, *, detector: str, params: dict, chain: list[dict], gate_m: float | None = None
) -> PipelineChoice:
    """What a new run of `flight` applies: the given detector and chain, with the localization (locator, gates,
    fusion rules) and stereo matching the flight was ingested with; gate_m (metres) replaces its fusion gate.
    A new run processes every stored frame, those the ingest's frame policy skipped too."""
    kept = flight.pipeline or {}
    localization = dict(kept.get("localization", {}).get("params", {}))
    localization["gate_m"] = flight.fusion_gate_m if gate_m is None else gate_m
    return PipelineChoice(
        detector=detector,
        params=params,
        chain=tuple(chain),
        localization=localization,
        stereo=dict(kept.get("stereo", {}).get("params", {})),
        frame_policy={"mode": "every_frame"},
    )
