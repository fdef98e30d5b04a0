"""Runs, promotion and sign-off in Debian's chromium at 1600x1000, 1280x720 and 1024x768 touch: processing a reviewed
flight asks first and says what it will do; an inspector's new run is a candidate and they see no Promote or
Sign-off; a lead promotes a candidate (the queue then lists its findings with the reviews carried over, each carry
in the finding's history, and the old ones not found again), signs off once every finding has a disposition with
an editable statement naming the run, and sees a later change flagged. No page throws an uncaught error."""

from __future__ import annotations

import re

import numpy as np
import pytest

from iiw.server.db import upgrade
from tests.support import BROWSER_SIZES, LiveServer, account_name, browser_tests, ingest_into

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

FRAMES = 6
# Only cracks reaching further than the sample's do: a candidate with it finds none of the findings again.
BLIND = {"min_length_px": 500.0}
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


@pytest.fixture(scope="module")
def served(runs_console):
    """The console on the module's database, and an API client signed in as its lead: one server and one sign-in
    per role for the whole module (sign-ins from one address are throttled)."""
    with LiveServer(runs_console[0]) as server, server.http("lead") as http:
        yield server, http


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


def _open_flight(live: LiveServer, browser, flight_id: int, role: str, size: str):
    """The flight's page at `size` with its Enhancement panel (the runs) opened; and the list its uncaught errors
    land in."""
    page = browser.new_page(role=role, locale="en-GB", timezone_id="UTC", **BROWSER_SIZES[size])
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    # The 3D scene is not under test here; software WebGL would only slow the page down on a busy machine.
    page.route("**/scene**", lambda route: route.abort())
    page.goto(f"{live.url}/flights/{flight_id}")
    page.wait_for_selector("#filter-panel:not([hidden])")
    _press(page, page.locator("#filter-panel > summary"))
    page.wait_for_selector("#filter-panel[open]")
    page.wait_for_function("() => document.querySelectorAll('#runs tbody tr').length > 0")
    return page, errors


def _press(page, locator) -> None:
    """A tap on the touch screen, a click elsewhere."""
    locator.tap() if _touch(page) else locator.click()


def _touch(page) -> bool:
    return page.evaluate("() => navigator.maxTouchPoints > 0")


def _review(http, finding: dict, disposition: str) -> None:
    response = http.patch(
        f"/api/findings/{finding['id']}/review", json={"version": finding["version"], "disposition": disposition}
    )
    assert response.status_code == 200, response.text


def _label(disposition: str) -> str:
    from iiw.server.reviews.service import DISPOSITIONS

    return DISPOSITIONS[disposition][0]


def _at_same_place(found: list[dict], among: list[dict]) -> dict[int, dict]:
    """Each finding of `found` (by id) with the finding of `among` at its position (a run repeated exactly)."""
    where = np.array([f["position"] for f in among])
    pairs = {}
    for finding in found:
        distance = np.linalg.norm(where - finding["position"], axis=1)
        assert distance.min() < 1e-9, f"F{finding['id']} has no finding at its place"
        pairs[finding["id"]] = among[int(np.argmin(distance))]
    return pairs


def _listed_ids(page, ids: list[int]) -> None:
    """Wait until the queue lists exactly these findings, in this order."""
    page.wait_for_function(
        "ids => JSON.stringify([...document.querySelectorAll('#findings tbody tr')]"
        ".map(r => Number(r.dataset.findingId))) === JSON.stringify(ids)",
        arg=ids,
        **PATIENT,
    )


def _promote_in_page(page, number: int) -> str:
    """Press the candidate's Promote and confirm; what the confirmation said."""
    candidate = page.locator(f"#runs tbody tr[data-run='{number}']")
    assert candidate.locator("td.role").inner_text() == "candidate"
    _press(page, candidate.locator("button.promote"))
    dialog = page.locator("#promote-dialog")
    dialog.wait_for()
    said = dialog.inner_text()
    _press(page, page.locator("#promote-dialog-confirm"))
    page.wait_for_function(
        "n => document.getElementById('run-message').textContent.startsWith(`Run ${n} is now the reported run`)",
        arg=number,
        **PATIENT,
    )
    page.wait_for_function(
        "n => document.querySelector(`#runs tbody tr[data-run='${n}'] td.role`).textContent === 'reported'",
        arg=number,
        **PATIENT,
    )
    return said


def _select_in_page(page, finding_id: int) -> None:
    _press(page, page.locator(ROW.format(finding_id)))
    page.wait_for_function(SELECTED, arg=finding_id, **PATIENT)


