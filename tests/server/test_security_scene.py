"""The 3D scene at the edge: its page cannot be pointed elsewhere or run server-sent script, its viser server
admits only the console's proxy, picks are per user, and cross-site WebSockets are refused."""

from __future__ import annotations

import re

import pytest
import viser
from starlette.websockets import WebSocketDisconnect
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from iiw.server.scene.viser_client import VISER_CLIENT_HTML
from tests.support import api_client, sign_in_client, wait_for

VISER_PROTOCOL = f"viser-v{viser.__version__}"


def _directives(policy: str) -> dict[str, list[str]]:
    return {part.split()[0]: part.split()[1:] for part in policy.split(";") if part.strip()}


def test_the_scene_page_loads_only_same_origin_script_and_talks_only_to_the_console(ingested):
    settings, flight_id = ingested
    with api_client(settings, role="viewer") as client:
        page = client.get(f"/scene/{flight_id}/")
        assert page.status_code == 200 and "<script>" not in page.text and "data-p=" not in page.text
        policy = _directives(page.headers["content-security-policy"])
        assert policy["connect-src"] == ["'self'", "data:"] and policy["frame-ancestors"] == ["'self'"]
        assert policy["script-src"] == ["'self'", "'wasm-unsafe-eval'"]  # no inline, no eval: server-sent JS dies
        assert page.headers["x-content-type-options"] == "nosniff"
        for source in re.findall(r'(?:src|href)="([^"]+)"', page.text):
            assert source.startswith("/scene-client/")
            asset = client.get(source)
            assert asset.status_code == 200 and asset.headers["x-content-type-options"] == "nosniff"
        # What the page loads is viser's own bundle: the sizes its single-file build declares, a WebAssembly module.
        declared = dict(re.findall(r'data-(ss|cs)="(\d+)"', VISER_CLIENT_HTML.read_text()))
        assert len(client.get("/scene-client/viser.css").content) == int(declared["ss"])
        assert len(client.get("/scene-client/viser.js").content) == int(declared["cs"])
        assert client.get("/scene-client/zstd.wasm").content[:4] == b"\0asm"


def test_a_websocket_query_cannot_point_the_viewer_at_another_server(ingested):
    settings, flight_id = ingested
    with api_client(settings, role="viewer") as client:
        sent = client.get(f"/scene/{flight_id}/?websocket=ws://attacker:18998", follow_redirects=False)
        assert sent.status_code == 303 and sent.headers["location"] == f"/scene/{flight_id}/"


def test_the_viser_port_admits_no_one_but_the_console(ingested):
    settings, flight_id = ingested
    with api_client(settings, role="viewer") as client:
        port = client.get(f"/api/flights/{flight_id}/scene").json()["port"]
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[VISER_PROTOCOL], open_timeout=5) as socket:
            with pytest.raises(ConnectionClosed) as closed:
                socket.recv(timeout=5)  # closed before anything of the scene was sent
        assert closed.value.rcvd.code == 1008
        with client.websocket_connect(f"/scene/{flight_id}", subprotocols=[VISER_PROTOCOL]) as socket:
            assert len(socket.receive_bytes()) > 0  # through the proxy, with its ticket


def test_a_pick_belongs_to_the_user_who_made_it(ingested, flight):
    settings, flight_id = ingested
    with api_client(settings, role="inspector") as client:
        with client.websocket_connect(f"/scene/{flight_id}", subprotocols=[VISER_PROTOCOL]) as socket:
            socket.receive_bytes()
            scene = client.app.state.scenes.running(flight_id)
            user_id = _user_id(client.app, "test-inspector")
            (client_id,) = wait_for(
                lambda: scene.viewers.clients_of(user_id), timeout_s=10, what="the inspector's viser client"
            )
            finding = flight.findings[0]
            scene.pick(finding.id, client_id=client_id)  # what a click in that client's 3D view does
            assert client.get(f"/api/flights/{flight_id}/scene/picked").json() == {
                "count": 1,
                "finding_id": finding.id,
                "rivet_id": None,
            }
        sign_in_client(client, role="viewer")  # another user of the same console and scene
        assert client.get(f"/api/flights/{flight_id}/scene/picked").json() == {
            "count": 0,
            "finding_id": None,
            "rivet_id": None,
        }


def _user_id(app, name: str) -> int:
    from sqlalchemy import select

    from iiw.server.models import User

    with app.state.session_factory() as session:
        return session.scalar(select(User.id).where(User.name == name))


@pytest.mark.parametrize("path", ["/scene/{flight_id}", "/api/live"])
def test_cross_site_websockets_are_refused(ingested, path):
    settings, flight_id = ingested
    with api_client(settings, role="inspector") as client:
        with pytest.raises(WebSocketDisconnect) as refused:
            with client.websocket_connect(
                path.format(flight_id=flight_id), headers={"Origin": "http://evil.example"}
            ) as socket:
                socket.receive_bytes()
        assert refused.value.code == 4403
        # The console's own pages (same origin) and programs (no Origin) still get in.
        with client.websocket_connect(
            f"/scene/{flight_id}", subprotocols=[VISER_PROTOCOL], headers={"Origin": "http://testserver"}
        ) as socket:
            assert len(socket.receive_bytes()) > 0
