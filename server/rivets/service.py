"""Storing a run's rivets (inside the caller's transaction) and reading them back."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from iiw.pipelines.flight import FusedRivet
from iiw.pipelines.processing import FrameResult
from iiw.server.errors import NotFound
from iiw.server.models import ProcessingRun, Rivet, RivetSighting
from iiw.server.runs.service import get_run


def store_rivets(
    session: Session,
    *,
    run: ProcessingRun,
    rivets: Sequence[FusedRivet],
    frame_ids: Sequence[int],
    results: Sequence[FrameResult],
) -> None:
    """Add the fused `rivets` (pipelines.flight.FlightFindings.rivets) of `results` (frame_ids: each one's frame
    row) to `run`, each with its sightings."""
    session.flush()  # the run and its flight have their ids
    for fused in rivets:
        x, y, z = (None, None, None) if fused.position is None else (float(v) for v in fused.position)
        rivet = Rivet(flight_id=run.flight_id, run_id=run.id, x=x, y=y, z=z, observation_count=len(fused.sightings))
        for frame, number in fused.sightings:
            sighting = results[frame].rivets[number]
            where = sighting.observation.position if sighting.observation is not None else (None, None, None)
            rivet.sightings.append(
                RivetSighting(
                    frame_id=frame_ids[frame],
                    u=float(sighting.x),
                    v=float(sighting.y),
                    radius_px=float(sighting.radius_px),
                    x=None if where[0] is None else float(where[0]),
                    y=None if where[1] is None else float(where[1]),
                    z=None if where[2] is None else float(where[2]),
                )
            )
        session.add(rivet)
    session.flush()


def list_rivets(session: Session, *, flight_id: int, run: int | None = None) -> list[Rivet]:
    """The rivets of run number `run` of a flight (default: its latest complete run), most often seen first."""
    run_id = get_run(session, flight_id=flight_id, number=run).id
    query = (
        select(Rivet)
        .where(Rivet.flight_id == flight_id, Rivet.run_id == run_id)
        .options(selectinload(Rivet.sightings))
        .order_by(Rivet.observation_count.desc(), Rivet.id)
    )
    return list(session.scalars(query))


def get_rivet(session: Session, *, flight_id: int, rivet_id: int) -> Rivet:
    rivet = session.get(Rivet, rivet_id)
    if rivet is None or rivet.flight_id != flight_id:
        raise NotFound(f"flight {flight_id} has no rivet with id {rivet_id}")
    return rivet
