"""WebSocket /api/live (a vehicle pushes a live session) and the live flight's status and filtered view.

Every frame that arrives is stored; the session's frame policy picks the frames to process, and those are
processed and committed in frame order (server.live.stages). Back-pressure: stored frames wait for the policy in
a bounded queue (Settings.live_queue_frames); a frame that finds it full is stored but not processed, counted on
the flight (dropped_frames) and reported to the vehicle at once ({"type": "dropped"}), so an overload is never
silent. Frames are never reordered, merged or half-stored.
"""

from __future__ import annotations

import asyncio
import json
import logging

import cv2
from fastapi import APIRouter, Query, Request, Response, WebSocket, WebSocketDisconnect
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

from iiw.pipelines.enhance.chain import FilterChain
from iiw.pipelines.errors import PipelineError
from iiw.pipelines.flight import PipelineChoice
from iiw.server.api import SessionDep, SettingsDep
from iiw.server.auth.access import requires
from iiw.server.auth.service import Role
from iiw.server.edge import MessageRate, check_chain_length
from iiw.server.errors import BadInput, DomainError
from iiw.server.frames.storage import load_colour
from iiw.server.images import check_pixels
from iiw.server.live.schemas import LiveStatus, StartMessage
from iiw.server.live.service import LiveSession, live_flight, start_session
from iiw.server.live.stages import FrameStages
from iiw.server.models import Flight

router = APIRouter(prefix="/api/live", tags=["live"])
logger = logging.getLogger(__name__)


class _Channel:
    """Sends to the vehicle from the receiver and the worker without interleaving."""

    def __init__(self, websocket: WebSocket):
        self.websocket = websocket
        self.lock = asyncio.Lock()
        self.open = True

    async def send(self, message: dict) -> None:
        if not self.open:
            return
        async with self.lock:
            try:
                await self.websocket.send_text(json.dumps(message))
            except (WebSocketDisconnect, RuntimeError):
                self.open = False


@router.websocket("")
@requires(Role.inspector)
async def live_session(websocket: WebSocket) -> None:
    """One vehicle's session: a start message, binary frames, an end message (docs/live-protocol.md)."""
    await websocket.accept()
    channel = _Channel(websocket)
    app = websocket.app
    settings = app.state.settings
    try:
        start = StartMessage.model_validate_json(await websocket.receive_text())
        camera = start.camera.model()
        check_pixels((camera.width, camera.height), max_pixels=settings.max_image_pixels, what="the live camera")
        check_chain_length(start.pipeline.chain, max_steps=settings.max_chain_steps)
        choice = PipelineChoice(
            detector=start.pipeline.detector,
            params=start.pipeline.params,
            chain=tuple(start.pipeline.chain),
            localization={"gate_m": start.pipeline.gate_mm / 1000.0},
            frame_policy=start.pipeline.frame_policy,
        )
        session = await run_in_threadpool(
            start_session,
            app.state.session_factory,
            data_dir=settings.data_dir,
            name=start.name,
            structure=start.structure,
            camera=camera,
            choice=choice,
        )
    except ValidationError as error:
        first = error.errors()[0]
        await _refuse(channel, f"start message: {'.'.join(map(str, first['loc']))}: {first['msg']}")
        return
    except (DomainError, PipelineError) as error:
        await _refuse(channel, str(error))
        return
    except (WebSocketDisconnect, KeyError):
        return
    stages = FrameStages(
        session,
        channel.send,
        queue_frames=settings.live_queue_frames,
        workers=settings.live_workers,
        refresh_scene=lambda: _refresh_scene(app, session),
    )
    open_sessions: dict[int, LiveSession] = app.state.live_sessions
    open_sessions[session.flight_id] = session
    try:
        try:
            await stages.open()
        except Exception as error:  # no worker process could start (memory, the process limit)
            logger.exception("live flight %d: the processing did not start", session.flight_id)
            await _end(session, channel, failure=f"the console could not start processing ({error})")
        else:
            await channel.send(
                {"type": "started", "flight_id": session.flight_id, "queue_frames": settings.live_queue_frames}
            )
            reason = await _receive_frames(websocket, stages, max_per_s=settings.live_max_frames_per_s)
            await _end(session, channel, failure=await stages.close() or reason)
    finally:
        open_sessions.pop(session.flight_id, None)
    await run_in_threadpool(_refresh_scene, app, session)
    if channel.open:
        try:
            await websocket.close()
        except (WebSocketDisconnect, RuntimeError):  # the vehicle closed first, having had its answer
            pass


