"""In Debian's chromium: the 3D scene still works under its Content-Security-Policy (the viewer connects through
the console's proxy, shows the markers, a click is followed by the page), a `?websocket=` link cannot point it
elsewhere, and `/login?next=` never leaves the console."""

from __future__ import annotations

import re

import pytest
from sqlalchemy import select

from iiw.server.db import upgrade
from iiw.server.models import User
from tests.support import TEST_PASSWORD, LiveServer, account_name, browser_tests, ensure_user, ingest_into, wait_for

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

SELECTED = "id => document.getElementById('finding-facts').innerText.includes(`F${id} ·`)"
PATIENT = {"polling": 100, "timeout": 60000}


@pytest.fixture(scope="module")
def console(tmp_path_factory, tiny_recording, database_backend):
    from iiw.server.config import Settings

    if database_backend != "sqlite":
        pytest.skip("the browser tests run on SQLite")
    root = tmp_path_factory.mktemp("security-browser")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8590)
    return settings, ingest_into(settings, tiny_recording)


def _user_id(live: LiveServer, role: str) -> int:
    with live.app.state.session_factory() as session:
        return session.scalar(select(User.id).where(User.name == account_name(role)))


def test_the_scene_works_under_its_policy_and_follows_only_its_users_clicks(console, browser):
    settings, flight_id = console
    with LiveServer(settings) as live:
        ensure_user(live.app, name=account_name("inspector"), role="inspector")
        page = browser.new_page(role="inspector", viewport={"width": 1400, "height": 1000})
        refused: list[str] = []
        page.on("console", lambda message: refused.append(message.text) if "Content Security" in message.text else 0)
        page.goto(f"{live.url}/flights/{flight_id}")
        scene = wait_for(lambda: live.app.state.scenes.running(flight_id), timeout_s=60, what="the 3D scene")
        inspector = _user_id(live, "inspector")
        clients = wait_for(lambda: scene.viewers.clients_of(inspector), timeout_s=90, what="the viewer's connection")
        assert scene.facts  # the flight's findings are drawn
        finding_id = next(iter(scene.facts))
        scene.pick(finding_id, client_id=min(clients))  # what a click on the marker in that viewer does
        page.wait_for_function(SELECTED, arg=finding_id, **PATIENT)
        frame = next(f for f in page.frames if "/scene/" in f.url)
        assert frame.evaluate("typeof globalThis.__viserZstdWasm") == "object"  # the client's loader ran
        assert not refused, refused
        page.close()


def test_a_websocket_link_cannot_point_the_viewer_elsewhere(console, browser):
    settings, flight_id = console
    with LiveServer(settings) as live:
        page = browser.new_page(role="viewer")
        page.goto(f"{live.url}/scene/{flight_id}/?websocket=ws%3A%2F%2Fattacker.invalid%3A18998")
        assert "attacker" not in page.url
        scene = wait_for(lambda: live.app.state.scenes.running(flight_id), timeout_s=60, what="the 3D scene")
        viewer = _user_id(live, "viewer")
        # The viewer's client (in its worker) connected to the console's proxy, which admitted it for this user.
        wait_for(lambda: scene.viewers.clients_of(viewer), timeout_s=90, what="the viewer's connection")
        page.close()


@pytest.mark.parametrize("next_path", ["/%5Cevil.example", "//evil.example", "https://evil.example/", "/\t/evil"])
def test_signing_in_never_goes_to_another_site(console, browser, next_path):
    settings, _ = console
    with LiveServer(settings) as live:
        ensure_user(live.app, name=account_name("viewer"), role="viewer")
        page = browser.new_page(role=None)
        page.goto(f"{live.url}/login?next={next_path}")
        page.fill("#login-name", account_name("viewer"))
        page.fill("#login-password", TEST_PASSWORD)
        page.click("#login-submit")
        page.wait_for_url(re.compile(rf"^{re.escape(live.url)}/$"))
        page.close()
