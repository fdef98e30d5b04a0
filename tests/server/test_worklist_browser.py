"""The worklist, an out-of-domain flight, second opinions and a viewer's page, in Debian's chromium at 1600x1000,
1280x720 and 1024x768 touch (issue 18, items 2, 7, 8 and 10).

Three short flights: A an office-like recording on a calendar clock (tests/office_flight.py: judged out of domain
and dated by its own clock at ingest), with one finding needing NDI follow-up, one critical and the rest
unreviewed; B and C the sample, B reviewed, signed off and then changed, C reviewed and signed off. Every count,
date and verdict the page shows is checked against what the API answers, computed here from the findings and
verdicts themselves."""

from __future__ import annotations

import pytest

from iiw.pipelines.flight import PipelineChoice
from iiw.server.db import upgrade
from iiw.server.second_opinion.reliability import shipped_reliability
from tests.office_flight import TUM_CLOCK_S, write_office_recording
from tests.support import (
    BROWSER_SIZES,
    WRITE_CONTROLS,
    LiveServer,
    account_name,
    api_client,
    browser_tests,
    ingest_into,
)

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

PATIENT = {"polling": 100, "timeout": 60000}


def _review(client, finding: dict, **review) -> None:
    current = client.get(f"/api/findings/{finding['id']}").json()
    response = client.patch(f"/api/findings/{finding['id']}/review", json={"version": current["version"], **review})
    assert response.status_code == 200, response.text


@pytest.fixture(scope="module")
def worklist(tmp_path_factory, tiny_recording, database_backend):
    """(settings, {"A": id, "B": id, "C": id}) as the module's docstring describes; A's first finding has a second
    opinion."""
    from iiw.server.config import Settings

    if database_backend != "sqlite":
        pytest.skip("the browser tests run on SQLite")
    root = tmp_path_factory.mktemp("worklist-browser")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8594)
    office = write_office_recording(root / "office")
    # The office's look-alikes are weak evidence at the default threshold; A's run reports them all (threshold 0),
    # as a lead who lowered it would see, so that A has findings to review.
    everything = PipelineChoice(localization={"report_threshold": 0.0})
    flights = {
        name: ingest_into(settings, office, choice=everything) if name == "A" else ingest_into(settings, tiny_recording)
        for name in "ABC"
    }
    with api_client(settings, role="inspector") as inspector, api_client(settings, role="lead") as lead:
        findings = {
            name: inspector.get(f"/api/flights/{i}/findings", params={"sort": "id"}).json()
            for name, i in flights.items()
        }
        counts = {name: len(listed) for name, listed in findings.items()}
        assert counts["A"] >= 2 and counts["B"] >= 1 and counts["C"] >= 1, counts  # what the reviews below need
        _review(inspector, findings["A"][0], disposition="needs_ndi")
        _review(inspector, findings["A"][1], disposition="confirmed_crack", severity="critical")
        for name in "BC":
            for finding in findings[name]:
                _review(inspector, finding, disposition="false_alarm")
            assert lead.post(f"/api/flights/{flights[name]}/signoffs", json={}).status_code == 201
        _review(inspector, findings["B"][0], notes="seen again on the hangar floor")
        asked = inspector.post(f"/api/findings/{findings['A'][0]['id']}/second-opinions")
        assert asked.status_code == 201, asked.text
    return settings, flights


@pytest.fixture(scope="module")
def served(worklist):
    """The console on the module's database, and an API client signed in as an inspector: one server and one
    sign-in per role for the whole module (sign-ins from one address are throttled)."""
    with LiveServer(worklist[0]) as server, server.http("inspector") as http:
        yield server, http


def _open(live, browser, path: str, *, role: str, size: str):
    """`path` at `size` (dates in en-GB, UTC); and the list its uncaught errors land in."""
    page = browser.new_page(role=role, locale="en-GB", timezone_id="UTC", **BROWSER_SIZES[size])
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.route("**/scene**", lambda route: route.abort())  # the 3D view is not under test here
    page.goto(f"{live.url}{path}")
    return page, errors


