"""The flight's 3D scene: where it is, its viewer page and the proxied WebSocket the viewer talks to."""

from __future__ import annotations

from fastapi import APIRouter, Request, WebSocket
from fastapi.responses import FileResponse, RedirectResponse
from starlette.concurrency import run_in_threadpool

from iiw.server.api import SessionDep, SettingsDep
from iiw.server.errors import DomainError
from iiw.server.flights.service import get_flight
from iiw.server.scene.proxy import relay
from iiw.server.scene.schemas import PickedOut, SceneOut
from iiw.server.scene.service import VISER_CLIENT_HTML, FlightScene, SceneServers

router = APIRouter(tags=["scene"])


@router.get("/api/flights/{flight_id}/scene", response_model=SceneOut, summary="Start (once) and locate the 3D scene")
def scene(flight_id: str, request: Request, session: SessionDep, settings: SettingsDep) -> SceneOut:
    scenes: SceneServers = request.app.state.scenes
    flight = get_flight(session, flight_id)
    running = scenes.open(session, data_dir=settings.data_dir, flight=flight)
    return SceneOut(
        url=f"/scene/{flight.id}/", port=running.port, direct_url=f"http://{settings.viser_host}:{running.port}/"
    )


@router.post(
    "/api/flights/{flight_id}/scene/focus/{finding_id}",
    status_code=204,
    summary="Select a finding in the 3D scene and turn its viewers' cameras to it",
)
def focus(flight_id: str, finding_id: int, request: Request, session: SessionDep, settings: SettingsDep) -> None:
    scenes: SceneServers = request.app.state.scenes
    scenes.open(session, data_dir=settings.data_dir, flight=get_flight(session, flight_id)).focus(finding_id)


@router.get(
    "/api/flights/{flight_id}/scene/picked",
    response_model=PickedOut,
    summary="The finding last clicked in the 3D view (the page polls it to follow)",
)
def picked(flight_id: str, request: Request, session: SessionDep) -> PickedOut:
    scene = request.app.state.scenes.running(get_flight(session, flight_id).id)
    count, finding_id = scene.picked if scene is not None else (0, None)
    return PickedOut(count=count, finding_id=finding_id)


@router.post(
    "/api/flights/{flight_id}/scene/view-frame/{position}",
    status_code=204,
    summary="Put the 3D viewers' cameras at the pose of a frame (0-based position in the flight)",
)
def view_frame(flight_id: str, position: int, request: Request, session: SessionDep, settings: SettingsDep) -> None:
    scenes: SceneServers = request.app.state.scenes
    scenes.open(session, data_dir=settings.data_dir, flight=get_flight(session, flight_id)).view_frame(position)


@router.get("/scene/{flight_id}", include_in_schema=False)
def scene_page_redirect(flight_id: int) -> RedirectResponse:
    # The viewer derives its WebSocket address from its own URL minus the trailing slash.
    return RedirectResponse(f"/scene/{flight_id}/")


@router.get("/scene/{flight_id}/", include_in_schema=False)
def scene_page(flight_id: int, session: SessionDep) -> FileResponse:
    get_flight(session, flight_id)
    return FileResponse(VISER_CLIENT_HTML, media_type="text/html")


@router.websocket("/scene/{flight_id}")
async def scene_socket(websocket: WebSocket, flight_id: int) -> None:
    try:
        running = await run_in_threadpool(_open_scene, websocket, flight_id)
    except DomainError as error:
        await websocket.close(code=4000 + error.status, reason=str(error)[:120])
        return
    await relay(websocket, upstream_url=websocket.app.state.scenes.websocket_url(running))


def _open_scene(websocket: WebSocket, flight_id: int) -> FlightScene:
    with websocket.app.state.session_factory() as session:
        flight = get_flight(session, flight_id)
        return websocket.app.state.scenes.open(session, data_dir=websocket.app.state.settings.data_dir, flight=flight)
