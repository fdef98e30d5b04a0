"""Findings: a flight's list and exports, and one finding with its observations."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Response
from fastapi.responses import JSONResponse

from iiw.server.api import TOTAL_HEADER, PageDep, SessionDep
from iiw.server.exports import attachment
from iiw.server.findings.evidence import evidence_frames
from iiw.server.findings.schemas import FindingDetail, FindingOut
from iiw.server.findings.service import (
    FindingFilter,
    SortKey,
    export_csv,
    export_json,
    findings_page,
    get_finding,
)
from iiw.server.flights.service import get_flight

router = APIRouter(tags=["findings"])
# ?all=true: also the weak-evidence findings.
WeakToo = Annotated[
    bool, Query(alias="all", description="Also the weak-evidence findings, below the run's reporting threshold")
]


@router.get(
    "/api/flights/{flight_id}/findings",
    response_model=list[FindingOut],
    summary="A flight's findings, a page at a time (the first thousand unless limit and offset say otherwise)",
    responses={200: {"headers": {TOTAL_HEADER: {"description": "How many findings the whole list holds."}}}},
)
def findings(
    flight_id: str,
    session: SessionDep,
    response: Response,
    page: PageDep,
    sort: SortKey = "confidence",
    min_confidence: Annotated[float | None, Query(ge=0, le=1, description="Only findings at least this sure")] = None,
    kind: Annotated[list[str], Query(description="Only these classes (repeat the parameter)")] = [],  # noqa: B006
    status: Annotated[list[str], Query(description="Only these statuses (repeat the parameter)")] = [],  # noqa: B006
    min_length_mm: Annotated[float | None, Query(ge=0)] = None,
    max_length_mm: Annotated[float | None, Query(ge=0)] = None,
    run: Annotated[int | None, Query(ge=1, description="Processing run number; default: the reported run")] = None,
    include_weak: WeakToo = False,
) -> list[FindingOut]:
    where = FindingFilter(
        min_confidence=min_confidence,
        kinds=tuple(kind),
        statuses=tuple(status),
        min_length_mm=min_length_mm,
        max_length_mm=max_length_mm,
    )
    flight = get_flight(session, flight_id)
    found = findings_page(
        session,
        flight_id=flight.id,
        limit=page.limit,
        offset=page.offset,
        sort=sort,
        where=where,
        run=run,
        include_weak=include_weak,
    )
    response.headers[TOTAL_HEADER] = str(found.total)
    return [FindingOut.of(f) for f in found.findings]


@router.get("/api/flights/{flight_id}/findings.json", summary="Export a flight's findings as JSON")
def findings_json(flight_id: str, session: SessionDep, include_weak: WeakToo = False) -> Response:
    flight = get_flight(session, flight_id)
    return _download(
        export_json(session, flight=flight, include_weak=include_weak), filename=f"{flight.name}-findings.json"
    )


@router.get(
    "/api/flights/{flight_id}/findings.csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}},
    summary="Export a flight's findings as CSV",
)
def findings_csv(flight_id: str, session: SessionDep, include_weak: WeakToo = False) -> Response:
    flight = get_flight(session, flight_id)
    return Response(
        export_csv(session, flight=flight, include_weak=include_weak),
        media_type="text/csv; charset=utf-8",
        headers=attachment(f"{flight.name}-findings.csv"),
    )


@router.get("/api/findings/{finding_id}", response_model=FindingDetail, summary="One finding with its observations")
def finding(finding_id: int, session: SessionDep) -> FindingDetail:
    return FindingDetail.of_finding(get_finding(session, finding_id=finding_id))


@router.get("/api/findings/{finding_id}/evidence", summary="The frames that saw a finding or could have, with its line")
def finding_evidence(finding_id: int, session: SessionDep) -> dict[str, Any]:
    """Per frame that detected the finding or could have and did not: its index, whether it detected it, and the
    finding's crack line projected into it ([[u, v], ...] pixels), for the console's "seen in k of n" strip."""
    return evidence_frames(session, finding_id=finding_id)


def _download(body: dict[str, Any], *, filename: str) -> Response:
    return JSONResponse(body, headers=attachment(filename))
