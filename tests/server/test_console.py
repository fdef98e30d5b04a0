"""Triage, review history and versioning, crops, second opinions, reports and matching across inspections, on a
really ingested sample flight in a database of this module's own."""

from __future__ import annotations

import csv
import io
import json
import threading

import cv2
import numpy as np
import pytest
from pypdf import PdfReader
from sqlalchemy import select, text
from sqlalchemy.exc import DBAPIError

from iiw.pipelines import registry
from iiw.server.cli import main as iiw
from iiw.server.config import Settings, get_settings
from iiw.server.db import make_engine, session_factory, transaction, upgrade
from iiw.server.errors import Conflict
from iiw.server.models import Finding, Flight, ProcessingRun, ReviewEvent, Rivet, RivetSighting
from iiw.server.reviews.crops import MARGIN_PX
from iiw.server.reviews.service import update_review
from tests.support import account_name, api_client, ingest_into


@pytest.fixture(scope="module")
def console(tmp_path_factory, sample_recording, module_database_url):
    """(settings, flight_id) of the sample flight ingested into this module's own database (per backend), free to
    change."""
    root = tmp_path_factory.mktemp("console")
    upgrade(module_database_url)
    settings = Settings(data_dir=root / "data", database_url=module_database_url, viser_port=8390)
    return settings, ingest_into(settings, sample_recording)


@pytest.fixture(scope="module")
def inspector(console):
    with api_client(console[0], role="inspector") as client:
        yield client


def findings_of(client, flight_id, **params):
    """Every finding the queue lists, the weak-evidence ones too."""
    return client.get(f"/api/flights/{flight_id}/findings", params={"all": "true", **params}).json()


def test_a_review_changes_status_bumps_the_version_and_is_in_the_history(console, inspector):
    _, flight_id = console
    finding = findings_of(inspector, flight_id, sort="id")[0]
    response = inspector.patch(
        f"/api/findings/{finding['id']}/review",
        json={
            "version": finding["version"],
            "disposition": "confirmed_crack",
            "severity": "major",
            "notes": "runs from the rivet",
        },
    )
    assert response.status_code == 200, response.text
    reviewed = response.json()
    assert (reviewed["status"], reviewed["disposition"], reviewed["severity"], reviewed["notes"]) == (
        "confirmed",
        "confirmed_crack",
        "major",
        "runs from the rivet",
    )
    assert reviewed["version"] == finding["version"] + 1
    history = inspector.get(f"/api/findings/{finding['id']}/history").json()
    assert {(e["field"], e["before"], e["after"]) for e in history} == {
        ("disposition", None, "confirmed_crack"),
        ("severity", None, "major"),
        ("notes", None, "runs from the rivet"),
        ("status", "new", "confirmed"),
    }
    assert {e["actor"] for e in history} == {account_name("inspector")}

    unchanged = inspector.patch(
        f"/api/findings/{finding['id']}/review", json={"version": reviewed["version"], "severity": "major"}
    ).json()
    assert unchanged["version"] == reviewed["version"]  # nothing changed, nothing recorded
    assert len(inspector.get(f"/api/findings/{finding['id']}/history").json()) == 4


def test_a_stale_edit_is_refused_with_409_and_nothing_is_saved(console, inspector):
    _, flight_id = console
    finding = findings_of(inspector, flight_id, sort="id")[1]
    first = inspector.patch(
        f"/api/findings/{finding['id']}/review", json={"version": finding["version"], "disposition": "scratch"}
    )
    assert first.status_code == 200
    stale = inspector.patch(
        f"/api/findings/{finding['id']}/review", json={"version": finding["version"], "disposition": "false_alarm"}
    )
    assert stale.status_code == 409
    message = stale.json()["detail"]
    assert "changed since you loaded it" in message and f"version {finding['version'] + 1}" in message
    assert "nothing was saved" in message
    now = inspector.get(f"/api/findings/{finding['id']}").json()
    assert (now["disposition"], now["status"]) == ("scratch", "cosmetic")
    assert [
        e["after"]
        for e in inspector.get(f"/api/findings/{finding['id']}/history").json()
        if e["field"] == "disposition"
    ] == ["scratch"]


