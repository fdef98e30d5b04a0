"""GET /api/flights and /api/flights/{flight_id}."""

from __future__ import annotations

from fastapi import APIRouter

from iiw.server.api import SessionDep
from iiw.server.flights.schemas import FlightDetail, FlightListItem
from iiw.server.flights.service import get_flight, list_flights
from iiw.server.frames.service import detection_counts

router = APIRouter(prefix="/api/flights", tags=["flights"])


@router.get("", response_model=list[FlightListItem], summary="Every flight, newest first, with what is left to review")
def flights(session: SessionDep) -> list[FlightListItem]:
    return [FlightListItem.of_flight(session, flight) for flight in list_flights(session)]


@router.get("/{flight_id}", response_model=FlightDetail, summary="One flight by id or name")
def flight(flight_id: str, session: SessionDep) -> FlightDetail:
    found = get_flight(session, flight_id)
    detections = sum(detection_counts(session, flight_id=found.id).values())
    return FlightDetail.of_flight(session, found, detection_count=detections)
