"""Keys that behave, in Debian's chromium at 1600x1000, 1280x720 and 1024x768 touch: a disposition key and a
severity key pressed back to back both land on the selected finding, which stays selected; 0 and Backspace clear
them, u undoes the last change as a new history event; with the frame slider focused an arrow moves one frame
and never the selection. A viewer sees no write control and can preview enhancement."""

from __future__ import annotations

import pytest

from iiw.server.db import upgrade
from tests.support import BROWSER_SIZES, WRITE_CONTROLS, LiveServer, browser_tests, ingest_into, wait_for

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

SIZES = BROWSER_SIZES
SELECTED = "id => document.getElementById('finding-facts').innerText.includes(`F${id} ·`)"
PATIENT = {"polling": 100, "timeout": 60000}
ROWS_IN_ORDER = (
    "ids => [...document.querySelectorAll('#findings tbody tr')].map(r => Number(r.dataset.findingId)).join() === "
    "ids.join()"
)
SLIDER = "() => Number(document.getElementById('frame-slider').value)"


@pytest.fixture(scope="module")
def console(tmp_path_factory, sample_recording, database_backend):
    from iiw.server.config import Settings

    if database_backend != "sqlite":
        pytest.skip("the browser tests run on SQLite")
    root = tmp_path_factory.mktemp("triage-keys")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8592)
    return settings, ingest_into(settings, sample_recording)


def review_of(http, finding_id):
    finding = http.get(f"/api/findings/{finding_id}").json()
    return finding["disposition"], finding["severity"]


@pytest.mark.parametrize("size", list(SIZES))
def test_keys_act_on_the_selected_finding_clear_and_undo(console, browser, size):
    settings, flight_id = console
    with LiveServer(settings) as live, live.http("inspector") as http:
        queue = http.get(f"/api/flights/{flight_id}/findings", params={"sort": "id"}).json()
        finding, neighbour = queue[list(SIZES).index(size)], queue[list(SIZES).index(size) + 1]
        page = browser.new_page(role="inspector", **SIZES[size])
        page.goto(f"{live.url}/flights/{flight_id}")
        page.wait_for_function("n => document.querySelectorAll('#findings tbody tr').length === n", arg=len(queue))
        page.select_option("#findings-sort", "id")
        # The queue reloads in the new order; a click before that lands on a row about to be replaced.
        page.wait_for_function(ROWS_IN_ORDER, arg=[f["id"] for f in queue], **PATIENT)
        row = page.locator(f"#findings tbody tr[data-finding-id='{finding['id']}']")
        row.tap() if SIZES[size].get("has_touch") else row.click()
        page.wait_for_function(SELECTED, arg=finding["id"], **PATIENT)

        page.keyboard.press("1")
        page.keyboard.press("s")  # at once, before the first review is answered
        wait_for(lambda: review_of(http, finding["id"]) == ("confirmed_crack", "major"), timeout_s=30, what="1 s")
        assert page.evaluate(SELECTED, finding["id"]), "the selection stays on the reviewed finding"
        assert review_of(http, neighbour["id"]) == (None, None)

        page.keyboard.press("0")
        wait_for(lambda: review_of(http, finding["id"]) == (None, "major"), timeout_s=30, what="0 to clear")
        page.keyboard.press("Backspace")
        wait_for(lambda: review_of(http, finding["id"]) == (None, None), timeout_s=30, what="Backspace to clear")
        page.keyboard.press("u")  # undoes the Backspace
        wait_for(lambda: review_of(http, finding["id"]) == (None, "major"), timeout_s=30, what="u to undo")
        history = http.get(f"/api/findings/{finding['id']}/history").json()
        assert [(e["before"], e["after"]) for e in history if e["field"] == "severity"] == [
            (None, "major"),
            ("major", None),
            (None, "major"),
        ]
        assert [(e["before"], e["after"]) for e in history if e["field"] == "disposition"] == [
            (None, "confirmed_crack"),
            ("confirmed_crack", None),
        ]

        page.focus("#frame-slider")
        start = page.evaluate(SLIDER)
        page.keyboard.press("ArrowRight")
        page.wait_for_function(f"() => ({SLIDER})() === {start + 1}", **PATIENT)
        page.keyboard.press("ArrowDown")
        page.wait_for_function(f"() => ({SLIDER})() === {start}", **PATIENT)
        page.wait_for_timeout(300)  # long enough for a second step or a selection move to show
        assert page.evaluate(SLIDER) == start
        assert page.evaluate(SELECTED, finding["id"]), "an arrow on the slider never moves the selection"
        assert page.locator("#frame-label").inner_text().startswith(f"{start + 1} / ")
        page.close()


@pytest.mark.parametrize("size", list(SIZES))
def test_a_viewer_sees_no_write_control_and_may_preview_enhancement(console, browser, size):
    settings, flight_id = console
    with LiveServer(settings) as live:
        page = browser.new_page(role="viewer", **SIZES[size])
        page.goto(f"{live.url}/flights/{flight_id}")
        page.locator("#findings tbody tr").first.click()
        page.locator("#finding-body").wait_for()
        for control in WRITE_CONTROLS:
            assert page.locator(control).is_hidden(), f"{control} is shown to a viewer"
        assert "viewer" in page.locator("#review-message").inner_text()
        status = page.evaluate(
            """async (flightId) => (await fetch(`/api/flights/${flightId}/frames/0/preview`, {
            method: 'POST', headers: {'Content-Type': 'application/json',
            'X-CSRF-Token': document.cookie.split('; ').find(c => c.startsWith('iiw_csrf=')).slice(9)},
            body: JSON.stringify({chain: [{name: 'clahe', params: {}}]})})).status""",
            flight_id,
        )
        assert status == 200
        page.close()
