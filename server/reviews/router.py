"""Reviewing a finding (PATCH with its version) and reading its history."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from sqlalchemy.orm import Session

from iiw.server.api import SessionDep, SettingsDep
from iiw.server.auth.access import PrincipalDep
from iiw.server.db import transaction
from iiw.server.errors import NotFound
from iiw.server.findings.schemas import FindingDetail
from iiw.server.findings.service import get_finding
from iiw.server.models import Detection
from iiw.server.reviews.crops import CropView, detection_crop_jpeg
from iiw.server.reviews.schemas import DispositionOut, ReviewEventOut, ReviewIn, VocabularyOut
from iiw.server.reviews.service import DISPOSITIONS, SEVERITIES, STATUSES, review_history, update_review

router = APIRouter(prefix="/api", tags=["reviews"])


@router.patch(
    "/findings/{finding_id}/review",
    response_model=FindingDetail,
    responses={409: {"description": "The finding changed since that version"}},
    summary="Set a finding's disposition, severity or notes (inspectors)",
)
def review(finding_id: int, body: ReviewIn, request: Request, principal: PrincipalDep) -> FindingDetail:
    with transaction(request.app.state.session_factory) as session:
        finding = update_review(
            session, finding_id=finding_id, expected_version=body.version, actor=principal.name, changes=body.changes()
        )
        detail = FindingDetail.of_finding(finding)
    scene = request.app.state.scenes.running(detail.flight_id)
    if scene is not None:
        scene.restyle(detail.id, status=detail.status)
    return detail


@router.get(
    "/findings/{finding_id}/history",
    response_model=list[ReviewEventOut],
    summary="Every review change of a finding, oldest first",
)
def history(finding_id: int, session: SessionDep) -> list[ReviewEventOut]:
    get_finding(session, finding_id=finding_id)
    return [ReviewEventOut.of(e) for e in review_history(session, finding_id=finding_id)]


@router.get("/review-vocabulary", response_model=VocabularyOut, summary="Dispositions, severities and statuses")
def vocabulary() -> VocabularyOut:
    return VocabularyOut(
        dispositions=[DispositionOut(name=n, label=label, status=s) for n, (label, s) in DISPOSITIONS.items()],
        severities=list(SEVERITIES),
        statuses=list(STATUSES),
    )


@router.get(
    "/detections/{detection_id}/crop",
    response_class=Response,
    responses={200: {"content": {"image/jpeg": {}}, "description": "JPEG image"}},
    summary="A detection's crop, raw or enhanced by its run's filter chain, mask outlined",
)
def crop(detection_id: int, session: SessionDep, settings: SettingsDep, view: CropView = "raw") -> Response:
    return Response(
        detection_crop_jpeg(settings.data_dir, _detection(session, detection_id), view=view), media_type="image/jpeg"
    )


def _detection(session: Session, detection_id: int) -> Detection:
    detection = session.get(Detection, detection_id)
    if detection is None:
        raise NotFound(f"no detection with id {detection_id}")
    return detection