def _dispose_in_page(page, finding_id: int, key: str, disposition: str) -> None:
    """Select the finding's row and press its disposition key, as an inspector would; wait until it is saved."""
    _select_in_page(page, finding_id)
    page.keyboard.press(key)
    page.wait_for_function(
        "([row, label]) => document.querySelector(`${row} .disposition`).innerText.startsWith(label)",
        arg=[ROW.format(finding_id), _label(disposition)],
        **PATIENT,
    )


def _history_in_page(page, field: str) -> list[list[str]]:
    """The selected finding's history rows of `field` (When, Who, Field, Before, After), once one is listed."""
    rows = f"#history tbody tr[data-field='{field}']"
    page.wait_for_selector(rows, **{"timeout": PATIENT["timeout"]})
    return [[cell.inner_text() for cell in row.locator("td").all()] for row in page.locator(rows).all()]


@pytest.mark.parametrize("size", list(BROWSER_SIZES))
def test_an_inspectors_run_is_a_candidate_and_they_see_no_promote_or_signoff(runs_console, served, browser, size):
    (settings, recording), (live, http) = runs_console, served
    flight_id = ingest_into(settings, recording)
    listed = http.get(f"/api/flights/{flight_id}/findings").json()
    _review(http, listed[0], "confirmed_crack")
    page, errors = _open_flight(live, browser, flight_id, role="inspector", size=size)
    assert page.locator("#signoff").is_hidden() and page.locator("#signoff-pending").is_hidden()
    assert page.inner_text("#signoff-state") == "Not signed off"
    assert page.locator("#runs tbody tr[data-run='1'] td.role").inner_text() == "reported"

    _press(page, page.locator("#filter-process"))  # a flight with a review: it asks first
    dialog = page.locator("#process-dialog")
    dialog.wait_for()
    said = dialog.inner_text()
    assert "1 reviewed finding" in said and "candidate run" in said and "until a lead promotes it" in said
    assert page.locator("#run-promote-when-done").count() == 0  # promoting on completion is a lead's choice
    _press(page, page.locator("#process-dialog-cancel"))
    dialog.wait_for(state="detached")
    assert len(http.get(f"/api/flights/{flight_id}/runs").json()) == 1  # cancelled: no run

    _press(page, page.locator("#filter-process"))
    _press(page, page.locator("#process-dialog-confirm"))
    page.wait_for_function(
        "() => /Run 2 complete/.test(document.getElementById('run-message').textContent)", timeout=120_000
    )
    page.wait_for_function("() => document.querySelectorAll('#runs tbody tr').length === 2")
    assert page.locator("#runs tbody tr[data-run='2'] td.role").inner_text() == "candidate"
    assert page.locator("#runs button.promote").count() == 0
    assert "candidate" in page.inner_text("#run-message")
    assert [r["reported"] for r in http.get(f"/api/flights/{flight_id}/runs").json()] == [True, False]
    now = http.get(f"/api/flights/{flight_id}/findings").json()
    assert [f["id"] for f in now] == [f["id"] for f in listed]  # the candidate changed nothing listed
    rows = page.locator("#findings tbody tr")
    assert [int(r.get_attribute("data-finding-id")) for r in rows.all()] == [f["id"] for f in listed]
    assert errors == []
    page.close()