def _press(page, size: str, locator) -> None:
    locator.tap() if BROWSER_SIZES[size].get("has_touch") else locator.click()


def _no_sideways_scroll(page) -> None:
    widths = page.evaluate("() => [document.documentElement.scrollWidth, window.innerWidth]")
    assert widths[0] <= widths[1], f"the page is {widths[0]} px wide in a {widths[1]} px window"


@pytest.mark.parametrize("size", list(BROWSER_SIZES))
def test_the_worklist_counts_what_is_left_and_a_flight_reads_in_its_own_time(worklist, served, browser, size):
    flights, (live, http) = worklist[1], served
    page, errors = _open(live, browser, "/", role="inspector", size=size)
    page.wait_for_function("n => document.querySelectorAll('#flights tbody tr').length === n", arg=len(flights))
    _no_sideways_scroll(page)
    for name, flight_id in flights.items():
        findings = http.get(f"/api/flights/{flight_id}/findings").json()
        row = page.locator(f"#flights tbody tr[data-flight-id='{flight_id}']")
        cells = [cell.inner_text() for cell in row.locator("td").all()]
        assert cells[4:8] == [
            str(len(findings)),
            str(sum(f["disposition"] is None for f in findings)),
            str(sum(f["disposition"] == "needs_ndi" for f in findings)),
            str(sum(f["severity"] == "critical" for f in findings)),
        ], name
        # A's clock is a calendar time: its own date; B's and C's start near zero: the ingest's, said so.
        assert cells[2].startswith("10 May 2011, 12:44") if name == "A" else cells[2].endswith("(ingested)"), cells[2]
        assert row.locator(".chip.status-out-of-domain").count() == (name == "A")
    signoffs = {name: page.inner_text(f"#flights tr[data-flight-id='{i}'] td.signoff") for name, i in flights.items()}
    assert signoffs["A"] == "not signed off"
    assert signoffs["B"].startswith(f"changed since sign-off ({account_name('lead')}, ")
    assert signoffs["C"].startswith(f"signed off ({account_name('lead')}, ")
    assert page.inner_text("#flights-summary") == "3 flights, 1 with findings to review"

    _press(page, size, page.locator(f"#flights tbody tr[data-flight-id='{flights['A']}'] td").nth(5))
    page.wait_for_url(f"**/flights/{flights['A']}")
    warning = page.locator("#domain-warning")
    warning.wait_for(state="visible")
    frames = http.get(f"/api/flights/{flights['A']}/frames").json()
    assert (
        f"does not look like a structure surface the detectors were built for: only 0 of {len(frames)} frames"
        in warning.inner_text()
    )
    page.wait_for_function("() => document.getElementById('frame-label').textContent.includes('t =')", **PATIENT)
    recorded = page.evaluate(
        "() => [...document.querySelectorAll('#flight-facts dt')].find(t => t.textContent === 'Recorded')"
        ".nextElementSibling.textContent"
    )
    assert recorded == "10 May 2011, 12:44"
    # Times within the flight run from its start, not from 1970.
    first = min(f["timestamp"] for f in frames)
    assert first > TUM_CLOCK_S - 1
    label = page.inner_text("#frame-label")
    shown = next(f for f in frames if label.startswith(f"{f['index'] + 1} / "))
    assert label == f"{shown['index'] + 1} / {len(frames)} · t = {shown['timestamp'] - first:.2f} s"
    _no_sideways_scroll(page)
    assert errors == []
    page.close()


