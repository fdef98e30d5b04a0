"""GET /api/flights/{flight_id}/frames..., the frame list, images, overlays and detections."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response

from iiw.server.api import TOTAL_HEADER, PageDep, SessionDep, SettingsDep
from iiw.server.flights.service import get_flight
from iiw.server.frames.schemas import DetectionOut, FrameOut, FrameTimelineOut
from iiw.server.frames.service import (
    camera_position,
    detection_counts,
    frame_count,
    frame_detections,
    frame_jpeg,
    frame_timeline,
    get_frame,
    list_frames,
    overlay_jpeg,
)

router = APIRouter(prefix="/api/flights/{flight_id}/frames", tags=["frames"])
JPEG = {"content": {"image/jpeg": {}}, "description": "JPEG image"}
MAX_TIMELINE_BINS = 4000  # more than a screen has pixels across


@router.get(
    "",
    response_model=list[FrameOut],
    summary="The frames of a flight, in order, a page at a time (the first thousand unless limit and offset say "
    "otherwise)",
    responses={200: {"headers": {TOTAL_HEADER: {"description": "How many frames the flight has stored."}}}},
)
def frames(flight_id: str, session: SessionDep, response: Response, page: PageDep) -> list[FrameOut]:
    flight = get_flight(session, flight_id)
    counts = detection_counts(session, flight_id=flight.id)
    response.headers[TOTAL_HEADER] = str(frame_count(session, flight_id=flight.id))
    return [
        FrameOut(
            index=frame.index,
            timestamp=frame.timestamp,
            position=None if flight.camera is None else camera_position(frame, flight.camera),
            detection_count=counts.get(frame.index, 0),
        )
        for frame in list_frames(session, flight_id=flight.id, limit=page.limit, offset=page.offset)
    ]


@router.get("/timeline", response_model=FrameTimelineOut, summary="A flight's frames in brief, for its timeline")
def timeline(
    flight_id: str,
    session: SessionDep,
    bins: Annotated[int, Query(ge=1, le=MAX_TIMELINE_BINS, description="Most stretches of frames")] = 1000,
) -> FrameTimelineOut:
    flight = get_flight(session, flight_id)
    return FrameTimelineOut.of(frame_timeline(session, flight_id=flight.id, bins=bins))


@router.get("/{index}/image", response_class=Response, responses={200: JPEG}, summary="The stored colour frame")
def image(flight_id: str, index: int, session: SessionDep, settings: SettingsDep) -> Response:
    frame = get_frame(session, flight_id=get_flight(session, flight_id).id, index=index)
    return Response(frame_jpeg(data_dir=settings.data_dir, frame=frame), media_type="image/jpeg")


@router.get(
    "/{index}/overlay",
    response_class=Response,
    responses={200: JPEG},
    summary="The colour frame with its detections drawn",
)
def overlay(flight_id: str, index: int, session: SessionDep, settings: SettingsDep) -> Response:
    frame = get_frame(session, flight_id=get_flight(session, flight_id).id, index=index)
    return Response(overlay_jpeg(session, data_dir=settings.data_dir, frame=frame), media_type="image/jpeg")


@router.get("/{index}/detections", response_model=list[DetectionOut], summary="A frame's detections")
def detections(flight_id: str, index: int, session: SessionDep) -> list[DetectionOut]:
    frame = get_frame(session, flight_id=get_flight(session, flight_id).id, index=index)
    return [DetectionOut.of(item) for item in frame_detections(session, frame=frame)]