@pytest.mark.parametrize("size", list(BROWSER_SIZES))
def test_a_lead_promotes_candidates_signs_off_and_sees_a_later_change(runs_console, served, browser, size):
    (settings, recording), (live, http) = runs_console, served
    flight_id = ingest_into(settings, recording)
    repeat = _candidate_run(settings, flight_id)  # the ingest's pipeline again: the same findings at the same places
    blind = _candidate_run(settings, flight_id, **BLIND)
    old = http.get(f"/api/flights/{flight_id}/findings").json()
    repeated = http.get(f"/api/flights/{flight_id}/findings", params={"run": repeat}).json()
    assert http.get(f"/api/flights/{flight_id}/findings", params={"run": blind, "all": "true"}).json() == []
    assert len(old) >= 3
    chosen = {f["id"]: ("confirmed_crack", "needs_ndi")[i % 2] for i, f in enumerate(old)}
    unreviewed = old[-2:]
    for finding in old[:-2]:
        _review(http, finding, chosen[finding["id"]])

    page, errors = _open_flight(live, browser, flight_id, role="lead", size=size)
    button = page.locator("#signoff")
    assert button.is_visible() and button.is_disabled()
    assert page.inner_text("#signoff-pending") == "2 findings unreviewed"
    assert page.inner_text("#signoff-state") == "Not signed off"

    # Processing again asks first; a lead may have the run promoted when done.
    _press(page, page.locator("#filter-process"))
    page.locator("#process-dialog").wait_for()
    said = page.inner_text("#process-dialog")
    assert f"{len(old) - 2} reviewed findings" in said and "reviews carry over to the matching ones" in said
    assert page.locator("#run-promote-when-done").is_visible()
    _press(page, page.locator("#process-dialog-cancel"))
    page.locator("#process-dialog").wait_for(state="detached")

    said = _promote_in_page(page, repeat)
    assert f"reports {len(old)} findings now (run 1)" in said
    assert f"run {repeat} reports {len(repeated)} findings" in said
    assert "carry over to the matching findings" in said and "not found again" in said
    assert f"{len(old) - 2} reviews carried over, 0 not found again" in page.inner_text("#run-message")
    _listed_ids(page, [f["id"] for f in repeated])
    counterpart = _at_same_place(repeated, old)
    for finding in repeated:  # each has the review of run 1's finding at its place, or none as that had none
        expected = chosen[counterpart[finding["id"]]["id"]]
        reviewed = counterpart[finding["id"]] not in unreviewed
        cell = page.locator(f"{ROW.format(finding['id'])} .disposition").inner_text()
        assert cell == (_label(expected) if reviewed else "–")
    assert page.locator("#findings .not-found-label").count() == 0
    assert button.is_disabled() and page.inner_text("#signoff-pending") == "2 findings unreviewed"
    # Each carry is in the finding's history: where it came from, then the review it brought.
    carried = next(f for f in repeated if counterpart[f["id"]] not in unreviewed)
    _select_in_page(page, carried["id"])
    ((*_, before, after),) = _history_in_page(page, "carried_over")
    assert (before, after) == ("–", f"carried over from F{counterpart[carried['id']]['id']} of run 1")
    ((*_, field, before, after),) = _history_in_page(page, "disposition")
    assert (field, before, after) == ("Disposition", "–", _label(chosen[counterpart[carried["id"]]["id"]]))

    _promote_in_page(page, blind)  # finds nothing: every listed finding stays, not found again
    _listed_ids(page, [f["id"] for f in repeated])
    for finding in repeated:
        label = page.locator(f"{ROW.format(finding['id'])} .not-found-label").inner_text()
        assert label.lower() == f"not found again in run {blind}"
    first = repeated[0]["id"]
    _select_in_page(page, first)  # perhaps selected already: wait for its answer from after the promotion
    page.wait_for_function(
        "text => document.getElementById('finding-facts').innerText.includes(text)",
        arg=f"{repeat}; not found again in run {blind}",
        **PATIENT,
    )
    ((*_, field, _before, _after),) = _history_in_page(page, "not_found_again")
    assert field == "Not found again"

    assert button.is_disabled() and page.inner_text("#signoff-pending") == "2 findings unreviewed"
    pending = [f for f in repeated if counterpart[f["id"]] in unreviewed]
    for finding in pending:
        _dispose_in_page(page, finding["id"], "6", "false_alarm")
    page.wait_for_function("() => !document.getElementById('signoff').disabled", **PATIENT)
    assert page.locator("#signoff-pending").is_hidden()

    _press(page, button)
    page.locator("#signoff-dialog").wait_for()
    said = page.inner_text("#signoff-dialog")
    assert f"You sign off run {blind} and the reviews of its {len(repeated)} findings" in said
    statement = page.locator("#signoff-statement")
    assert statement.input_value().startswith("Inspection reviewed")
    statement.fill("Reviewed on the console; the findings not found again were checked on the photos.")
    _press(page, page.locator("#signoff-dialog-confirm"))
    page.wait_for_function(
        "() => document.getElementById('signoff-state').textContent.startsWith('Signed off by')", **PATIENT
    )
    state = page.inner_text("#signoff-state")
    assert re.fullmatch(rf"Signed off by {account_name('lead')} at .+ for run {blind}", state), state
    assert page.locator("#signoff-changed").is_hidden()
    (signed,) = http.get(f"/api/flights/{flight_id}/signoffs").json()
    assert signed["statement"].startswith("Reviewed on the console") and signed["run"] == blind
    assert signed["changed"] is False

    _dispose_in_page(page, pending[0]["id"], "1", "confirmed_crack")  # a review after the sign-off
    banner = page.locator("#signoff-changed")
    banner.wait_for(state="visible")
    assert "changed since sign-off" in banner.inner_text().lower()
    assert http.get(f"/api/flights/{flight_id}/signoffs").json()[-1]["changed"] is True
    assert errors == []
    page.close()