@pytest.mark.parametrize("size", list(BROWSER_SIZES))
def test_a_second_opinion_shows_its_summary_first_each_hits_class_and_each_detectors_reliability(
    worklist, served, browser, size
):
    flights, (live, http) = worklist[1], served
    finding = http.get(f"/api/flights/{flights['A']}/findings", params={"sort": "id"}).json()[0]
    (opinion,) = http.get(f"/api/findings/{finding['id']}/second-opinions").json()
    page, errors = _open(live, browser, f"/flights/{flights['A']}", role="inspector", size=size)
    row = page.locator(f"#findings tbody tr[data-finding-id='{finding['id']}']")
    _press(page, size, row)
    block = page.locator(f"#second-opinions .opinion[data-opinion-id='{opinion['id']}']")
    block.wait_for(state="visible", timeout=PATIENT["timeout"])
    assert block.locator("p strong").first.inner_text() == opinion["headline"]
    # The compact summary is shown; every frame's verdict is one click further.
    assert block.locator("details.opinion-frames").get_attribute("open") is None
    assert block.locator(".opinion-frames table").is_hidden()

    kind = finding["kind"]
    verdicts = opinion["verdicts"]
    detectors = sorted({v["detector"] for v in verdicts})
    agreeing = 0
    for detector in detectors:
        mine = [v for v in verdicts if v["detector"] == detector]
        # Only hits of the finding's own class count; the others are listed apart.
        flagged = sum(any(h["kind"] == kind for h in v["evidence"]["hits"]) for v in mine)
        others = sorted({h["kind"] for v in mine for h in v["evidence"]["hits"]} - {kind})
        agreeing += flagged > 0
        cells = block.locator(f".opinion-summary tr[data-detector='{detector}'] td").all()
        verdict, frames, also, reliability = (cells[i].inner_text() for i in (1, 2, 4, 5))
        assert verdict == (f"flags a {kind}" if flagged else f"no {kind}"), detector
        assert frames == f"{flagged}/{len(mine)}"
        assert also == (", ".join(others) or "–")
        measured = shipped_reliability().get(detector)
        assert reliability == (f"{measured['metric']} {measured['value']:.2f}" if measured else "not benchmarked"), (
            detector
        )
    assert opinion["headline"].startswith(f"{agreeing} of {len(detectors)} detectors flag a {kind}")

    _press(page, size, block.locator("details.opinion-frames > summary"))
    rows = block.locator(".opinion-frames tbody tr")
    rows.first.wait_for(state="visible")
    assert rows.count() == len(verdicts)
    for shown, v in zip(rows.all(), verdicts, strict=True):
        hits = shown.locator("td").nth(3).inner_text()
        expected = ", ".join(f"{h['kind']} {round(h['confidence'] * 100)}%" for h in v["evidence"]["hits"])
        assert hits == (expected or "–")  # each hit with its class
    assert errors == []
    page.close()


@pytest.mark.parametrize("size", list(BROWSER_SIZES))
def test_a_viewer_sees_the_domain_warning_previews_enhancement_and_no_write_control(worklist, served, browser, size):
    flights, (live, _) = worklist[1], served
    page, errors = _open(live, browser, f"/flights/{flights['A']}", role="viewer", size=size)
    page.locator("#domain-warning").wait_for(state="visible")
    _press(page, size, page.locator("#findings tbody tr").first)
    page.locator("#finding-body").wait_for()
    page.wait_for_selector("#filter-panel:not([hidden])")
    for control in WRITE_CONTROLS:
        assert page.locator(control).is_hidden(), f"{control} is shown to a viewer"
    assert "viewer" in page.locator("#review-message").inner_text()
    assert page.inner_text("#signoff-state") == "Not signed off"

    _press(page, size, page.locator("#filter-panel > summary"))
    page.wait_for_selector("#filter-panel[open]")
    page.wait_for_function("() => document.querySelectorAll('#runs tbody tr').length > 0", **PATIENT)
    assert page.locator("#runs button.promote").count() == 0
    with page.expect_response(lambda r: r.url.endswith("/preview") and r.request.method == "POST") as answer:
        page.select_option("#filter-add", "clahe")
    assert answer.value.status == 200
    page.wait_for_function("() => document.getElementById('filter-after').src.startsWith('blob:')", **PATIENT)
    assert not page.locator("#filter-status").evaluate("e => e.classList.contains('error')")
    _no_sideways_scroll(page)
    assert errors == []
    page.close()
