"""GET a flight's findings matched against an earlier flight of the same structure."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from iiw.server.api import SessionDep
from iiw.server.comparison.schemas import ComparisonOut
from iiw.server.comparison.service import compare_flights
from iiw.server.flights.service import get_flight

router = APIRouter(tags=["across inspections"])


@router.get(
    "/api/flights/{flight_id}/comparison",
    response_model=ComparisonOut,
    summary="Findings matched with an earlier flight of the structure: found again, not found again, new, growth",
)
def comparison(
    flight_id: str,
    session: SessionDep,
    earlier: Annotated[int | None, Query(description="The earlier flight's id (default: the latest).")] = None,
    gate_mm: Annotated[
        float | None, Query(gt=0, le=1000, description="Matching distance (default: the flight's fusion gate).")
    ] = None,
) -> ComparisonOut:
    flight = get_flight(session, flight_id)
    return ComparisonOut.of(
        compare_flights(
            session, flight=flight, earlier_id=earlier, gate_m=None if gate_mm is None else gate_mm / 1000.0
        )
    )
