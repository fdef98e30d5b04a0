"""The flight's 3D scene: where it is, its viewer page and the proxied WebSocket the viewer talks to.

The viewer page is the console's own (server.scene.viser_client): it takes no query parameter, so nothing in a link
can point the viewer at another server, and its Content-Security-Policy lets it talk to the console only.
"""

from __future__ import annotations

from fastapi import APIRouter, Request, Response, WebSocket
from fastapi.responses import HTMLResponse, RedirectResponse
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from iiw.server.api import SessionDep, SettingsDep
from iiw.server.auth.access import PrincipalDep, public, requires
from iiw.server.auth.service import Role
from iiw.server.config import Settings
from iiw.server.errors import DomainError, NotFound
from iiw.server.flights.service import get_flight
from iiw.server.scene.drawing import FlightScene
from iiw.server.scene.proxy import relay
from iiw.server.scene.schemas import PickedOut, SceneFilterIn, SceneOut
from iiw.server.scene.servers import SceneServers
from iiw.server.scene.viewers import TICKET_HEADER, Pick
from iiw.server.scene.viser_client import ASSET_PREFIX, PAGE, SCENE_POLICY, client_assets

router = APIRouter(tags=["scene"])


@router.get("/api/flights/{flight_id}/scene", response_model=SceneOut, summary="Start (once) and locate the 3D scene")
def scene(flight_id: str, request: Request, session: SessionDep, settings: SettingsDep) -> SceneOut:
    scenes: SceneServers = request.app.state.scenes
    flight = get_flight(session, flight_id)
    running = scenes.open(session, data_dir=settings.data_dir, flight=flight)
    return SceneOut(url=f"/scene/{flight.id}/", port=running.port)


# Your 3D view is your own (its selection, camera and filter change no one else's), so a viewer may set it too.
@router.post(
    "/api/flights/{flight_id}/scene/focus/{finding_id}",
    status_code=204,
    summary="Select a finding in your 3D view and turn your viewers' cameras to it",
)
@requires(Role.viewer)
def focus(
    flight_id: str,
    finding_id: int,
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    principal: PrincipalDep,
) -> None:
    opened = _flight_scene(request, session, settings, flight_id)
    opened.focus(finding_id, user_id=principal.user_id)


@router.get(
    "/api/flights/{flight_id}/scene/picked",
    response_model=PickedOut,
    summary="The finding or rivet you last clicked in the 3D view (the page polls it to follow)",
)
def picked(flight_id: str, request: Request, session: SessionDep, principal: PrincipalDep) -> PickedOut:
    scene = request.app.state.scenes.running(get_flight(session, flight_id).id)
    pick = scene.viewers.picked(principal.user_id) if scene is not None else Pick()
    return PickedOut(count=pick.count, finding_id=pick.finding_id, rivet_id=pick.rivet_id)


@router.post(
    "/api/flights/{flight_id}/scene/view-frame/{position}",
    status_code=204,
    summary="Put your 3D viewers' cameras at the pose of a frame (0-based position in the flight)",
)
@requires(Role.viewer)
def view_frame(
    flight_id: str,
    position: int,
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    principal: PrincipalDep,
) -> None:
    opened = _flight_scene(request, session, settings, flight_id)
    opened.view_frame(position, user_id=principal.user_id)


@router.put(
    "/api/flights/{flight_id}/scene/filter",
    status_code=204,
    summary="Choose which finding markers your own 3D view shows",
)
@requires(Role.viewer)
def scene_filter(
    flight_id: str,
    body: SceneFilterIn,
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    principal: PrincipalDep,
) -> None:
    opened = _flight_scene(request, session, settings, flight_id)
    opened.set_filter(body.marker_filter(), user_id=principal.user_id)


@router.get(f"{ASSET_PREFIX}/{{name}}", include_in_schema=False)
@public
def scene_client_asset(name: str) -> Response:
    """The viser client's files (the same for everyone, nothing of a flight's)."""
    asset = client_assets().get(name)
    if asset is None:
        raise NotFound(f"no scene client file {name!r}")
    return Response(asset.body, media_type=asset.media_type, headers={"Cache-Control": "private, max-age=3600"})


@router.get("/scene/{flight_id}", include_in_schema=False)
def scene_page_redirect(flight_id: int) -> RedirectResponse:
    # The viewer derives its WebSocket address from its own URL minus the trailing slash.
    return RedirectResponse(f"/scene/{flight_id}/")


@router.get("/scene/{flight_id}/", include_in_schema=False)
def scene_page(flight_id: int, request: Request, session: SessionDep) -> Response:
    get_flight(session, flight_id)
    if request.url.query:
        # The viser client reads settings (its server's address among them) from the query: serve none of them.
        return RedirectResponse(f"/scene/{flight_id}/", status_code=303)
    return HTMLResponse(PAGE, headers={"Content-Security-Policy": SCENE_POLICY, "Cache-Control": "no-store"})


@router.websocket("/scene/{flight_id}")
async def scene_socket(websocket: WebSocket, flight_id: int, principal: PrincipalDep) -> None:
    try:
        running = await run_in_threadpool(_open_scene, websocket, flight_id)
    except DomainError as error:
        await websocket.close(code=4000 + error.status, reason=str(error)[:120])
        return
    await relay(
        websocket,
        upstream_url=websocket.app.state.scenes.websocket_url(running),
        upstream_headers={TICKET_HEADER: running.viewers.issue(principal.user_id)},
        max_messages_per_s=websocket.app.state.settings.scene_max_messages_per_s,
    )


def _flight_scene(request: Request, session: Session, settings: Settings, flight_id: str) -> FlightScene:
    """The flight's running 3D scene, started if it is not running yet."""
    scenes: SceneServers = request.app.state.scenes
    return scenes.open(session, data_dir=settings.data_dir, flight=get_flight(session, flight_id))


def _open_scene(websocket: WebSocket, flight_id: int) -> FlightScene:
    with websocket.app.state.session_factory() as session:
        flight = get_flight(session, flight_id)
        return websocket.app.state.scenes.open(session, data_dir=websocket.app.state.settings.data_dir, flight=flight)