def test_concurrent_writers_on_one_version_one_wins_and_one_gets_conflict(console):
    settings, flight_id = console
    engine = make_engine(settings.resolved_database_url)
    factory = session_factory(engine)
    with factory() as session:
        finding = session.scalars(select(Finding).where(Finding.flight_id == flight_id).order_by(Finding.id)).all()[2]
        finding_id, version = finding.id, finding.version
    barrier, outcomes = threading.Barrier(2), []

    def write(disposition: str) -> None:
        try:
            with transaction(factory) as session:
                session.get(Finding, finding_id)
                barrier.wait(timeout=10)
                update_review(
                    session,
                    finding_id=finding_id,
                    expected_version=version,
                    actor=disposition,
                    changes={"disposition": disposition},
                )
            outcomes.append("saved")
        except Conflict:
            outcomes.append("conflict")

    threads = [threading.Thread(target=write, args=(d,)) for d in ("dent", "corrosion")]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=60)
    assert sorted(outcomes) == ["conflict", "saved"]
    with factory() as session:
        events = session.scalars(
            select(ReviewEvent).where(ReviewEvent.finding_id == finding_id, ReviewEvent.field == "disposition")
        ).all()
        assert len(events) == 1 and session.get(Finding, finding_id).disposition == events[0].after
    engine.dispose()


def test_the_review_history_cannot_be_rewritten_in_the_database(console, inspector):
    settings, flight_id = console
    finding = findings_of(inspector, flight_id, sort="id")[0]
    assert inspector.get(f"/api/findings/{finding['id']}/history").json()
    engine = make_engine(settings.resolved_database_url)
    with pytest.raises(DBAPIError, match="append-only"):
        with engine.begin() as connection:
            connection.execute(text("UPDATE review_events SET after = 'tampered'"))
    engine.dispose()


def test_bad_reviews_get_one_clear_422(console, inspector):
    finding = findings_of(inspector, console[1], sort="id")[3]
    for body in (
        {"version": finding["version"], "disposition": "looks fine"},
        {"version": finding["version"], "severity": "apocalyptic"},
        {"version": finding["version"], "status": "confirmed"},
        {"disposition": "dent"},
    ):
        response = inspector.patch(f"/api/findings/{finding['id']}/review", json=body)
        assert response.status_code == 422, body
    assert inspector.patch("/api/findings/999999/review", json={"version": 1, "notes": "x"}).status_code == 404


def test_the_queue_filters_and_sorts(
    console,
    inspector,
):
    settings, flight_id = console
    everything = findings_of(inspector, flight_id)
    engine = make_engine(settings.resolved_database_url)
    with session_factory(engine)() as session:
        rows = session.scalars(select(Finding).where(Finding.flight_id == flight_id)).all()
    engine.dispose()
    assert len(everything) == len(rows) >= 4
    threshold = float(np.median([r.confidence for r in rows]))
    assert {f["id"] for f in findings_of(inspector, flight_id, min_confidence=threshold)} == {
        r.id for r in rows if r.confidence >= threshold
    }
    assert {f["id"] for f in findings_of(inspector, flight_id, status="confirmed")} == {
        r.id for r in rows if r.status == "confirmed"
    }
    kind = rows[0].kind
    assert {f["id"] for f in findings_of(inspector, flight_id, kind=kind)} == {r.id for r in rows if r.kind == kind}
    lengths = sorted(r.length_mm for r in rows if r.length_mm is not None)
    low, high = lengths[len(lengths) // 4], lengths[3 * len(lengths) // 4]
    assert {f["id"] for f in findings_of(inspector, flight_id, min_length_mm=low, max_length_mm=high)} == {
        r.id for r in rows if r.length_mm is not None and low <= r.length_mm <= high
    }
    by_status = [f["status"] for f in findings_of(inspector, flight_id, sort="status")]
    assert by_status == sorted(by_status)


def test_a_finding_shows_its_frames_spread_detector_and_crops(console, inspector):
    settings, flight_id = console
    finding = max(findings_of(inspector, flight_id), key=lambda f: f["observations"])
    detail = inspector.get(f"/api/findings/{finding['id']}").json()
    positions = np.array([o["position"] for o in detail["observation_list"] if o["position"]])
    assert detail["frame_indices"] == sorted({o["frame_index"] for o in detail["observation_list"]})
    if len(positions) >= 2:
        np.testing.assert_allclose(detail["position_spread_mm"], positions.std(axis=0, ddof=1) * 1000, rtol=1e-9)
    observation = detail["observation_list"][0]
    assert (
        observation["detector"] == "baseline"
        and observation["params"] == registry.get("detector", "baseline").validate(observation["params"]).model_dump()
    )
    x0, y0, x1, y1 = observation["bbox"]
    width, height = 848, 480
    expected = (
        min(height, y1 + MARGIN_PX) - max(0, y0 - MARGIN_PX),
        min(width, x1 + MARGIN_PX) - max(0, x0 - MARGIN_PX),
    )
    for view in ("raw", "enhanced"):
        response = inspector.get(f"/api/detections/{observation['detection_id']}/crop", params={"view": view})
        assert response.status_code == 200 and response.headers["content-type"] == "image/jpeg"
        crop = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_COLOR)
        assert crop.shape[:2] == expected


