"""Asking every detector for a second opinion on a finding or a region, and reading the opinions back."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from iiw.server.api import SessionDep, SettingsDep
from iiw.server.auth.access import PrincipalDep
from iiw.server.db import transaction
from iiw.server.second_opinion.schemas import RegionIn, SecondOpinionOut
from iiw.server.second_opinion.service import (
    get_verdict,
    opinions_of_finding,
    opinions_of_rivet,
    second_opinion_on_finding,
    second_opinion_on_region,
    second_opinion_on_rivet,
)

router = APIRouter(prefix="/api", tags=["second opinion"])


@router.post(
    "/findings/{finding_id}/second-opinions",
    response_model=SecondOpinionOut,
    status_code=201,
    summary="Run every registered detector on every frame that saw the finding (inspectors)",
)
def ask_about_finding(
    finding_id: int, request: Request, settings: SettingsDep, principal: PrincipalDep
) -> SecondOpinionOut:
    with transaction(request.app.state.session_factory) as session:
        opinion = second_opinion_on_finding(
            session, data_dir=settings.data_dir, finding_id=finding_id, actor=principal.name
        )
        return SecondOpinionOut.of(opinion)


@router.post(
    "/rivets/{rivet_id}/second-opinions",
    response_model=SecondOpinionOut,
    status_code=201,
    summary="Run every registered detector on every frame that saw the rivet (inspectors)",
)
def ask_about_rivet(
    rivet_id: int, request: Request, settings: SettingsDep, principal: PrincipalDep
) -> SecondOpinionOut:
    with transaction(request.app.state.session_factory) as session:
        opinion = second_opinion_on_rivet(session, data_dir=settings.data_dir, rivet_id=rivet_id, actor=principal.name)
        return SecondOpinionOut.of(opinion)


@router.get(
    "/rivets/{rivet_id}/second-opinions",
    response_model=list[SecondOpinionOut],
    summary="The second opinions asked about a rivet, oldest first",
)
def rivet_opinions(rivet_id: int, session: SessionDep) -> list[SecondOpinionOut]:
    return [SecondOpinionOut.of(o) for o in opinions_of_rivet(session, rivet_id=rivet_id)]


@router.post(
    "/flights/{flight_id}/second-opinions",
    response_model=SecondOpinionOut,
    status_code=201,
    summary="Run every registered detector on every frame that saw a region, e.g. a rivet (inspectors)",
)
def ask_about_region(
    flight_id: str, body: RegionIn, request: Request, settings: SettingsDep, principal: PrincipalDep
) -> SecondOpinionOut:
    with transaction(request.app.state.session_factory) as session:
        opinion = second_opinion_on_region(
            session,
            data_dir=settings.data_dir,
            flight_ref=flight_id,
            center=body.center,
            radius_m=body.radius_m,
            actor=principal.name,
        )
        return SecondOpinionOut.of(opinion)


@router.get(
    "/findings/{finding_id}/second-opinions",
    response_model=list[SecondOpinionOut],
    summary="The second opinions asked about a finding, oldest first",
)
def finding_opinions(finding_id: int, session: SessionDep) -> list[SecondOpinionOut]:
    return [SecondOpinionOut.of(o) for o in opinions_of_finding(session, finding_id=finding_id)]


@router.get(
    "/second-opinions/{opinion_id}/verdicts/{verdict_id}/evidence",
    response_class=Response,
    responses={200: {"content": {"image/jpeg": {}}, "description": "JPEG image"}},
    summary="The crop a detector saw, its detections drawn",
)
def evidence(opinion_id: int, verdict_id: int, session: SessionDep) -> Response:
    verdict = get_verdict(session, opinion_id=opinion_id, verdict_id=verdict_id)
    return Response(verdict.evidence_jpeg, media_type="image/jpeg")
