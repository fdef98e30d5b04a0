"""Rivets: a flight's list (per processing run) and one rivet with its sightings."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from iiw.server.api import SessionDep
from iiw.server.flights.service import get_flight
from iiw.server.rivets.schemas import RivetOut
from iiw.server.rivets.service import get_rivet, list_rivets

router = APIRouter(tags=["rivets"])


@router.get("/api/flights/{flight_id}/rivets", response_model=list[RivetOut], summary="A flight's rivets")
def rivets(
    flight_id: str,
    session: SessionDep,
    run: Annotated[int | None, Query(ge=1, description="Processing run number; default: the latest complete")] = None,
) -> list[RivetOut]:
    return [RivetOut.of(r) for r in list_rivets(session, flight_id=get_flight(session, flight_id).id, run=run)]


@router.get("/api/flights/{flight_id}/rivets/{rivet_id}", response_model=RivetOut, summary="One rivet")
def rivet(flight_id: str, rivet_id: int, session: SessionDep) -> RivetOut:
    return RivetOut.of(get_rivet(session, flight_id=get_flight(session, flight_id).id, rivet_id=rivet_id))
