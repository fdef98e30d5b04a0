"""The one-screen triage console in Debian's chromium at 1600x1000, 1280x720 and 1024x768 touch: the queue, the
selected finding and its frame fit the viewport (two larger sizes), the page never scrolls sideways, Enhancement is
collapsed until opened, the best three crops show with more on demand, History sits near the top with labels and
seconds; the frame's boxes are coloured by status with the selected one highlighted, and zoom and pan; two users'
3D views are their own; a rivet clicked in 3D opens its second opinion.

The 3D clicks go through the scene's own pick functions (what viser's click callbacks call; the wire-level click
is tested in test_scene_views.py), as clicking into software-rendered WebGL is not reliable."""

from __future__ import annotations

import re

import pytest
from sqlalchemy import select

from iiw.pipelines.flight import PipelineChoice
from iiw.server.db import upgrade
from iiw.server.models import Rivet, User
from iiw.server.reviews.service import DISPOSITIONS
from iiw.server.scene.drawing import NO_SELECTION, STATUS_COLOURS
from tests.support import BROWSER_SIZES, LiveServer, account_name, browser_tests, ingest_into, wait_for

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

SIZES = BROWSER_SIZES
ONE_SCREEN = ("1600x1000", "1280x720")
SELECTED = "id => document.getElementById('finding-facts').innerText.includes(`F${id} ·`)"
PATIENT = {"polling": 100, "timeout": 60000}
RECT = "e => { const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; }"


@pytest.fixture(scope="module")
def console(tmp_path_factory, sample_recording, tiny_recording, database_backend):
    """(settings, the sample flight, a flight processed with the IIW detector, which has rivets)."""
    from iiw.server.config import Settings

    if database_backend != "sqlite":
        pytest.skip("the browser tests run on SQLite")
    root = tmp_path_factory.mktemp("triage-layout")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8630)
    flight = ingest_into(settings, sample_recording)
    riveted = ingest_into(settings, tiny_recording, choice=PipelineChoice(detector="iiw"))
    return settings, flight, riveted


def open_flight(browser, live, flight_id, size, *, role="inspector"):
    page = browser.new_page(role=role, **SIZES[size])
    page.set_default_timeout(90000)  # software WebGL stalls the page for a while as the 3D view first draws
    page.goto(f"{live.url}/flights/{flight_id}")
    page.locator("#findings tbody tr").first.wait_for(timeout=60000)
    return page


def choose(page, size, finding_id):
    row = page.locator(f"#findings tbody tr[data-finding-id='{finding_id}']")
    row.tap() if SIZES[size].get("has_touch") else row.click()
    page.wait_for_function(SELECTED, arg=finding_id, **PATIENT)


def user_id(live, role):
    with live.app.state.session_factory() as session:
        return session.scalar(select(User.id).where(User.name == account_name(role)))


def rgb(colour):
    return "rgb({}, {}, {})".format(*colour)


