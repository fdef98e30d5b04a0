"""Across inspections in Debian's chromium: a flight's page compares it with last year's flight of the structure,
built by hand around the flight's own findings, and shows the earlier findings' dispositions and notes, a crack
that grew significantly, one not found again, and rows that open their finding."""

from __future__ import annotations

from datetime import timedelta

import pytest

from iiw.server.db import upgrade
from tests.support import LiveServer, browser_tests, ingest_into

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

FRAMES = 6
PATIENT = {"polling": 100, "timeout": 60000}
SHOWN = "id => document.getElementById('finding-facts').innerText.includes(`F${id} ·`)"
FITS = """() => document.getElementById('comparison').getBoundingClientRect().width
    <= document.getElementById('comparison-panel').clientWidth"""


@pytest.fixture(scope="module")
def compared(tmp_path_factory, database_backend):
    """(settings, flight id, {name: id}): the sample flight ingested, and last year's flight of its structure with
    its most confident crack 2 mm off and 10 mm shorter (confirmed, critical, with notes) and a crack 5 m away
    from everything it saw (sent for NDI)."""
    from iiw.server.cli_commands import write_sample_flight
    from iiw.server.config import Settings
    from iiw.server.db import make_engine, session_factory, transaction
    from iiw.server.findings.service import list_findings
    from iiw.server.models import Flight
    from tests.server.hand_built import add_finding, add_flight

    if database_backend != "sqlite":
        pytest.skip("the browser tests run on SQLite")
    root = tmp_path_factory.mktemp("comparison-browser")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8890)
    recording = write_sample_flight(root / "rec", trajectory="line", seed=0, frames=FRAMES, layout="native")
    flight_id = ingest_into(settings, recording)
    engine = make_engine(url)
    with transaction(session_factory(engine)) as session:
        flight = session.get_one(Flight, flight_id)
        crack = next(
            f for f in list_findings(session, flight_id=flight_id) if f.length_sigma_mm is not None and f.length_mm > 15
        )
        earlier, run = add_flight(
            session, name="last-year", structure=flight.structure, created_at=flight.created_at - timedelta(days=365)
        )
        then = add_finding(
            session,
            flight=earlier,
            run=run,
            x=crack.x + 0.002,
            y=crack.y,
            z=crack.z,
            polyline=[[px + 0.002, py, pz] for px, py, pz in crack.polyline],
            length_mm=crack.length_mm - 10.0,
            length_sigma_mm=0.5,
            disposition="confirmed_crack",
            severity="critical",
            notes="measured by hand: 10 mm short of the rivet",
            status="confirmed",
        )
        gone = add_finding(
            session,
            flight=earlier,
            run=run,
            x=crack.x + 5.0,
            y=crack.y,
            z=crack.z,
            length_mm=30.0,
            length_sigma_mm=1.0,
            disposition="needs_ndi",
            notes="eddy current due",
            status="follow-up",
        )
        ids = {"crack": crack.id, "earlier": earlier.id, "then": then.id, "gone": gone.id}
        sigma = crack.length_sigma_mm
    engine.dispose()
    return settings, flight_id, ids, sigma


def test_the_comparison_shows_earlier_reviews_growth_and_a_crack_not_found_again(compared, browser):
    settings, flight_id, ids, sigma = compared
    with LiveServer(settings) as live:
        page = browser.new_page(role="inspector", viewport={"width": 1500, "height": 1500})
        page.route("**/scene**", lambda route: route.abort())  # the 3D scene is not under test here
        page.goto(f"{live.url}/flights/{flight_id}")
        page.wait_for_selector("#comparison-panel:not([hidden])", timeout=PATIENT["timeout"])
        summary = page.inner_text("#comparison-summary")
        assert "Compared with last-year" in summary and "1 not found again" in summary
        headers = page.locator("#comparison thead th").all_text_contents()
        assert headers == ["Earlier", "Disposition", "Notes", "Then mm", "Now", "Now mm", "Growth mm"]

        found = page.locator("#comparison tbody tr[data-change='found again']")
        assert found.count() == 1
        cells = found.locator("td").all_inner_texts()
        assert cells[0] == f"F{ids['then']}" and cells[4] == f"F{ids['crack']}"
        assert cells[1] == "Confirmed crack · critical"
        assert cells[2] == "measured by hand: 10 mm short of the rivet"
        # 10 mm longer now, with a sigma of sqrt(0.5^2 + s^2) for the crack's own s (a few mm): beyond two sigma.
        assert cells[6] == f"+10.0 ± {(0.5**2 + sigma**2) ** 0.5:.1f} significant"

        gone = page.locator("#comparison tbody tr[data-change='not found again']")
        assert gone.count() == 1
        cells = gone.locator("td").all_inner_texts()
        assert cells[0] == f"F{ids['gone']}" and cells[4] == "not found again"
        assert cells[1] == "Needs NDI follow-up (eddy current)" and cells[2] == "eddy current due"
        assert cells[3] == "30.0 ± 1.0" and cells[5] == "–" and cells[6] == "–"

        # A found-again row opens this flight's finding in the detail panel.
        found.click()
        page.wait_for_function(SHOWN, arg=ids["crack"], **PATIENT)
        assert "selected" in found.get_attribute("class")
        # The earlier finding's id links to it in its own flight's page.
        assert gone.locator("a").get_attribute("href") == f"/flights/{ids['earlier']}?finding={ids['gone']}"

        # On a 1024x768 tablet the table fits its panel: the notes and dispositions wrap.
        page.set_viewport_size({"width": 1024, "height": 768})
        page.wait_for_function(FITS, **PATIENT)

        # Such a link opens the page with its finding selected.
        page.goto(f"{live.url}/flights/{flight_id}?finding={ids['crack']}")
        page.wait_for_function(SHOWN, arg=ids["crack"], **PATIENT)
