"""The inspector's console in Debian's chromium: sign in, triage every finding from the keyboard, the 3D marker
follows, a second opinion, the PDF report downloaded; a viewer cannot change a disposition."""

from __future__ import annotations

import io
import re

import pytest
from pypdf import PdfReader
from sqlalchemy import select

from iiw.server.db import upgrade
from iiw.server.models import User
from iiw.server.scene.drawing import STATUS_COLOURS
from tests.support import (
    LiveServer,
    account_name,
    browser_tests,
    ensure_user,
    ingest_into,
    sign_in_page,
    wait_for,
)

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")


@pytest.fixture(scope="module")
def console(tmp_path_factory, sample_recording, database_backend):
    from iiw.server.config import Settings

    if database_backend != "sqlite":
        pytest.skip("the browser tests run on SQLite")
    root = tmp_path_factory.mktemp("console-browser")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8490)
    return settings, ingest_into(settings, sample_recording)


SELECTED = "id => document.getElementById('finding-facts').innerText.includes(`F${id} ·`)"
# Software WebGL in the 3D iframe keeps the page's main thread busy: poll on a timer, not on animation frames.
PATIENT = {"polling": 100, "timeout": 60000}
DISPOSITIONS = ["confirmed_crack", "false_alarm", "needs_ndi", "scratch"]  # keys 1, 6, 7, 2


def test_an_inspector_triages_every_finding_from_the_keyboard(console, browser):
    settings, flight_id = console
    with LiveServer(settings) as live:
        ensure_user(live.app, name=account_name("inspector"), role="inspector")
        page = browser.new_page(role=None, viewport={"width": 1600, "height": 1300}, accept_downloads=True)
        page.goto(f"{live.url}/flights/{flight_id}")
        page.wait_for_url(re.compile(r"/login\?next="))  # not signed in: sent to the sign-in page
        sign_in_page(page, live.url, name=account_name("inspector"))
        page.goto(f"{live.url}/flights/{flight_id}")
        with live.http("inspector") as http:
            queue = http.get(f"/api/flights/{flight_id}/findings").json()
        page.wait_for_function("n => document.querySelectorAll('#findings tbody tr').length === n", arg=len(queue))
        assert page.locator("#user-name").inner_text().startswith(account_name("inspector"))

        keys = {"confirmed_crack": "1", "false_alarm": "6", "needs_ndi": "7", "scratch": "2"}
        chosen = {}
        page.keyboard.press("j")
        for number, finding in enumerate(queue):
            page.wait_for_function(SELECTED, arg=finding["id"], **PATIENT)
            disposition = DISPOSITIONS[number % len(DISPOSITIONS)]
            chosen[finding["id"]] = disposition
            page.keyboard.press(keys[disposition])
            page.wait_for_function(
                "([id, label]) => document.querySelector(`#findings tbody tr[data-finding-id='${id}'] .disposition`)"
                ".innerText.startsWith(label)",
                arg=[finding["id"], disposition_label(disposition)],
                **PATIENT,
            )
            page.keyboard.press("j")  # a disposition stays on its finding: the inspector moves on
        with live.http("inspector") as http:
            after = {f["id"]: f for f in http.get(f"/api/flights/{flight_id}/findings").json()}
            for finding_id, disposition in chosen.items():
                assert after[finding_id]["disposition"] == disposition
                history = http.get(f"/api/findings/{finding_id}/history").json()
                assert [(e["field"], e["after"], e["actor"]) for e in history if e["field"] == "disposition"] == [
                    ("disposition", disposition, account_name("inspector"))
                ]

        first = queue[0]
        scene = wait_for(lambda: live.app.state.scenes.running(flight_id), timeout_s=30, what="the 3D scene")
        inspector = live.app.state.session_factory().scalar(
            select(User.id).where(User.name == account_name("inspector"))
        )
        (view,) = wait_for(lambda: scene.views_of(inspector), timeout_s=60, what="the page's 3D view")
        wait_for(
            lambda: view.colour_of(first["id"]) == STATUS_COLOURS["confirmed"],
            timeout_s=10,
            what="the confirmed finding's marker to turn red",
        )
        assert view.colour_of(queue[1]["id"]) == STATUS_COLOURS["dismissed"]

        viewers = wait_for(lambda: scene.viewers.clients_of(inspector), timeout_s=60, what="the page's 3D viewer")
        scene.pick(queue[2]["id"], client_id=min(viewers))  # what clicking the marker in that 3D view does
        page.wait_for_function(SELECTED, arg=queue[2]["id"], **PATIENT)

        page.locator(f"#findings tbody tr[data-finding-id='{first['id']}']").click()
        page.wait_for_function(SELECTED, arg=first["id"], **PATIENT)
        page.keyboard.press("a")  # severity minor
        page.wait_for_function(
            "() => document.querySelector(\"#review-severities button.chosen\")?.dataset.severity === 'minor'",
            **PATIENT,
        )
        page.keyboard.press("o")
        page.locator("#second-opinions .opinion tr[data-detector='baseline']").first.wait_for(timeout=240000)
        assert "baseline" in page.locator("#second-opinions .opinion strong").first.inner_text()

        with page.expect_download() as download:
            page.click("#report-pdf")
        text = "\n".join(
            p.extract_text() for p in PdfReader(io.BytesIO(open(download.value.path(), "rb").read())).pages
        )
        confirmed = [i for i, d in chosen.items() if d == "confirmed_crack"]
        assert confirmed and all(f"Finding F{i}: Confirmed crack" in text for i in confirmed)
        assert "Second opinions" in text and "baseline" in text
        page.close()


def disposition_label(name: str) -> str:
    from iiw.server.reviews.service import DISPOSITIONS as LABELS

    return LABELS[name][0]


def test_a_viewer_cannot_change_a_disposition(console, browser):
    settings, flight_id = console
    with LiveServer(settings) as live:
        page = browser.new_page(role="viewer")
        page.goto(f"{live.url}/flights/{flight_id}")
        page.locator("#findings tbody tr").first.wait_for()
        row = page.locator("#findings tbody tr").first
        finding_id = int(row.get_attribute("data-finding-id"))
        with live.http("viewer") as http:
            before = http.get(f"/api/findings/{finding_id}").json()
        row.click()
        page.wait_for_function(SELECTED, arg=finding_id)
        assert page.locator("#review-dispositions button").first.is_disabled()
        assert "viewer" in page.locator("#review-message").inner_text()
        page.keyboard.press("6")
        status = page.evaluate(
            """async ([id, version]) => (await fetch(`/api/findings/${id}/review`, {
            method: 'PATCH', headers: {'Content-Type': 'application/json',
            'X-CSRF-Token': document.cookie.split('; ').find(c => c.startsWith('iiw_csrf=')).slice(9)},
            body: JSON.stringify({version, disposition: 'false_alarm'})})).status""",
            [finding_id, before["version"]],
        )
        assert status == 403
        with live.http("viewer") as http:
            assert http.get(f"/api/findings/{finding_id}").json()["disposition"] == before["disposition"]
        page.close()
