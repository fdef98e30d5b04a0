"""Storing a run's rivets (inside the caller's transaction) and reading them back."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from iiw.pipelines.geometry.fusion import fuse_observations
from iiw.pipelines.processing import FrameResult
from iiw.server.errors import NotFound
from iiw.server.models import ProcessingRun, Rivet, RivetSighting
from iiw.server.runs.service import get_run

# Rivets sit 25-30 mm apart along a row: sightings closer than this in the world are one rivet.
RIVET_GATE_M = 0.008


def store_rivets(session: Session, *, run: ProcessingRun, results: list[tuple[int, FrameResult]]) -> None:
    """Add the rivets of `results` ((frame row id, FrameResult), frames in order) to `run`.

    Sightings with a world position are fused across frames (one per frame at most); each one without gets a
    rivet of its own, with no world position.
    """
    session.flush()  # the run and its flight have their ids
    located, unlocated = [], []
    for frame_id, result in results:
        for sighting in result.rivets:
            (located if sighting.observation is not None else unlocated).append((frame_id, result.index, sighting))
    clusters = fuse_observations(
        [s.observation for _, _, s in located], gate_m=RIVET_GATE_M, frames=[index for _, index, _ in located]
    )
    groups = [([located[i] for i in cluster.members], cluster.position) for cluster in clusters]
    groups += [([item], None) for item in unlocated]
    for members, position in groups:
        x, y, z = (None, None, None) if position is None else (float(v) for v in position)
        rivet = Rivet(flight_id=run.flight_id, run_id=run.id, x=x, y=y, z=z, observation_count=len(members))
        for frame_id, _, sighting in members:
            where = sighting.observation.position if sighting.observation is not None else (None, None, None)
            rivet.sightings.append(
                RivetSighting(
                    frame_id=frame_id,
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