@pytest.mark.slow
def test_a_second_opinion_runs_every_detector_on_every_frame_that_saw_it(console, inspector):
    _, flight_id = console
    finding = max(findings_of(inspector, flight_id), key=lambda f: f["confidence"])
    detail = inspector.get(f"/api/findings/{finding['id']}").json()
    response = inspector.post(f"/api/findings/{finding['id']}/second-opinions")
    assert response.status_code == 201, response.text
    opinion = response.json()
    # A registered detector that cannot run here (its model file missing) is named in the summary instead.
    detectors = [
        e.name for e in registry.entries("detector") if not e.inputs and e.name + " (" not in opinion["summary"]
    ]
    assert "baseline" in detectors
    assert sorted((v["detector"], v["frame_index"]) for v in opinion["verdicts"]) == sorted(
        (d, o["frame_index"]) for d in detectors for o in detail["observation_list"]
    )
    # The baseline found it with its default parameters at ingest, so it must flag it again on every one of them.
    baseline = [v for v in opinion["verdicts"] if v["detector"] == "baseline"]
    assert baseline and all(v["found"] for v in baseline)
    assert "baseline" in opinion["summary"] and opinion["requested_by"] == account_name("inspector")
    verdict = opinion["verdicts"][0]
    image = inspector.get(f"/api/second-opinions/{opinion['id']}/verdicts/{verdict['id']}/evidence")
    assert image.status_code == 200 and image.content[:2] == b"\xff\xd8"
    assert [o["id"] for o in inspector.get(f"/api/findings/{finding['id']}/second-opinions").json()] == [opinion["id"]]


@pytest.mark.slow
def test_a_second_opinion_on_a_region_uses_the_frames_that_saw_it(console, inspector):
    _, flight_id = console
    finding = max(findings_of(inspector, flight_id), key=lambda f: f["observations"])
    opinion = inspector.post(
        f"/api/flights/{flight_id}/second-opinions", json={"center": finding["position"], "radius_m": 0.01}
    )
    assert opinion.status_code == 201, opinion.text
    frames = {v["frame_index"] for v in opinion.json()["verdicts"]}
    seen = set(inspector.get(f"/api/findings/{finding['id']}").json()["frame_indices"])
    assert len(frames & seen) >= len(seen) // 2  # the frames that saw the finding see its point
    far = inspector.post(f"/api/flights/{flight_id}/second-opinions", json={"center": [50, 50, 50], "radius_m": 0.01})
    assert far.status_code == 422 and "no frame" in far.json()["detail"]
    # A finite centre no place has (found by fuzzing the API: it projected to infinity and was a 500).
    nowhere = inspector.post(
        f"/api/flights/{flight_id}/second-opinions", json={"center": [1.5, 1.79e308, 1.79e307], "radius_m": 0.01}
    )
    assert nowhere.status_code == 422 and nowhere.json()["detail"][0]["loc"][-2:] == ["center", 1], nowhere.text


