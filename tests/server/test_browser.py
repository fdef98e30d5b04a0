"""The console in Debian's headless chromium: flight list -> flight page with findings, frame and 3D view."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from iiw.server.db import make_engine, session_factory, transaction
from iiw.server.models import Flight, Structure
from tests.support import LiveServer, browser_tests, wait_for

SCREENSHOT = Path("/tmp/flight_page.png")

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")


FRAME_LOADED = "() => { const i = document.getElementById('frame'); return i.complete && i.naturalWidth > 0; }"
FRAME_SIZE = "() => [document.getElementById('frame').naturalWidth, document.getElementById('frame').naturalHeight]"
# What the console's pages must run under: only their own scripts and styles, no inline script, style or handler.
STRICT_POLICY = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:"


def test_inspector_opens_a_flight_and_sees_findings_frame_and_scene(ingested, browser):
    settings, flight_id = ingested
    with LiveServer(settings) as live:
        page = browser.new_page(viewport={"width": 1600, "height": 1250})
        with live.http() as http:
            findings = http.get(f"/api/flights/{flight_id}/findings").json()
            flight = http.get(f"/api/flights/{flight_id}").json()

        page.goto(live.url + "/")
        link = page.locator(f"#flights tbody tr[data-flight-id='{flight_id}'] a")
        assert link.inner_text() == flight["name"]
        link.click()
        page.wait_for_url(f"**/flights/{flight_id}")

        page.wait_for_function("n => document.querySelectorAll('#findings tbody tr').length === n", arg=len(findings))
        assert page.locator("#findings tbody tr").count() == len(findings) > 0
        page.wait_for_function(FRAME_LOADED)
        size = page.evaluate(FRAME_SIZE)
        assert size == [flight["camera"]["width"], flight["camera"]["height"]]

        scene = wait_for(lambda: live.app.state.scenes.running(flight_id), timeout_s=20, what="the scene to start")
        wait_for(lambda: len(scene.server.get_clients()) >= 1, timeout_s=30, what="the viser client to connect")
        assert page.locator("iframe#scene").get_attribute("src") == f"/scene/{flight_id}/"
        assert page.frame_locator("iframe#scene").locator("canvas").first.is_visible()

        chosen = findings[min(1, len(findings) - 1)]
        with live.http() as http:
            detail = http.get(f"/api/findings/{chosen['id']}").json()
        page.locator(f"#findings tbody tr[data-finding-id='{chosen['id']}']").click()
        page.wait_for_function(
            "src => document.getElementById('frame').src.endsWith(src)",
            arg=f"/frames/{detail['best_frame_index']}/image",
        )
        page.wait_for_function(
            "t => document.getElementById('finding-facts').innerText.includes(t)", arg=f"F{chosen['id']}"
        )
        (viewer,) = scene.server.get_clients().values()
        wait_for(
            lambda: np.allclose(viewer.camera.look_at, chosen["position"], atol=1e-6),
            timeout_s=10,
            what="the 3D view to turn to the chosen finding",
        )
        page.wait_for_function(
            "n => document.querySelectorAll('#observations tbody tr').length === n", arg=detail["observations"]
        )

        page.locator("#overlay-toggle").uncheck()  # the detections' boxes are drawn over the frame, and hide
        page.wait_for_function("() => document.getElementById('frame-boxes').hidden")
        page.locator("#overlay-toggle").check()
        page.wait_for_function(FRAME_LOADED)
        page.wait_for_timeout(1500)  # let the 3D view draw its first frames before the screenshot
        page.screenshot(path=str(SCREENSHOT))
        page.close()


def test_a_flight_still_ingesting_is_listed_but_not_ready(migrated_settings, browser):
    engine = make_engine(migrated_settings.resolved_database_url)
    with transaction(session_factory(engine)) as session:
        flight = Flight(
            name="still-ingesting",
            structure=Structure(kind="aircraft", identifier="N-TEST"),
            source_path="/nowhere",
            source_format="native",
            status="ingesting",
            artefact_dir="flights/none",
            pipeline={},
            fusion_gate_m=0.15,
        )
        session.add(flight)
        session.flush()
        flight_id = flight.id
    engine.dispose()
    with LiveServer(migrated_settings) as live:
        page = browser.new_page()
        page.goto(live.url + "/")
        row = page.locator(f"#flights tbody tr[data-flight-id='{flight_id}']")
        row.wait_for()
        assert "ingesting" in row.inner_text().lower()
        row.locator("a").click()
        notice = page.locator("#not-ready")
        notice.wait_for(state="visible")
        assert "not ready" in notice.inner_text()
        assert page.locator("#inspection").is_hidden()
        page.close()


def test_every_page_runs_under_a_strict_content_security_policy(ingested, browser):
    settings, flight_id = ingested
    with LiveServer(settings) as live:
        with live.http() as http:
            findings = http.get(f"/api/flights/{flight_id}/findings").json()
        page = browser.new_page(viewport={"width": 1500, "height": 1200})
        refused, failures = [], []
        page.on("console", lambda m: refused.append(m.text) if "Content Security Policy" in m.text else None)
        page.on("pageerror", lambda error: failures.append(str(error)))
        page.route("**/scene/**", lambda route: route.abort())  # the 3D scene page has a policy of its own

        def strict(route):
            answer = route.fetch()
            route.fulfill(response=answer, headers={**answer.headers, "content-security-policy": STRICT_POLICY})

        for path in ("/login", "/", f"/flights/{flight_id}"):
            page.route(live.url + path, strict)

        page.goto(live.url + "/login")
        page.locator("#login-form").wait_for()
        page.goto(live.url + "/")
        page.locator(f"#flights tbody tr[data-flight-id='{flight_id}']").wait_for()
        page.goto(f"{live.url}/flights/{flight_id}")
        page.wait_for_function("n => document.querySelectorAll('#findings tbody tr').length === n", arg=len(findings))
        page.locator(f"#findings tbody tr[data-finding-id='{findings[0]['id']}']").click()
        page.wait_for_function("() => document.querySelectorAll('#crops img').length > 0")
        page.wait_for_function("() => Number(document.getElementById('filter-after').dataset.version || 0) > 0")
        # The heights of the timeline's ticks and the confidence bars are set from script, through the CSSOM.
        heights = page.eval_on_selector_all(
            "#timeline .tick", "ts => ts.map(t => getComputedStyle(t).getPropertyValue('--height').trim())"
        )
        assert len(heights) > 0 and all(h.endswith("%") for h in heights)
        bar = page.eval_on_selector("#findings .bar", "b => getComputedStyle(b).getPropertyValue('--value').trim()")
        assert bar == f"{math.floor(findings[0]['confidence'] * 100 + 0.5)}%"  # Math.round, not round-half-even
        assert refused == [] and failures == []
        page.close()