@pytest.mark.parametrize("size", list(SIZES))
def test_queue_detail_and_frame_fit_one_screen_and_nothing_widens_the_page(console, browser, size):
    settings, flight_id, _ = console
    with LiveServer(settings) as live, live.http("inspector") as http:
        queue = http.get(f"/api/flights/{flight_id}/findings").json()
        finding = max(queue, key=lambda f: f["observations"])
        reviewed = http.patch(
            f"/api/findings/{finding['id']}/review",
            json={"version": finding["version"], "disposition": "confirmed_crack", "severity": None},
        )
        assert reviewed.status_code == 200, reviewed.text
        page = open_flight(browser, live, flight_id, size)
        choose(page, size, finding["id"])
        page.click("#finding-facts .detector-params summary")  # the longest value: the parameters' JSON
        page.wait_for_selector("#history tbody tr")
        width = page.evaluate("() => [document.documentElement.scrollWidth, window.innerWidth]")
        assert width[0] <= width[1], f"the page scrolls sideways: {width}"

        height = page.evaluate("() => window.innerHeight")
        for panel in (".findings-panel", "#finding-detail", ".viewer"):
            left, top, right, bottom = page.locator(panel).evaluate(RECT)
            assert 0 <= left and right <= width[1], f"{panel} leaves the screen sideways"
            if size in ONE_SCREEN:
                assert 0 <= top and bottom <= height, f"{panel} is not within the {size} screen: {top}..{bottom}"
        status_cell = page.locator(f"#findings tbody tr[data-finding-id='{finding['id']}'] td:has(.chip)")
        assert status_cell.evaluate(RECT)[2] <= page.locator(".findings-panel").evaluate(RECT)[2] + 0.5

        # History near the top: above the evidence, with the disposition's label and a time to the second.
        history = page.locator("#history tbody tr[data-field='disposition']").first
        cells = history.locator("td").all_inner_texts()
        assert cells[4] == DISPOSITIONS["confirmed_crack"][0] and "confirmed_crack" not in " ".join(cells)
        assert re.search(r"\d{1,2}:\d{2}:\d{2}", cells[0]), cells[0]
        assert page.locator("#history").evaluate(RECT)[1] < page.locator("#evidence-summary").evaluate(RECT)[1]

        # The best three crops, the most confident first; the rest on demand.
        detail = http.get(f"/api/findings/{finding['id']}").json()
        ranked = sorted(detail["observation_list"], key=lambda o: -o["confidence"])
        shown = page.locator("#crops img.crop-raw")
        assert shown.count() == min(3, len(ranked)) and len(ranked) > 3
        assert shown.first.get_attribute("src").startswith(f"/api/detections/{ranked[0]['detection_id']}/crop")
        page.click("#crops-more")
        assert shown.count() == len(ranked)

        # Enhancement: collapsed until opened, and it closes again.
        page.wait_for_selector("#filter-panel:not([hidden])")
        assert page.locator("#filter-panel").get_attribute("open") is None
        assert page.locator("#filter-add").is_hidden()
        page.click("#filter-panel > summary")
        page.locator("#filter-add").wait_for(state="visible")
        width = page.evaluate("() => [document.documentElement.scrollWidth, window.innerWidth]")
        assert width[0] <= width[1], f"the open enhancement panel widens the page: {width}"
        page.click("#filter-panel > summary")
        page.locator("#filter-add").wait_for(state="hidden")
        page.close()


