"""POST /api/uploads: a recording archive as the request body becomes a new flight."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request, status
from starlette.concurrency import run_in_threadpool

from iiw.server.api import SettingsDep
from iiw.server.auth.access import requires
from iiw.server.auth.service import Role
from iiw.server.flights.service import get_flight
from iiw.server.uploads.schemas import UploadedFlight
from iiw.server.uploads.service import ingest_upload, receive

router = APIRouter(prefix="/api/uploads", tags=["uploads"])

ARCHIVE_BODY = {
    "requestBody": {
        "required": True,
        "description": "A zip or tar (.tar, .tar.gz, .tar.bz2, .tar.xz) archive of one recording folder.",
        "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}},
    }
}


@router.post(
    "",
    response_model=UploadedFlight,
    status_code=status.HTTP_201_CREATED,
    openapi_extra=ARCHIVE_BODY,
    summary="Upload a recording archive and ingest it as a new flight",
    responses={
        409: {"description": "the same recording was uploaded or ingested before"},
        413: {"description": "over the upload limits"},
        422: {"description": "a refused archive"},
    },
)
@requires(Role.lead)
async def upload_recording(
    request: Request,
    settings: SettingsDep,
    name: str | None = Query(None, min_length=1, max_length=200, description="flight name (default the recording's)"),
    format: str = Query("auto", pattern=r"^[a-z0-9_-]{1,20}$", description="recording layout (default auto)"),
    allow_duplicate: bool = Query(False, description="ingest a recording already ingested once more (default 409)"),
) -> UploadedFlight:
    upload = await receive(request.stream(), settings=settings)
    factory = request.app.state.session_factory
    flight_id = await run_in_threadpool(
        ingest_upload,
        factory,
        upload=upload,
        settings=settings,
        name=name,
        format=format,
        allow_duplicate=allow_duplicate,
    )
    with factory() as session:
        flight = get_flight(session, flight_id)
        return UploadedFlight(
            flight_id=flight.id, name=flight.name, frame_count=flight.frame_count, upload_bytes=upload.size
        )
