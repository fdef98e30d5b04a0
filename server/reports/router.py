"""A flight's inspection report as PDF, CSV or JSON, and the lead's sign-off."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse

from iiw.server.api import SessionDep, SettingsDep
from iiw.server.auth.access import PrincipalDep, requires
from iiw.server.auth.service import Role
from iiw.server.db import transaction
from iiw.server.exports import attachment
from iiw.server.flights.service import get_flight
from iiw.server.reports.schemas import SignoffIn, SignoffOut
from iiw.server.reports.service import add_signoff, report_csv, report_json, report_pdf, signoffs
from iiw.server.reports.signoff import signoff_status

router = APIRouter(prefix="/api/flights/{flight_id}", tags=["reports"])


@router.get(
    "/report.pdf",
    response_class=Response,
    responses={200: {"content": {"application/pdf": {}}}},
    summary="The inspection report as PDF",
)
def pdf(flight_id: str, session: SessionDep, settings: SettingsDep) -> Response:
    flight = get_flight(session, flight_id)
    return Response(
        report_pdf(session, flight=flight, data_dir=settings.data_dir),
        media_type="application/pdf",
        headers=attachment(f"{flight.name}-report.pdf"),
    )


@router.get(
    "/report.csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}},
    summary="The inspection report's rows as CSV",
)
def csv(flight_id: str, session: SessionDep) -> Response:
    flight = get_flight(session, flight_id)
    return Response(
        report_csv(session, flight=flight),
        media_type="text/csv; charset=utf-8",
        headers=attachment(f"{flight.name}-report.csv"),
    )


@router.get("/report.json", summary="The inspection report as JSON")
def json(flight_id: str, session: SessionDep) -> JSONResponse:
    flight = get_flight(session, flight_id)
    return JSONResponse(report_json(session, flight=flight), headers=attachment(f"{flight.name}-report.json"))


@router.get("/signoffs", response_model=list[SignoffOut], summary="The flight's sign-offs, oldest first")
def list_signoffs(flight_id: str, session: SessionDep) -> list[SignoffOut]:
    flight = get_flight(session, flight_id)
    return [
        SignoffOut.of(s, signoff_status(session, flight=flight, signoff=s))
        for s in signoffs(session, flight_id=flight.id)
    ]


@router.post(
    "/signoffs",
    response_model=SignoffOut,
    status_code=201,
    responses={409: {"description": "A reported finding has no disposition yet"}},
    summary="Sign the reported run and its reviews off (leads)",
)
@requires(Role.lead)
def sign_off(flight_id: str, body: SignoffIn, request: Request, principal: PrincipalDep) -> SignoffOut:
    with transaction(request.app.state.session_factory) as session:
        flight = get_flight(session, flight_id)
        signoff = add_signoff(session, flight=flight, lead=principal.name, statement=body.statement)
        return SignoffOut.of(signoff, signoff_status(session, flight=flight, signoff=signoff))
