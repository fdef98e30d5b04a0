"""GET a flight's findings matched against the same structure's earlier flights."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from iiw.server.api import SessionDep
from iiw.server.comparison.schemas import ComparisonOut, EarlierFlightOut, MatchOut
from iiw.server.comparison.service import DEFAULT_GATE_M, compare_with_earlier
from iiw.server.flights.service import get_flight

router = APIRouter(tags=["across inspections"])


@router.get(
    "/api/flights/{flight_id}/comparison",
    response_model=ComparisonOut,
    summary="Findings matched by position with the structure's earlier flights: growth and new ones",
)
def comparison(
    flight_id: str, session: SessionDep, gate_mm: Annotated[float, Query(gt=0, le=1000)] = DEFAULT_GATE_M * 1000
) -> ComparisonOut:
    earlier, matches = compare_with_earlier(session, flight=get_flight(session, flight_id), gate_m=gate_mm / 1000)
    return ComparisonOut(
        gate_mm=gate_mm,
        earlier_flights=[EarlierFlightOut(id=f.id, name=f.name) for f in earlier],
        new_count=sum(m.new for m in matches),
        matched_count=sum(not m.new for m in matches),
        matches=[MatchOut.of(m) for m in matches],
    )
