"""A finding's evidence in Debian's chromium: "seen in k of n frames where visible" as the API counts it, a strip of
those n frames with the crack's line drawn where the API projects it, and the queue most confident first, without
the weak-evidence findings until asked, then with them labelled."""

from __future__ import annotations

import re

import pytest
from sqlalchemy import select

from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION
from iiw.server.db import make_engine, session_factory, transaction, upgrade
from iiw.server.models import Finding
from iiw.server.reviews.service import DISPOSITIONS
from tests.support import LiveServer, browser_tests, ingest_into

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

# Software WebGL in the 3D iframe keeps the page's main thread busy: poll on a timer, not on animation frames.
PATIENT = {"polling": 100, "timeout": 60000}
ROW_IDS = "() => [...document.querySelectorAll('#findings tbody tr')].map(r => Number(r.dataset.findingId))"
# Each thumbnail of the strip: its frame, verdict, the line's points as drawn, where the line and the image are on
# the page, and whether the image arrived.
THUMBNAILS = """() => [...document.querySelectorAll('#evidence-strip .evidence-frame')].map(b => {
  const mark = b.querySelector('svg .evidence-mark');
  const image = b.querySelector('img');
  const box = (r) => [r.left, r.top, r.width, r.height];
  return {
    index: Number(b.dataset.frame),
    detected: b.classList.contains('detected'),
    missed: b.classList.contains('missed'),
    points: mark.getAttribute('points'),
    line: box(mark.getBoundingClientRect()),
    image: box(image.getBoundingClientRect()),
    loaded: image.complete ? image.naturalWidth : 0,
  };
})"""
# The line's drawn bounding box matches the API's pixels scaled onto the thumbnail within this (the stroke's
# rounding and sub-pixel layout).
DRAWN_TOLERANCE_PX = 1.5
REPORT_THRESHOLD = DEFAULT_LOCALIZATION.report_threshold  # the sample flight's run keeps the default


@pytest.fixture(scope="module")
def console(tmp_path_factory, sample_recording, database_backend):
    """(settings, flight_id, weak ids): the sample flight with its two least confident findings made weak evidence
    (calibrated confidence 0.2 and 0.3); weak ids: every finding below the default reporting threshold, least
    confident first."""
    from iiw.server.config import Settings

    if database_backend != "sqlite":
        pytest.skip("the browser tests run on SQLite")
    root = tmp_path_factory.mktemp("evidence-browser")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8690)
    flight_id = ingest_into(settings, sample_recording)
    engine = make_engine(url)
    with transaction(session_factory(engine)) as session:
        rows = session.scalars(select(Finding).where(Finding.flight_id == flight_id))
        findings = sorted(rows, key=lambda f: (f.confidence, f.id))
        for finding, confidence in zip(findings[:2], (0.2, 0.3), strict=True):
            finding.confidence = confidence
        weak = [f.id for f in findings if f.confidence < REPORT_THRESHOLD]
    engine.dispose()
    return settings, flight_id, weak


