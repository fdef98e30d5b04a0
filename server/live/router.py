"""WebSocket /api/live (a vehicle pushes a live session) and the live flight's status and filtered view.

Back-pressure policy: received frames wait in a bounded queue (Settings.live_queue_frames). When a frame arrives
while the queue is full, the oldest waiting frame is dropped to make room, counted and reported to the vehicle at
once ({"type": "dropped"}): what is processed next is always the newest frame, so the findings shown lag the
vehicle by about one processing time rather than by a full queue. Frames are never reordered, merged or
half-stored. The count is kept on the flight (dropped_frames).
"""

from __future__ import annotations

import asyncio
import json
import time

import cv2
from fastapi import APIRouter, Query, Response, WebSocket, WebSocketDisconnect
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
from iiw.server.live.protocol import decode_message
from iiw.server.live.schemas import LiveStatus, StartMessage
from iiw.server.live.service import LiveSession, live_flight, start_session
from iiw.server.models import Flight

router = APIRouter(prefix="/api/live", tags=["live"])
_END = object()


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
    queue: asyncio.Queue = asyncio.Queue(maxsize=settings.live_queue_frames)
    await channel.send({"type": "started", "flight_id": session.flight_id, "queue_frames": queue.maxsize})
    worker = asyncio.create_task(_process(session, queue, channel, refresh_scene=lambda: _refresh_scene(app, session)))
    received = dropped = 0
    reason = None
    rate = MessageRate(settings.live_max_frames_per_s)
    try:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                reason = "the vehicle disconnected without ending the session"
                break
            if not rate.allow():
                reason = f"more than {settings.live_max_frames_per_s:g} messages a second (IIW_LIVE_MAX_FRAMES_PER_S)"
                break
            if message.get("bytes") is not None:
                if queue.full():
                    stale, _, _ = queue.get_nowait()
                    dropped += 1
                    await channel.send({"type": "dropped", "sequence": stale, "dropped": dropped})
                queue.put_nowait((received, message["bytes"], time.monotonic()))
                received += 1
            elif json.loads(message.get("text") or "{}").get("type") == "end":
                break
            if worker.done():
                break
    except (WebSocketDisconnect, json.JSONDecodeError):
        reason = reason or "the vehicle disconnected or sent a malformed message"
    await queue.put(_END)
    failure = await worker
    reason = failure or reason
    if reason is None:
        await run_in_threadpool(session.finish, dropped=dropped)
        await channel.send(
            {"type": "complete", "flight_id": session.flight_id, "frames": session.next_index, "dropped": dropped}
        )
    else:
        await run_in_threadpool(session.fail, reason, dropped=dropped)
        await channel.send({"type": "error", "message": reason})
    await run_in_threadpool(_refresh_scene, app, session)
    if channel.open:
        try:
            await websocket.close()
        except (WebSocketDisconnect, RuntimeError):  # the vehicle closed first, having had its answer
            pass


async def _process(session: LiveSession, queue: asyncio.Queue, channel: _Channel, *, refresh_scene) -> str | None:
    """Process queued frames in order until the end marker; returns why the session failed, or None. After each
    frame's answer is sent, the flight's 3D scene (if open) shows the findings as they are now."""
    while True:
        item = await queue.get()
        if item is _END:
            return None
        sequence, data, received_at = item
        try:
            outcome = await run_in_threadpool(_decode_and_add, session, data)
        except BadInput as error:
            # A malformed frame is refused and reported; the session goes on with the next one.
            await channel.send({"type": "rejected", "sequence": sequence, "message": str(error)})
            continue
        except (DomainError, PipelineError, OSError) as error:
            return f"frame {sequence} could not be processed: {error}"
        await channel.send(
            {
                "type": "processed",
                "sequence": sequence,
                "index": outcome.index,
                "detections": outcome.detections,
                "findings": outcome.findings,
                "server_ms": round((time.monotonic() - received_at) * 1000.0, 1),
            }
        )
        await run_in_threadpool(refresh_scene)


def _decode_and_add(session: LiveSession, data: bytes):
    """Off the event loop: decoding a frame's PNGs takes as long as receiving several more frames."""
    frame, parts = decode_message(data, camera=session.camera, index=session.next_index)
    return session.add_frame(frame, parts=parts)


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
def live_status(flight_id: int, session: SessionDep) -> LiveStatus:
    flight = live_flight(session, flight_id)
    return LiveStatus(
        flight_id=flight.id,
        status=flight.status,
        frame_count=flight.frame_count,
        dropped_frames=flight.dropped_frames,
        status_detail=flight.status_detail,
        last_frame_at=flight.last_frame_at.isoformat() if flight.last_frame_at else None,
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
