"""Looking processing runs up. A flight's findings, detections and counts are those of one run: by default its
reported run (Flight.reported_run: run 1, the ingest, until a lead promotes another)."""

from __future__ import annotations

from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from iiw.server.errors import NotFound
from iiw.server.models import Flight, ProcessingRun


def list_runs(session: Session, *, flight_id: int) -> list[ProcessingRun]:
    """A flight's runs, by number."""
    return list(
        session.scalars(
            select(ProcessingRun).where(ProcessingRun.flight_id == flight_id).order_by(ProcessingRun.number)
        )
    )


def get_run(session: Session, *, flight_id: int, number: int | None = None) -> ProcessingRun:
    """Run `number` of the flight, or (None) its latest complete run; NotFound names what exists."""
    query = select(ProcessingRun).where(ProcessingRun.flight_id == flight_id)
    if number is None:
        query = query.where(ProcessingRun.status == "complete").order_by(ProcessingRun.number.desc()).limit(1)
    else:
        query = query.where(ProcessingRun.number == number)
    run = session.scalar(query)
    if run is None:
        count = session.scalar(select(func.count(ProcessingRun.id)).where(ProcessingRun.flight_id == flight_id))
        what = "no complete run" if number is None else f"no run {number}"
        raise NotFound(f"flight {flight_id} has {what} (it has {count} run{'' if count == 1 else 's'}, from 1)")
    return run


def reported_run_id(session: Session, *, flight_id: int) -> int | None:
    """Id of the flight's reported run once it is complete, None before (still ingesting, or the ingest failed).
    While a flight is live (server/live), its session's run counts: its findings show as each frame is committed."""
    return session.scalar(
        select(ProcessingRun.id)
        .join(Flight, Flight.id == ProcessingRun.flight_id)
        .where(
            ProcessingRun.flight_id == flight_id,
            ProcessingRun.number == Flight.reported_run,
            or_(ProcessingRun.status == "complete", Flight.status == "live"),
        )
    )


def reported_run(flight: Flight) -> ProcessingRun | None:
    """The flight's reported run among its loaded runs, None until it is complete."""
    return next((run for run in flight.runs if run.number == flight.reported_run and run.status == "complete"), None)