def triage(client, flight_id) -> list[dict]:
    """Review every finding: every third a confirmed crack with notes, the rest false alarms or NDI."""
    for number, finding in enumerate(findings_of(client, flight_id, sort="id")):
        body = {"version": finding["version"]}
        if number % 3 == 0:
            body |= {"disposition": "confirmed_crack", "severity": "critical", "notes": f"crack note {finding['id']}"}
        else:
            body |= {"disposition": "false_alarm" if number % 3 == 1 else "needs_ndi"}
        assert client.patch(f"/api/findings/{finding['id']}/review", json=body).status_code == 200
    return findings_of(client, flight_id, sort="id")


@pytest.mark.slow
def test_reports_hold_every_confirmed_finding_and_the_same_rows(console, tmp_path):
    settings, flight_id = console
    with api_client(settings, role="lead") as lead:
        reviewed = triage(lead, flight_id)
        assert lead.post(f"/api/flights/{flight_id}/signoffs", json={"statement": "accepted"}).status_code == 201
        confirmed = [f for f in reviewed if f["disposition"] == "confirmed_crack"]
        assert confirmed
        as_json = lead.get(f"/api/flights/{flight_id}/report.json").json()
        as_csv = list(csv.DictReader(io.StringIO(lead.get(f"/api/flights/{flight_id}/report.csv").text)))
        pdf = lead.get(f"/api/flights/{flight_id}/report.pdf")
    assert pdf.headers["content-type"] == "application/pdf"
    assert [r["id"] for r in as_json["findings"]] == [int(r["id"]) for r in as_csv] == [f["id"] for f in reviewed]
    for row, line, finding in zip(as_json["findings"], as_csv, reviewed, strict=False):
        assert row["disposition"] == line["disposition"] == finding["disposition"]
        assert (row["notes"] or "") == line["notes"] == (finding["notes"] or "")
        assert row["x_m"] == pytest.approx(float(line["x_m"])) == pytest.approx(finding["position"][0], abs=1e-5)
    assert as_json["signoff"]["by"] == account_name("lead")
    assert {account_name("lead"), account_name("inspector")} <= set(as_json["inspectors"])
    assert as_json["summary"]["by_status"]["confirmed"] == len(confirmed)

    reader = PdfReader(io.BytesIO(pdf.content))
    assert len(reader.pages) >= 1 + len(confirmed)
    first = reader.pages[0].extract_text()
    assert "Signed off by test-lead" in first and as_json["flight"]["name"] in first
    for finding in confirmed:
        page = next(p for p in reader.pages if f"crack note {finding['id']}" in p.extract_text())
        content = page.extract_text()
        assert f"F{finding['id']}" in content and "Confirmed crack" in content and "critical" in content
        assert f"{finding['length_mm']:.1f}" in content if finding["length_mm"] is not None else True
        assert len(page.images) >= 2  # raw and enhanced crops

    out = tmp_path / "report.json"
    settings_env = {"IIW_DATABASE_URL": settings.database_url, "IIW_DATA_DIR": str(settings.data_dir)}
    with pytest.MonkeyPatch.context() as patch:
        for key, value in settings_env.items():
            patch.setenv(key, value)
        get_settings.cache_clear()
        try:
            assert iiw(["report", str(flight_id), "--out", str(out)]) == 0
            assert iiw(["report", str(flight_id), "--out", str(tmp_path / "report.pdf")]) == 0
            assert iiw(["report", str(flight_id), "--out", str(tmp_path / "report.docx")]) == 2
        finally:
            get_settings.cache_clear()
    assert json.loads(out.read_text())["findings"] == as_json["findings"]
    assert PdfReader(tmp_path / "report.pdf").pages[0].extract_text().startswith("Inspection report")
    assert not (tmp_path / "report.docx").exists()