async def _receive_frames(websocket: WebSocket, stages: FrameStages, *, max_per_s: float) -> str | None:
    """Hand each frame message to the stages until the end message; returns why the session cannot end
    normally (None when it can)."""
    received = 0
    rate = MessageRate(max_per_s)
    try:
        while stages.failure is None:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return "the vehicle disconnected without ending the session"
            if not rate.allow():
                return f"more than {max_per_s:g} messages a second (IIW_LIVE_MAX_FRAMES_PER_S)"
            if message.get("bytes") is not None:
                await stages.arrive(received, message["bytes"])
                received += 1
            elif json.loads(message.get("text") or "{}").get("type") == "end":
                return None
    except (WebSocketDisconnect, json.JSONDecodeError):
        return "the vehicle disconnected or sent a malformed message"
    return None  # a stage failed: close() says why


async def _end(session: LiveSession, channel: _Channel, *, failure: str | None) -> None:
    """Complete (settle the findings) or fail the flight, and tell the vehicle."""
    if failure is not None:
        await run_in_threadpool(session.fail, failure)
        await channel.send({"type": "error", "message": failure})
        return
    await run_in_threadpool(session.finish)
    latency = session.latency_summary()
    await channel.send(
        {
            "type": "complete",
            "flight_id": session.flight_id,
            "frames": session.next_index,
            "processed": session.processed,
            "skipped": session.skipped,
            "dropped": session.dropped,
            "latency_ms": {"median": latency.median_ms, "p95": latency.p95_ms},
        }
    )


def _refresh_scene(app, session: LiveSession) -> None:
    """Bring the flight's running 3D scene up to date with what is committed (nothing if no one opened it)."""
    scenes = app.state.scenes
    if scenes.running(session.flight_id) is None:
        return
    with app.state.session_factory() as db:
        scenes.refresh(db, data_dir=app.state.settings.data_dir, flight=db.get(Flight, session.flight_id))


async def _refuse(channel: _Channel, message: str) -> None:
    await channel.send({"type": "error", "message": message})
    await channel.websocket.close(code=1008)


@router.get("/{flight_id}", response_model=LiveStatus, summary="A live session's state")
def live_status(flight_id: int, session: SessionDep, request: Request) -> LiveStatus:
    flight = live_flight(session, flight_id)
    status = LiveStatus(
        flight_id=flight.id,
        status=flight.status,
        frame_count=flight.frame_count,
        dropped_frames=flight.dropped_frames,
        status_detail=flight.status_detail,
        last_frame_at=flight.last_frame_at.isoformat() if flight.last_frame_at else None,
    )
    open_session: LiveSession | None = request.app.state.live_sessions.get(flight_id)
    if open_session is not None:
        return status.model_copy(
            update={
                "dropped_frames": open_session.dropped,
                "processed_frames": open_session.processed,
                "skipped_frames": open_session.skipped,
                "latency": open_session.latency_summary(),
            }
        )
    processed = flight.runs[0].pipeline.get("frame_policy", {}).get("processed_frames")
    if processed is None:  # the session did not end here (its server stopped): its counts were not kept
        return status
    return status.model_copy(
        update={
            "processed_frames": len(processed),
            "skipped_frames": flight.frame_count - len(processed) - flight.dropped_frames,
        }
    )


@router.get(
    "/{flight_id}/view.jpg", summary="The latest live frame through a filter chain (JPEG)", response_class=Response
)
def live_view(
    flight_id: int,
    session: SessionDep,
    settings: SettingsDep,
    chain: str = Query("[]", description='filter chain, JSON: [{"name": ..., "params": {...}}]'),
) -> Response:
    flight = live_flight(session, flight_id)
    if not flight.frames:
        raise BadInput(f"live flight {flight_id} has no frame yet")
    try:
        steps = json.loads(chain)
    except json.JSONDecodeError as error:
        raise BadInput(f"chain is not valid JSON ({error.msg})") from None
    if not isinstance(steps, list):
        raise BadInput("chain must be a JSON list of {name, params} steps")
    check_chain_length(steps, max_steps=settings.max_chain_steps)
    enhanced, _ = FilterChain.of(steps).apply(load_colour(settings.data_dir, flight.frames[-1].colour_path))
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(enhanced, cv2.COLOR_RGB2BGR))
    return Response(content=data.tobytes(), media_type="image/jpeg", headers={"Cache-Control": "no-store"})
