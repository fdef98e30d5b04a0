"""A flight's inspection report as PDF, CSV or JSON, its header and structure frame, its completeness, and the lead's
sign-off."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse

from iiw.server.api import SessionDep, SettingsDep
from iiw.server.auth.access import PrincipalDep, requires
from iiw.server.auth.service import Role
from iiw.server.db import transaction
from iiw.server.exports import attachment
from iiw.server.flights.service import get_flight
from iiw.server.reports.metadata import ReportMetadata, header_form, metadata_of
from iiw.server.reports.schemas import Completeness, HeaderForm, SignoffIn, SignoffOut, StructureFrameOut
from iiw.server.reports.service import (
    add_signoff,
    report_csv,
    report_json,
    report_pdf,
    set_report_metadata,
    set_structure_frame,
    signoffs,
)
from iiw.server.reports.signoff import signoff_status
from iiw.server.structures.frame import AXIS_UNITS, StructureFrame, frame_of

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


@router.get("/report/completeness", response_model=Completeness, summary="What the report still lacks")
def report_completeness(flight_id: str, session: SessionDep) -> Completeness:
    report = report_json(session, flight=get_flight(session, flight_id))
    return Completeness(**report["completeness"], draft=report["draft"])


@router.get("/report-metadata", response_model=ReportMetadata, summary="The report's header, entered per flight")
def get_report_metadata(flight_id: str, session: SessionDep) -> ReportMetadata:
    return metadata_of(get_flight(session, flight_id).report_metadata)


@router.get("/report-metadata/form", response_model=HeaderForm, summary="The header's fields and this flight's values")
def get_header_form(flight_id: str, session: SessionDep) -> HeaderForm:
    values = metadata_of(get_flight(session, flight_id).report_metadata)
    return HeaderForm.model_validate({"fields": header_form(), "values": values})


@router.put("/report-metadata", response_model=ReportMetadata, summary="Replace the report's header (inspectors)")
def put_report_metadata(flight_id: str, body: ReportMetadata, request: Request) -> ReportMetadata:
    with transaction(request.app.state.session_factory) as session:
        return set_report_metadata(session, flight=get_flight(session, flight_id), metadata=body)


@router.get("/structure-frame", response_model=StructureFrameOut, summary="The structure frame positions are given in")
def get_structure_frame(flight_id: str, session: SessionDep) -> StructureFrameOut:
    frame = frame_of(get_flight(session, flight_id).structure_frame)
    return StructureFrameOut(defined=frame is not None, frame=frame, units=list(AXIS_UNITS))


@router.put("/structure-frame", response_model=StructureFrameOut, summary="Define the structure frame (leads)")
@requires(Role.lead)
def put_structure_frame(flight_id: str, body: StructureFrame, request: Request) -> StructureFrameOut:
    with transaction(request.app.state.session_factory) as session:
        frame = set_structure_frame(session, flight=get_flight(session, flight_id), frame=body)
        return StructureFrameOut(defined=True, frame=frame, units=list(AXIS_UNITS))


@router.delete("/structure-frame", status_code=204, summary="Remove the structure frame (leads)")
@requires(Role.lead)
def delete_structure_frame(flight_id: str, request: Request) -> Response:
    with transaction(request.app.state.session_factory) as session:
        set_structure_frame(session, flight=get_flight(session, flight_id), frame=None)
    return Response(status_code=204)