def test_findings_are_matched_across_flights_of_one_structure(console, inspector):
    settings, flight_id = console
    engine = make_engine(settings.resolved_database_url)
    with transaction(session_factory(engine)) as session:
        flight = session.get(Flight, flight_id)
        current = session.scalars(select(Finding).where(Finding.flight_id == flight_id).order_by(Finding.id)).all()
        earlier = Flight(
            name="earlier-inspection",
            structure_id=flight.structure_id,
            source_path="/earlier",
            source_format="native",
            status="complete",
            artefact_dir="flights/earlier",
            pipeline={},
            fusion_gate_m=0.15,
            created_at=flight.created_at.replace(year=flight.created_at.year - 1),
        )
        run = ProcessingRun(number=1, status="complete", pipeline={}, flight=earlier)
        session.add_all([earlier, run])
        # The earlier flight saw all but the last finding, 2 mm off and each 5 mm shorter.
        for finding in current[:-1]:
            session.add(
                Finding(
                    flight=earlier,
                    run=run,
                    kind=finding.kind,
                    x=finding.x + 0.002,
                    y=finding.y,
                    z=finding.z,
                    length_mm=None if finding.length_mm is None else finding.length_mm - 5.0,
                    confidence=finding.confidence,
                    observation_count=1,
                )
            )
        expected_new = current[-1].id
    engine.dispose()
    comparison = inspector.get(f"/api/flights/{flight_id}/comparison").json()
    assert [f["name"] for f in comparison["earlier_flights"]] == ["earlier-inspection"]
    # Rows are the findings either flight lists (reported or reviewed); each earlier copy is as weak as its original.
    listed = {f["id"] for f in inspector.get(f"/api/flights/{flight_id}/findings").json()}
    found = {r["later"]["id"]: r for r in comparison["rows"] if r["change"] == "found again"}
    new = [r["later"]["id"] for r in comparison["rows"] if r["change"] == "new since"]
    assert new == ([expected_new] if expected_new in listed else [])
    assert set(found) == {f.id for f in current[:-1] if f.id in listed}
    assert comparison["not_found_again_count"] == 0
    for row in found.values():
        assert row["distance_mm"] == pytest.approx(2.0, abs=1e-6)
        if row["later"]["length_mm"] is not None:
            assert row["growth_mm"] == pytest.approx(5.0)


@pytest.mark.slow
def test_a_second_opinion_on_a_rivet_looks_where_the_rivet_was_seen(console, inspector):
    settings, flight_id = console
    finding = max(findings_of(inspector, flight_id), key=lambda f: f["confidence"])
    detail = inspector.get(f"/api/findings/{finding['id']}").json()
    engine = make_engine(settings.resolved_database_url)
    with transaction(session_factory(engine)) as session:
        run = session.scalars(select(ProcessingRun).where(ProcessingRun.flight_id == flight_id)).first()
        frames = {f.index: f for f in session.get(Flight, flight_id).frames}
        rivet = Rivet(
            flight_id=flight_id,
            run_id=run.id,
            x=finding["position"][0],
            y=finding["position"][1],
            z=finding["position"][2],
            observation_count=len(detail["observation_list"]),
        )
        for observation in detail["observation_list"]:  # a rivet head where the crack was seen: the crack runs from it
            x0, y0, x1, y1 = observation["bbox"]
            rivet.sightings.append(
                RivetSighting(
                    frame_id=frames[observation["frame_index"]].id, u=(x0 + x1) / 2, v=(y0 + y1) / 2, radius_px=6.0
                )
            )
        session.add(rivet)
        session.flush()
        rivet_id = rivet.id
    engine.dispose()
    response = inspector.post(f"/api/rivets/{rivet_id}/second-opinions")
    assert response.status_code == 201, response.text
    opinion = response.json()
    assert opinion["target"] == {"rivet_id": rivet_id} and opinion["finding_id"] is None
    baseline = [v for v in opinion["verdicts"] if v["detector"] == "baseline"]
    assert sorted(v["frame_index"] for v in baseline) == sorted(o["frame_index"] for o in detail["observation_list"])
    assert any(v["found"] for v in baseline)
    assert [o["id"] for o in inspector.get(f"/api/rivets/{rivet_id}/second-opinions").json()] == [opinion["id"]]
    assert inspector.post("/api/rivets/999999/second-opinions").status_code == 404
