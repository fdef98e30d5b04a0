"""The 10,000-frame flight with 1,000 findings in Debian's chromium: the queue shows its first page and brings the
next on scrolling or on j past its end, the timeline sums the frames up in ticks that fit, no request asks for
every frame or every finding, and the 3D scene holds every marker within its point budget.

How fast it all is belongs to benchmarks/large_flight.py; these tests wait patiently."""

from __future__ import annotations

from urllib.parse import parse_qs, urlparse

import pytest

from tests.large_flight import LARGE_FINDINGS, LARGE_FRAMES, migrated_large_flight
from tests.support import LiveServer, browser_tests, wait_for

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

QUEUE_PAGE = 100  # web/js/queue.js PAGE
PATIENT = {"polling": 100, "timeout": 120_000}
ROWS = "() => [...document.querySelectorAll('#findings tbody tr')].map(r => Number(r.dataset.findingId))"
ROW_COUNT = "n => document.querySelectorAll('#findings tbody tr').length === n"


@pytest.fixture(scope="module")
def large(module_database_url, tmp_path_factory):
    return migrated_large_flight(module_database_url, tmp_path_factory.mktemp("large-browser") / "data")


def listed(urls: list[str], path: str) -> list[dict[str, list[str]]]:
    """The query of every request the page made for `path`."""
    return [parse_qs(urlparse(u).query) for u in urls if urlparse(u).path == path]


def test_the_queue_and_timeline_of_a_long_flight_come_a_page_at_a_time(large, browser):
    settings, flight = large
    with LiveServer(settings) as live:
        with live.http() as http:
            expected = [f["id"] for f in http.get(f"/api/flights/{flight.flight_id}/findings").json()]
        page = browser.new_page(viewport={"width": 1600, "height": 1000})
        # The 3D scene has a test of its own below; software WebGL would only slow this page down.
        page.route("**/scene**", lambda route: route.abort())
        asked: list[str] = []
        page.on("request", lambda request: asked.append(request.url))
        page.goto(f"{live.url}/flights/{flight.flight_id}")

        page.wait_for_function(ROW_COUNT, arg=QUEUE_PAGE, **PATIENT)
        assert page.evaluate(ROWS) == expected[:QUEUE_PAGE]
        assert page.locator("#findings-count").inner_text() == str(LARGE_FINDINGS)
        assert page.locator("#findings-more").inner_text().startswith(f"{QUEUE_PAGE} of {LARGE_FINDINGS} shown")

        page.wait_for_function(
            "n => document.getElementById('frame-label').innerText.startsWith(`1 / ${n}`)", arg=LARGE_FRAMES, **PATIENT
        )
        ticks = page.locator("#timeline .tick")
        assert 0 < ticks.count() < LARGE_FRAMES
        width, room = page.evaluate(
            "() => { const t = document.getElementById('timeline'); return [t.scrollWidth, t.clientWidth]; }"
        )
        assert width <= room, "the timeline's ticks fit its width"
        middle = ticks.nth(ticks.count() // 2)
        first_frame = int(middle.get_attribute("data-frame"))
        assert 0 < first_frame < LARGE_FRAMES - 1
        middle.click()
        page.wait_for_function(
            "t => document.getElementById('frame-label').innerText.startsWith(t)",
            arg=f"{first_frame + 1} / {LARGE_FRAMES}",
            **PATIENT,
        )

        page.locator("#findings").evaluate(
            "table => { const box = table.closest('.table-scroll'); box.scrollTop = box.scrollHeight; }"
        )
        page.wait_for_function(ROW_COUNT, arg=2 * QUEUE_PAGE, **PATIENT)
        assert page.evaluate(ROWS) == expected[: 2 * QUEUE_PAGE]

        # j on the last row shown brings the next page and moves on to its first finding.
        page.locator(f"#findings tbody tr[data-finding-id='{expected[2 * QUEUE_PAGE - 1]}']").click()
        page.wait_for_function(
            "id => document.querySelector('#findings tbody tr.selected')?.dataset.findingId === String(id)",
            arg=expected[2 * QUEUE_PAGE - 1],
            **PATIENT,
        )
        page.keyboard.press("j")
        page.wait_for_function(
            "id => document.querySelector('#findings tbody tr.selected')?.dataset.findingId === String(id)",
            arg=expected[2 * QUEUE_PAGE],
            **PATIENT,
        )
        assert page.evaluate(ROWS) == expected[: 3 * QUEUE_PAGE]
        page.close()

    frame_lists = listed(asked, f"/api/flights/{flight.flight_id}/frames")
    assert frame_lists and all(int(q["limit"][0]) <= 200 for q in frame_lists), "never every frame's record"
    # The queue's own requests have an offset; the sign-off panel's ask for one row and read the total header.
    findings_lists = listed(asked, f"/api/flights/{flight.flight_id}/findings")
    queue_pages = [q for q in findings_lists if "offset" in q]
    assert all(q["limit"] == ["1"] for q in findings_lists if "offset" not in q)
    assert [int(q["offset"][0]) for q in queue_pages] == [0, QUEUE_PAGE, 2 * QUEUE_PAGE]
    assert all(int(q["limit"][0]) == QUEUE_PAGE for q in queue_pages)


def test_the_3d_scene_of_a_long_flight_holds_every_marker_within_its_point_budget(large, browser):
    settings, flight = large
    with LiveServer(settings) as live:
        page = browser.new_page(viewport={"width": 1600, "height": 1000})
        page.goto(f"{live.url}/flights/{flight.flight_id}")
        page.wait_for_function(ROW_COUNT, arg=QUEUE_PAGE, **PATIENT)
        scene = wait_for(lambda: live.app.state.scenes.running(flight.flight_id), timeout_s=120, what="the 3D scene")
        view = wait_for(lambda: next(iter(scene.views.values()), None), timeout_s=120, what="the page's 3D viewer")
        # One node for every marker: a batched sphere with one instance per finding.
        markers = wait_for(lambda: view.markers, timeout_s=120, what="the viewer's markers")
        assert len(markers.batched_positions) == len(view.shown_ids) == LARGE_FINDINGS
        assert flight.structure_points > settings.scene_max_points >= len(scene.point_cloud.points) > 0
        page.frame_locator("iframe#scene").locator("canvas").first.wait_for(state="visible", timeout=120_000)
        page.close()
