"""Runs, promotion and sign-off in Debian's chromium: an inspector's new run is a candidate and they see no Promote
or Sign-off; a lead promotes a candidate (the queue then lists its findings with the reviews carried over and the
old ones not found again), signs off once every finding has a disposition, and sees a later change flagged."""

from __future__ import annotations

import re

import numpy as np
import pytest

from iiw.server.db import upgrade
from tests.support import LiveServer, account_name, browser_tests, ingest_into

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

FRAMES = 6
# A detector setting that keeps only the highest-contrast cracks: the candidate finds some of run 1's findings again.
STRICT = {"contrast_threshold": 0.15}
PATIENT = {"polling": 100, "timeout": 60000}
SELECTED = "id => document.getElementById('finding-facts').innerText.includes(`F${id} ·`)"
ROW = "#findings tbody tr[data-finding-id='{}']"


@pytest.fixture(scope="module")
def runs_console(tmp_path_factory, database_backend):
    """(settings, recording): a migrated SQLite database and a short sample recording; each test ingests its own
    flight from it, as these tests change reviews and runs."""
    from iiw.server.cli_commands import write_sample_flight
    from iiw.server.config import Settings

    if database_backend != "sqlite":
        pytest.skip("the browser tests run on SQLite")
    root = tmp_path_factory.mktemp("runs-browser")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    recording = write_sample_flight(root / "rec", trajectory="line", seed=0, frames=FRAMES, layout="native")
    return Settings(data_dir=root / "data", database_url=url, viser_port=8790), recording


def _candidate_run(settings, flight_id: int, **params) -> int:
    """Process the flight again with the ingest's detector and `params` over its own (not promoted); its number."""
    from iiw.server.db import make_engine, session_factory
    from iiw.server.models import Flight
    from iiw.server.runs.process import execute_run, rerun_choice, start_run

    engine = make_engine(settings.resolved_database_url)
    try:
        factory = session_factory(engine)
        with factory() as session:
            flight = session.get_one(Flight, flight_id)
            detector = flight.pipeline["detector"]
            choice = rerun_choice(flight, detector=detector["name"], params={**detector["params"], **params}, chain=[])
        started = start_run(factory, flight_ref=flight_id, choice=choice)
        execute_run(factory, started=started, data_dir=settings.data_dir)
        return started.number
    finally:
        engine.dispose()


def _open_flight(live: LiveServer, browser, flight_id: int, role: str):
    page = browser.new_page(role=role, viewport={"width": 1500, "height": 1500})
    # The 3D scene is not under test here; software WebGL would only slow the page down on a busy machine.
    page.route("**/scene**", lambda route: route.abort())
    page.goto(f"{live.url}/flights/{flight_id}")
    page.wait_for_selector("#filter-panel:not([hidden])")
    page.wait_for_function("() => document.querySelectorAll('#runs tbody tr').length > 0")
    return page


def _review(http, finding: dict, disposition: str) -> None:
    response = http.patch(
        f"/api/findings/{finding['id']}/review", json={"version": finding["version"], "disposition": disposition}
    )
    assert response.status_code == 200, response.text


def _label(disposition: str) -> str:
    from iiw.server.reviews.service import DISPOSITIONS

    return DISPOSITIONS[disposition][0]


def _nearest(found: list[dict], among: list[dict]) -> dict[int, dict]:
    """Each finding of `found` (by id) with the finding of `among` nearest to it in position."""
    where = np.array([f["position"] for f in among])
    return {f["id"]: among[int(np.argmin(np.linalg.norm(where - f["position"], axis=1)))] for f in found}


def _dispose_in_page(page, finding_id: int, key: str, disposition: str) -> None:
    """Select the finding's row and press its disposition key, as an inspector would; wait until it is saved."""
    page.locator(ROW.format(finding_id)).click()
    page.wait_for_function(SELECTED, arg=finding_id, **PATIENT)
    page.keyboard.press(key)
    page.wait_for_function(
        "([row, label]) => document.querySelector(`${row} .disposition`).innerText.startsWith(label)",
        arg=[ROW.format(finding_id), _label(disposition)],
        **PATIENT,
    )


def test_an_inspectors_run_is_a_candidate_and_they_see_no_promote_or_signoff(runs_console, browser):
    settings, recording = runs_console
    flight_id = ingest_into(settings, recording)
    with LiveServer(settings) as live:
        with live.http("inspector") as http:
            listed = http.get(f"/api/flights/{flight_id}/findings").json()
            _review(http, listed[0], "confirmed_crack")
        page = _open_flight(live, browser, flight_id, role="inspector")
        assert page.locator("#signoff").is_hidden()
        assert page.locator("#runs tbody tr[data-run='1'] td.role").inner_text() == "reported"

        page.click("#filter-process")  # a flight with a review: it asks first
        dialog = page.locator("#process-dialog")
        dialog.wait_for()
        said = dialog.inner_text()
        assert "1 reviewed finding" in said and "candidate run" in said and "until a lead promotes it" in said
        assert page.locator("#run-promote-when-done").count() == 0  # promoting on completion is a lead's choice
        page.click("#process-dialog-cancel")
        dialog.wait_for(state="detached")
        with live.http("inspector") as http:
            assert len(http.get(f"/api/flights/{flight_id}/runs").json()) == 1  # cancelled: no run

        page.click("#filter-process")
        page.click("#process-dialog-confirm")
        page.wait_for_function(
            "() => /Run 2 complete/.test(document.getElementById('run-message').textContent)", timeout=120_000
        )
        page.wait_for_function("() => document.querySelectorAll('#runs tbody tr').length === 2")
        assert page.locator("#runs tbody tr[data-run='2'] td.role").inner_text() == "candidate"
        assert page.locator("#runs button.promote").count() == 0
        assert "candidate" in page.inner_text("#run-message")
        with live.http("inspector") as http:
            assert [r["reported"] for r in http.get(f"/api/flights/{flight_id}/runs").json()] == [True, False]
            now = http.get(f"/api/flights/{flight_id}/findings").json()
        assert [f["id"] for f in now] == [f["id"] for f in listed]  # the candidate changed nothing listed
        rows = page.locator("#findings tbody tr")
        assert [int(r.get_attribute("data-finding-id")) for r in rows.all()] == [f["id"] for f in listed]
        page.close()