@pytest.mark.parametrize("size", list(SIZES))
def test_frame_boxes_are_coloured_by_status_and_the_frame_zooms_and_pans(console, browser, size):
    settings, flight_id, _ = console
    with LiveServer(settings) as live, live.http("inspector") as http:
        queue = http.get(f"/api/flights/{flight_id}/findings", params={"sort": "id"}).json()
        dismissed = queue[1 + list(SIZES).index(size)]
        reviewed = http.patch(
            f"/api/findings/{dismissed['id']}/review",
            json={"version": dismissed["version"], "disposition": "false_alarm"},
        )
        assert reviewed.status_code == 200, reviewed.text
        page = open_flight(browser, live, flight_id, size)
        choose(page, size, dismissed["id"])
        best = http.get(f"/api/findings/{dismissed['id']}").json()["best_frame_index"]
        page.wait_for_function(
            "src => document.getElementById('frame').src.endsWith(src)", arg=f"/frames/{best}/image", **PATIENT
        )
        page.wait_for_function(
            "([id, frame]) => document.getElementById('frame-boxes').dataset.frame === String(frame) &&"
            " document.querySelector(`#frame-boxes rect[data-finding-id='${id}']`)?.dataset.status === 'dismissed'",
            arg=[dismissed["id"], best],
            **PATIENT,
        )
        detections = http.get(f"/api/flights/{flight_id}/frames/{best}/detections").json()
        statuses = {f["id"]: f["status"] for f in http.get(f"/api/flights/{flight_id}/findings?all=true").json()}
        # A box is drawn in the "new" colour until its finding's status has been fetched (one request a finding),
        # so the read waits for every box's status, not only the selected one's.
        page.wait_for_function(
            "([count, statuses]) => { const rs = [...document.querySelectorAll('#frame-boxes rect')];"
            " return rs.length === count && rs.every(r => !r.dataset.findingId ||"
            " r.dataset.status === statuses[r.dataset.findingId]); }",
            arg=[len(detections), {str(k): v for k, v in statuses.items()}],
            **PATIENT,
        )
        # Queried and read in one script: the boxes are redrawn whenever a finding's status arrives, and a box
        # read after a redraw has left the document has no computed style.
        drawn = page.evaluate(
            "() => [...document.querySelectorAll('#frame-boxes rect')].map(r =>"
            " [r.dataset.findingId ? Number(r.dataset.findingId) : null,"
            " getComputedStyle(r).stroke, r.classList.contains('selected'),"
            " [r.x.baseVal.value, r.y.baseVal.value, r.width.baseVal.value, r.height.baseVal.value]])"
        )
        assert len(drawn) == len(detections)
        expected = sorted(
            (d["finding_id"] or 0, d["bbox"][0], d["bbox"][1], d["bbox"][2] - d["bbox"][0], d["bbox"][3] - d["bbox"][1])
            for d in detections
        )
        assert sorted((f or 0, *box) for f, _, _, box in drawn) == expected
        for finding_id, stroke, selected, _ in drawn:
            status = "new" if finding_id is None else statuses[finding_id]
            assert stroke == rgb(STATUS_COLOURS[status]), (finding_id, status, stroke)
            assert selected == (finding_id == dismissed["id"])
        assert {f for f, *_ in drawn} - {None, dismissed["id"]}, "the frame shows other findings, unhighlighted"
        legend = page.eval_on_selector_all(
            "#status-legend li", "ls => ls.map(l => [l.dataset.status, getComputedStyle(l.firstChild).backgroundColor])"
        )
        assert dict(legend) == {status: rgb(colour) for status, colour in STATUS_COLOURS.items()}

        frame = page.locator("#frame")
        whole = frame.evaluate(RECT)
        assert whole == pytest.approx(page.locator("#frame-box").evaluate(RECT), abs=0.5)
        page.click("#frame-zoom-in")
        zoomed = frame.evaluate(RECT)
        assert zoomed[2] - zoomed[0] == pytest.approx(1.5 * (whole[2] - whole[0]), rel=0.01)
        assert zoomed[0] < whole[0] and zoomed[2] > whole[2], "zoomed about the centre"
        box = page.locator("#frame-box").evaluate(RECT)
        centre = ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)
        if SIZES[size].get("has_touch"):
            pinch(page, centre, spread_from=40, spread_to=80)  # twice as far apart: twice the zoom
            assert float(page.locator("#frame-box").get_attribute("data-zoom")) == pytest.approx(3.0, rel=0.02)
        else:
            page.mouse.move(*centre)
            page.mouse.wheel(0, -300)
            page.wait_for_function("() => Number(document.getElementById('frame-box').dataset.zoom) > 1.6", **PATIENT)
        before = frame.evaluate(RECT)
        page.mouse.move(*centre)
        page.mouse.down()
        page.mouse.move(centre[0] + 30, centre[1] + 20, steps=3)
        page.mouse.up()
        after = frame.evaluate(RECT)
        assert after[0] - before[0] == pytest.approx(30, abs=1) and after[1] - before[1] == pytest.approx(20, abs=1)
        page.click("#frame-zoom-reset")  # the whole frame fills its box again (the click may scroll the page)
        assert frame.evaluate(RECT) == pytest.approx(page.locator("#frame-box").evaluate(RECT), abs=0.5)
        assert page.locator("#frame-zoom-level").inner_text() == "100%"
        page.close()


def pinch(page, centre, *, spread_from, spread_to):
    """Two fingers moving apart horizontally about `centre`: real touch input, through chromium's DevTools."""
    devtools = page.context.new_cdp_session(page)
    cx, cy = centre

    def touch(kind, spread):
        points = [{"x": cx - spread / 2, "y": cy, "id": 1}, {"x": cx + spread / 2, "y": cy, "id": 2}]
        devtools.send("Input.dispatchTouchEvent", {"type": kind, "touchPoints": [] if kind == "touchEnd" else points})

    touch("touchStart", spread_from)
    for step in range(1, 5):
        touch("touchMove", spread_from + (spread_to - spread_from) * step / 4)
    touch("touchEnd", spread_to)
    devtools.detach()


