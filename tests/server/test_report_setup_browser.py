"""The report's set-up on the flight page in Debian's chromium: a lead defines the structure frame from a preset and
an inspector enters the header; the completeness check follows; a viewer reads both and changes neither; the open
panel never widens the page at 1024x768."""

from __future__ import annotations

import pytest

from iiw.server.db import upgrade
from tests.report_flight import build_flight
from tests.support import LiveServer, browser_tests

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

PATIENT = {"polling": 100, "timeout": 30000}


@pytest.fixture(scope="module")
def hand_built(tmp_path_factory, database_backend):
    from iiw.server.config import Settings

    if database_backend != "sqlite":
        pytest.skip("the browser tests run on SQLite")
    root = tmp_path_factory.mktemp("report-setup-browser")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8690)
    return settings, build_flight(settings)["flight"]


def _open_report_panel(page, url):
    page.goto(url)
    page.wait_for_selector("#report-setup", state="attached", timeout=30000)
    page.click("#report-setup > summary")
    page.wait_for_function("() => document.querySelectorAll('#report-missing li').length > 0", polling=100)


def test_a_lead_defines_the_frame_and_an_inspector_the_header(hand_built, browser):
    settings, flight_id = hand_built
    with LiveServer(settings) as live:
        lead = browser.new_page(role="lead", viewport={"width": 1280, "height": 720})
        _open_report_panel(lead, f"{live.url}/flights/{flight_id}")
        missing = lead.inner_text("#report-missing")
        assert "no structure frame" in missing and "Registration" in missing
        lead.select_option("#structure-frame-preset", "Aircraft, fuselage side")
        lead.fill("[aria-label='Axis 1 value at the origin']", "500")
        lead.fill("[aria-label='Description']", "SRM datum")
        lead.click("#structure-frame-save")
        lead.wait_for_function(
            "() => document.getElementById('structure-frame-message').textContent === 'Structure frame saved.'",
            **PATIENT,
        )
        lead.wait_for_function(
            "() => !document.getElementById('report-missing').innerText.includes('frame')", **PATIENT
        )

        inspector = browser.new_page(role="inspector", viewport={"width": 1280, "height": 720})
        _open_report_panel(inspector, f"{live.url}/flights/{flight_id}")
        assert inspector.locator("#structure-frame-save").count() == 0  # only a lead saves the frame
        assert inspector.locator("[aria-label='Axis 1 value at the origin']").is_disabled()
        inspector.fill("#report-metadata-form [name=registration]", "D-AIZA")
        inspector.select_option("#report-metadata-form [name=method]", "detailed_visual")
        inspector.click("#report-metadata-save")
        inspector.wait_for_function(
            "() => !document.getElementById('report-missing').innerText.includes('Registration')", **PATIENT
        )

        viewer = browser.new_page(role="viewer", viewport={"width": 1024, "height": 768}, has_touch=True)
        _open_report_panel(viewer, f"{live.url}/flights/{flight_id}")
        assert viewer.input_value("#report-metadata-form [name=registration]") == "D-AIZA"
        assert viewer.locator("#report-metadata-form [name=registration]").is_disabled()
        assert viewer.locator("#report-metadata-save").count() == 0
        assert viewer.evaluate("() => document.documentElement.scrollWidth <= window.innerWidth")

        with live.http("viewer") as http:
            frame = http.get(f"/api/flights/{flight_id}/structure-frame").json()["frame"]
            header = http.get(f"/api/flights/{flight_id}/report-metadata").json()
    assert (frame["axes"][0]["name"], frame["axes"][0]["at_origin"], frame["description"]) == (
        "station",
        500,
        "SRM datum",
    )
    assert frame["axes"][1]["pitch_mm"] == 200 and frame["kind"] == "aircraft"
    assert (header["registration"], header["method"], header["zone"]) == ("D-AIZA", "detailed_visual", None)
