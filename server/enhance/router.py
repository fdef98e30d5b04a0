"""POST /api/flights/{flight_id}/frames/{index}/preview and the flight's default chain."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from iiw.pipelines.enhance.chain import FilterChain
from iiw.server.api import SessionDep, SettingsDep
from iiw.server.auth.access import requires
from iiw.server.auth.service import Role
from iiw.server.db import transaction
from iiw.server.edge import check_chain_length
from iiw.server.enhance.schemas import ChainBody, ChainOut, PreviewRequest
from iiw.server.enhance.service import render_preview, save_default_chain
from iiw.server.flights.service import get_flight
from iiw.server.frames.service import get_frame

router = APIRouter(prefix="/api/flights/{flight_id}", tags=["enhance"])
IMAGE = {"content": {"image/jpeg": {}, "image/png": {}}, "description": "The rendered frame"}


@router.post(
    "/frames/{index}/preview",
    response_class=Response,
    responses={200: IMAGE},
    summary="A frame rendered through a filter chain, optionally with a detector's detections drawn (viewers too)",
)
# A POST only because the chain is a body: it computes an image and changes nothing, so a viewer may ask for it.
@requires(Role.viewer)
def preview(flight_id: str, index: int, body: PreviewRequest, session: SessionDep, settings: SettingsDep) -> Response:
    check_chain_length(body.chain, max_steps=settings.max_chain_steps)
    chain = FilterChain.of([step.model_dump() for step in body.chain])
    frame = get_frame(session, flight_id=get_flight(session, flight_id).id, index=index)
    rendered = render_preview(
        data_dir=settings.data_dir,
        frame=frame,
        chain=chain,
        detector=None if body.detector is None else body.detector.name,
        detector_params={} if body.detector is None else body.detector.params,
        image_format=body.format,
    )
    headers = {
        "Server-Timing": ", ".join(f"{k};dur={v:.2f}" for k, v in rendered.timings_ms.items()),
        "Cache-Control": "no-store",
    }
    if rendered.detection_count is not None:
        headers["X-Detection-Count"] = str(rendered.detection_count)
    return Response(rendered.content, media_type=rendered.media_type, headers=headers)


@router.get("/default-chain", response_model=ChainOut, summary="The flight's saved filter chain (used by new runs)")
def default_chain(flight_id: str, session: SessionDep) -> ChainOut:
    return ChainOut(chain=get_flight(session, flight_id).default_chain or [])


@router.put("/default-chain", response_model=ChainOut, summary="Save a filter chain as the flight's default")
def put_default_chain(flight_id: str, body: ChainBody, request: Request, settings: SettingsDep) -> ChainOut:
    check_chain_length(body.chain, max_steps=settings.max_chain_steps)
    chain = FilterChain.of([step.model_dump() for step in body.chain])
    with transaction(request.app.state.session_factory) as session:
        return ChainOut(chain=save_default_chain(session, flight=get_flight(session, flight_id), chain=chain))