@pytest.mark.parametrize("size", list(SIZES))
def test_two_users_3d_views_are_their_own(console, browser, size):
    settings, flight_id, _ = console
    with LiveServer(settings) as live, live.http("inspector") as http:
        queue = http.get(f"/api/flights/{flight_id}/findings").json()
        last = queue[-1]  # reviewed, so a status filter shows some markers and hides others
        reviewed = http.patch(
            f"/api/findings/{last['id']}/review", json={"version": last["version"], "disposition": "scratch"}
        )
        assert reviewed.status_code == 200, reviewed.text
        alice_page = open_flight(browser, live, flight_id, size, role="inspector")
        bob_page = open_flight(browser, live, flight_id, size, role="lead")
        alice, bob = user_id(live, "inspector"), user_id(live, "lead")
        scene = wait_for(lambda: live.app.state.scenes.running(flight_id), timeout_s=60, what="the 3D scene")
        (alice_view,) = wait_for(lambda: scene.views_of(alice), timeout_s=90, what="the inspector's 3D view")
        (bob_view,) = wait_for(lambda: scene.views_of(bob), timeout_s=90, what="the lead's 3D view")
        everything = {f["id"] for f in queue}  # the queue's own: the reported findings and the reviewed ones
        wait_for(lambda: set(bob_view.shown_ids) == everything, timeout_s=30, what="every marker in the lead's view")
        start = scene.server.initial_camera.look_at
        wait_for(
            lambda: abs(bob_view.client.camera.look_at - start).max() < 1e-6,
            timeout_s=60,
            what="the lead's viewer to report its first camera",
        )
        bob_camera = bob_view.client.camera.look_at.copy()

        target = queue[0]
        choose(alice_page, size, target["id"])
        wait_for(lambda: f"F{target['id']}" in alice_view.selection.content, timeout_s=30, what="the 3D selection")
        wait_for(
            lambda: abs(alice_view.client.camera.look_at - target["position"]).max() < 1e-6,
            timeout_s=30,
            what="the inspector's camera to turn to the finding",
        )
        assert bob_view.selection.content == NO_SELECTION
        assert abs(bob_view.client.camera.look_at - bob_camera).max() < 1e-9, "the lead's camera stays put"

        alice_page.select_option("#queue-status", "new")
        new = {f["id"] for f in http.get(f"/api/flights/{flight_id}/findings?status=new").json()}
        assert new and new != everything
        wait_for(lambda: set(alice_view.shown_ids) == new, timeout_s=30, what="the inspector's filter in 3D")
        assert set(bob_view.shown_ids) == everything, "the lead's markers are all still there"
        alice_page.select_option("#queue-status", "")
        wait_for(lambda: set(alice_view.shown_ids) == everything, timeout_s=30, what="the filter cleared")
        alice_page.check("#queue-weak")
        wait_for(lambda: set(alice_view.shown_ids) == set(scene.facts), timeout_s=30, what="the weak markers too")

        other = queue[1]
        scene.pick(other["id"], client_id=alice_view.client.client_id)  # what a click on its marker does
        alice_page.wait_for_function(SELECTED, arg=other["id"], **PATIENT)
        bob_page.wait_for_timeout(2 * 700)  # two polls of the lead's page
        assert bob_page.locator("#finding-body").is_hidden(), "the inspector's click selected nothing for the lead"
        alice_page.close()
        bob_page.close()


@pytest.mark.parametrize("size", list(SIZES))
def test_a_rivet_clicked_in_3d_opens_its_second_opinion(console, browser, size):
    settings, _, flight_id = console
    with LiveServer(settings) as live:
        with live.app.state.session_factory() as session:
            rivets = session.scalars(select(Rivet).where(Rivet.flight_id == flight_id, Rivet.x.is_not(None))).all()
            rivet = max(rivets, key=lambda r: r.observation_count)
            rivet_id, seen = rivet.id, rivet.observation_count
        page = open_flight(browser, live, flight_id, size)
        inspector = user_id(live, "inspector")
        scene = wait_for(lambda: live.app.state.scenes.running(flight_id), timeout_s=60, what="the 3D scene")
        (view,) = wait_for(lambda: scene.views_of(inspector), timeout_s=90, what="the inspector's 3D view")
        assert rivet_id in scene.rivet_ids
        scene.pick_rivet(rivet_id, client_id=view.client.client_id)  # what a click on the rivet does
        page.wait_for_function(
            "id => document.getElementById('detail-title').textContent === `Rivet R${id}`", arg=rivet_id, **PATIENT
        )
        page.locator("#rivet-facts").wait_for(state="visible")
        assert f"{seen} time" in page.inner_text("#rivet-facts")
        assert page.locator("#finding-body").is_hidden()
        page.locator("#second-opinions p").wait_for()
        if size == "1600x1000":  # every detector once: slow, so at one size
            page.click("#second-opinion-run")
            opinion = page.locator("#second-opinions .opinion").first
            opinion.wait_for(timeout=240000)
            assert opinion.locator("tr[data-detector='iiw']").count() == 1
            with live.http("inspector") as http:
                asked = http.get(f"/api/rivets/{rivet_id}/second-opinions").json()
            assert len(asked) == 1 and asked[0]["requested_by"] == account_name("inspector")
        page.keyboard.press("1")  # no finding is selected: the key reviews nothing
        page.wait_for_timeout(500)
        with live.http("inspector") as http:
            assert all(f["disposition"] is None for f in http.get(f"/api/flights/{flight_id}/findings").json())
        page.close()