def test_a_lead_promotes_a_candidate_signs_off_and_sees_a_later_change(runs_console, browser):
    settings, recording = runs_console
    flight_id = ingest_into(settings, recording)
    number = _candidate_run(settings, flight_id, **STRICT)
    with LiveServer(settings) as live:
        with live.http("inspector") as http:
            old = http.get(f"/api/flights/{flight_id}/findings").json()
            new = http.get(f"/api/flights/{flight_id}/findings", params={"run": number}).json()
            counterpart = _nearest(new, old)  # run 1's finding at each of the candidate's (found again)
            found_again = {f["id"] for f in counterpart.values()}
            assert len(found_again) == len(new) and 0 < len(new) < len(old) - 2
            lost = [f for f in old if f["id"] not in found_again]
            # Every finding found again is reviewed, and all but two of the lost: those two stay unreviewed.
            chosen = {f["id"]: ("confirmed_crack", "needs_ndi")[i % 2] for i, f in enumerate(old)}
            unreviewed = lost[-2:]
            for finding in old:
                if finding not in unreviewed:
                    _review(http, finding, chosen[finding["id"]])

        page = _open_flight(live, browser, flight_id, role="lead")
        button = page.locator("#signoff")
        assert button.is_visible() and button.is_disabled()
        assert page.inner_text("#signoff-pending") == "2 findings unreviewed"
        assert page.inner_text("#signoff-state") == "Not signed off"

        candidate = page.locator(f"#runs tbody tr[data-run='{number}']")
        assert candidate.locator("td.role").inner_text() == "candidate"
        candidate.locator("button.promote").click()
        dialog = page.locator("#promote-dialog")
        dialog.wait_for()
        said = dialog.inner_text()
        assert f"reports {len(old)} findings now (run 1)" in said
        assert f"run {number} reports {len(new)} finding" in said
        assert "carry over to the matching findings" in said and "not found again" in said
        page.click("#promote-dialog-confirm")
        page.wait_for_function(
            "n => document.querySelectorAll('#findings tbody tr .not-found-label').length === n",
            arg=len(lost),
            **PATIENT,
        )
        assert page.locator(f"#runs tbody tr[data-run='{number}'] td.role").inner_text() == "reported"
        assert f"{len(new)} reviews carried over, {len(lost)} not found again" in page.inner_text("#run-message")
        for finding in new:  # the promoted run's findings, with the reviews of the findings they found again
            cell = page.locator(f"{ROW.format(finding['id'])} .disposition").inner_text()
            assert cell == _label(chosen[counterpart[finding["id"]]["id"]])
        for finding in lost:
            label = page.locator(f"{ROW.format(finding['id'])} .not-found-label").inner_text()
            assert label.lower() == f"not found again in run {number}"
        page.locator(ROW.format(lost[0]["id"])).click()
        page.wait_for_function(SELECTED, arg=lost[0]["id"], **PATIENT)
        assert f"not found again in run {number}" in page.inner_text("#finding-facts")

        assert button.is_disabled() and page.inner_text("#signoff-pending") == "2 findings unreviewed"
        for finding in unreviewed:
            _dispose_in_page(page, finding["id"], "6", "false_alarm")
        page.wait_for_function("() => !document.getElementById('signoff').disabled", **PATIENT)
        assert page.locator("#signoff-pending").is_hidden()

        button.click()
        page.locator("#signoff-dialog").wait_for()
        statement = page.locator("#signoff-statement")
        assert statement.input_value().startswith("Inspection reviewed")
        statement.fill("Reviewed on the console; the two cracks not found again were checked on the photos.")
        page.click("#signoff-dialog-confirm")
        page.wait_for_function(
            "() => document.getElementById('signoff-state').textContent.startsWith('Signed off by')", **PATIENT
        )
        state = page.inner_text("#signoff-state")
        assert re.fullmatch(rf"Signed off by {account_name('lead')} at .+ for run {number}", state), state
        assert page.locator("#signoff-changed").is_hidden()
        with live.http("lead") as http:
            (signed,) = http.get(f"/api/flights/{flight_id}/signoffs").json()
        assert signed["statement"].startswith("Reviewed on the console") and signed["run"] == number
        assert signed["changed"] is False

        _dispose_in_page(page, unreviewed[0]["id"], "1", "confirmed_crack")
        banner = page.locator("#signoff-changed")
        banner.wait_for(state="visible")
        assert "changed since sign-off" in banner.inner_text().lower()
        with live.http("lead") as http:
            assert http.get(f"/api/flights/{flight_id}/signoffs").json()[-1]["changed"] is True
        page.close()