def test_the_queue_hides_weak_evidence_until_asked_and_the_strip_shows_every_frame_in_view(console, browser):
    settings, flight_id, weak = console
    with LiveServer(settings) as live:
        with live.http("inspector") as http:
            every = http.get(f"/api/flights/{flight_id}/findings", params={"all": "true"}).json()
            assert sorted(f["id"] for f in every if f["weak_evidence"]) == sorted(weak)
            reviewed = next(f for f in every if f["id"] == weak[0])
            answer = http.patch(
                f"/api/findings/{reviewed['id']}/review",
                json={"version": reviewed["version"], "disposition": "false_alarm"},
            )
            assert answer.status_code == 200, answer.text
        by_id = {f["id"]: f for f in every}
        most_confident_first = [f["id"] for f in sorted(every, key=lambda f: (-f["confidence"], f["id"]))]
        # Unasked, the queue omits weak evidence but for the weak finding an inspector reviewed.
        expected_default = [i for i in most_confident_first if i not in weak[1:]]

        page = browser.new_page(role="inspector", viewport={"width": 1600, "height": 1300})
        page.goto(f"{live.url}/flights/{flight_id}")
        page.wait_for_function(
            "n => document.querySelectorAll('#findings tbody tr').length === n", arg=len(expected_default), **PATIENT
        )
        assert page.locator("#findings-sort").input_value() == "confidence"
        assert page.evaluate(ROW_IDS) == expected_default
        for finding_id in expected_default:
            row = page.locator(f"#findings tbody tr[data-finding-id='{finding_id}']")
            assert row.locator(".confidence").inner_text() == f"{round(by_id[finding_id]['confidence'] * 100)}%"
        labelled = page.locator("#findings tbody tr.weak")
        assert labelled.count() == 1
        assert labelled.get_attribute("data-finding-id") == str(weak[0])
        assert labelled.locator("td").first.locator(".weak-label").text_content() == "weak evidence"
        assert labelled.locator(".disposition").inner_text() == DISPOSITIONS["false_alarm"][0]

        page.locator("#queue-weak").check()
        page.wait_for_function(
            "n => document.querySelectorAll('#findings tbody tr').length === n", arg=len(every), **PATIENT
        )
        assert page.evaluate(ROW_IDS) == most_confident_first
        weak_rows = page.locator("#findings tbody tr.weak")
        assert sorted(int(weak_rows.nth(i).get_attribute("data-finding-id")) for i in range(len(weak))) == sorted(weak)
        assert weak_rows.count() == len(weak)
        labels = page.locator("#findings tbody .weak-label")
        assert [labels.nth(i).text_content() for i in range(labels.count())] == ["weak evidence"] * len(weak)
        assert all(weak_rows.nth(i).locator(".weak-label").count() == 1 for i in range(len(weak)))

        # The finding that most frames missed: its strip has detected and missed thumbnails both, when it has any.
        chosen = max(every, key=lambda f: (len(f["evidence"]["missed"]), f["evidence"]["frames_in_view"]))
        with live.http("inspector") as http:
            strip = http.get(f"/api/findings/{chosen['id']}/evidence").json()
        seen, in_view = chosen["evidence"]["frames_detected"], chosen["evidence"]["frames_in_view"]
        assert len(strip["frames"]) == in_view and sum(f["detected"] for f in strip["frames"]) == seen
        page.locator(f"#findings tbody tr[data-finding-id='{chosen['id']}']").click()
        page.wait_for_function(
            "t => document.getElementById('evidence-summary').innerText === t",
            arg=f"Seen in {seen} of {in_view} frames where visible",
            **PATIENT,
        )
        page.wait_for_function(
            "n => document.querySelectorAll('#evidence-strip .evidence-frame').length === n", arg=in_view, **PATIENT
        )
        width, height = strip["image_size_px"]
        page.wait_for_function(f"() => ({THUMBNAILS})().every(t => t.loaded === {width})", **PATIENT)
        thumbnails = page.evaluate(THUMBNAILS)
        assert [t["index"] for t in thumbnails] == [f["index"] for f in strip["frames"]]
        for shown, frame in zip(thumbnails, strip["frames"], strict=True):
            assert (shown["detected"], shown["missed"]) == (frame["detected"], not frame["detected"])
            points = [[float(v) for v in p.split(",")] for p in shown["points"].split()]
            assert points == frame["polyline_px"]
            left, top, thumb_width, thumb_height = shown["image"]
            us, vs = [p[0] for p in points], [p[1] for p in points]
            expected = [
                left + min(us) * thumb_width / width,
                top + min(vs) * thumb_height / height,
                (max(us) - min(us)) * thumb_width / width,
                (max(vs) - min(vs)) * thumb_height / height,
            ]
            assert shown["line"] == pytest.approx(expected, abs=DRAWN_TOLERANCE_PX), frame["index"]
            assert shown["line"][2] + shown["line"][3] > 0  # a line, not a point

        missed = [f["index"] for f in strip["frames"] if not f["detected"]]
        target = missed[0] if missed else strip["frames"][-1]["index"]
        page.locator(f"#evidence-strip .evidence-frame[data-frame='{target}']").click()
        page.wait_for_function(
            "src => document.getElementById('frame').src.endsWith(src)", arg=f"/frames/{target}/image", **PATIENT
        )
        assert re.match(rf"{target + 1} / ", page.locator("#frame-label").inner_text())
        page.wait_for_function(
            "i => document.querySelector('#evidence-strip .evidence-frame.current')?.dataset.frame === String(i)",
            arg=target,
            **PATIENT,
        )
        page.close()
