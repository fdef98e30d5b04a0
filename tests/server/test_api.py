"""The HTTP API against a real SQLite database holding a really ingested sample flight."""

from __future__ import annotations

import csv
import io

import cv2
import numpy as np
import pytest
from sqlalchemy import func, select

from iiw.server.config import Settings
from iiw.server.db import head_revision, make_engine, session_factory, transaction
from iiw.server.errors import SchemaOutOfDate
from iiw.server.frames.storage import decode_mask_png
from iiw.server.models import Detection, Finding, FindingDetection, Flight, Frame, Structure
from tests.support import api_client


@pytest.fixture(scope="module")
def client(ingested):
    settings, _ = ingested
    with api_client(settings) as test_client:
        yield test_client


@pytest.fixture(scope="module")
def busiest_frame(db, flight) -> Frame:
    """The frame with the most detections."""
    query = (
        select(Frame)
        .join(Detection)
        .where(Frame.flight_id == flight.id)
        .group_by(Frame.id)
        .order_by(func.count(Detection.id).desc())
    )
    return db.scalars(query).first()


def decode_jpeg(data: bytes) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None, "not a decodable JPEG"
    return image


def test_health_reports_the_migration_head(client):
    response = client.get("/api/health")
    assert response.status_code == 200
    assert response.json() == {"status": "ok", "database": "ok", "migration": head_revision()}


def test_flight_list_and_detail_match_the_database(client, db, flight):
    listed = client.get("/api/flights").json()
    assert [f["id"] for f in listed] == [flight.id]
    (summary,) = listed
    finding_rows = db.scalar(select(func.count(Finding.id)).where(Finding.flight_id == flight.id))
    frame_rows = db.scalar(select(func.count(Frame.id)).where(Frame.flight_id == flight.id))
    assert summary["name"] == flight.name and summary["status"] == "complete" and summary["ready"] is True
    assert summary["frame_count"] == frame_rows and summary["finding_count"] == finding_rows

    detail = client.get(f"/api/flights/{flight.id}").json()
    detection_rows = db.scalar(select(func.count(Detection.id)).join(Frame).where(Frame.flight_id == flight.id))
    assert detail["counts"] == {"frames": frame_rows, "detections": detection_rows, "findings": finding_rows}
    assert (detail["camera"]["width"], detail["camera"]["height"]) == (flight.camera.width, flight.camera.height)
    assert detail["camera"]["camera_to_body"] == flight.camera.camera_to_body
    assert detail["structure"] == {"kind": flight.structure.kind, "identifier": flight.structure.identifier}
    assert detail["pipeline"]["detector"]["name"] == "baseline"
    assert client.get(f"/api/flights/{flight.name}").json()["id"] == flight.id


def test_frames_list_positions_and_detection_counts(client, db, flight):
    frames = client.get(f"/api/flights/{flight.id}/frames").json()
    rows = db.scalars(select(Frame).where(Frame.flight_id == flight.id).order_by(Frame.index)).all()
    assert [f["index"] for f in frames] == [r.index for r in rows]
    camera_to_body = np.array(flight.camera.camera_to_body)
    for listed, row in zip(frames, rows, strict=False):
        expected = (np.array(row.body_to_world) @ camera_to_body)[:3, 3]
        np.testing.assert_allclose(listed["position"], expected, atol=1e-9)
        detections = db.scalar(select(func.count(Detection.id)).where(Detection.frame_id == row.id))
        assert listed["detection_count"] == detections
        assert listed["timestamp"] == pytest.approx(row.timestamp)


def test_frame_image_is_the_stored_jpeg_at_the_camera_size(client, ingested, flight):
    response = client.get(f"/api/flights/{flight.id}/frames/0/image")
    assert response.status_code == 200 and response.headers["content-type"] == "image/jpeg"
    assert decode_jpeg(response.content).shape == (flight.camera.height, flight.camera.width, 3)
    assert response.content == (ingested[0].data_dir / flight.frames[0].colour_path).read_bytes()


def test_overlay_tints_the_detection_masks_and_leaves_the_rest(client, flight, busiest_frame):
    url = f"/api/flights/{flight.id}/frames/{busiest_frame.index}"
    raw = decode_jpeg(client.get(f"{url}/image").content).astype(np.float64)
    overlay = decode_jpeg(client.get(f"{url}/overlay").content).astype(np.float64)
    assert overlay.shape == raw.shape == (flight.camera.height, flight.camera.width, 3)

    inside = np.zeros(raw.shape[:2], bool)
    near = np.zeros(raw.shape[:2], bool)  # boxes grown by room for outlines and labels
    for d in busiest_frame.detections:
        inside[d.y0 : d.y1, d.x0 : d.x1] |= decode_mask_png(d.mask_png)
        near[max(0, d.y0 - 30) : d.y1 + 30, max(0, d.x0 - 10) : d.x1 + 150] = True
    difference = np.abs(overlay - raw).mean(axis=2)
    assert inside.any() and (~near).any()
    assert difference[inside].mean() > 25.0
    assert difference[~near].mean() < 3.0


def test_frame_detections_carry_their_finding(client, db, flight, busiest_frame):
    listed = client.get(f"/api/flights/{flight.id}/frames/{busiest_frame.index}/detections").json()
    fused = dict(
        db.execute(
            select(FindingDetection.detection_id, FindingDetection.finding_id)
            .join(Detection, Detection.id == FindingDetection.detection_id)
            .where(Detection.frame_id == busiest_frame.id)
        ).all()
    )
    assert sorted(d["id"] for d in listed) == sorted(d.id for d in busiest_frame.detections)
    for item in listed:
        assert item["finding_id"] == fused.get(item["id"])
    assert [d["confidence"] for d in listed] == sorted((d["confidence"] for d in listed), reverse=True)


def test_findings_list_count_and_sorting(client, db, flight):
    rows = db.scalars(select(Finding).where(Finding.flight_id == flight.id)).all()
    every = {"all": "true"}  # the weak-evidence findings too
    by_confidence = client.get(f"/api/flights/{flight.id}/findings", params=every).json()
    assert len(by_confidence) == len(rows) > 0
    assert [f["confidence"] for f in by_confidence] == sorted((r.confidence for r in rows), reverse=True)
    by_id = client.get(f"/api/flights/{flight.id}/findings", params={"sort": "id", **every}).json()
    assert [f["id"] for f in by_id] == sorted(r.id for r in rows)
    by_length = client.get(f"/api/flights/{flight.id}/findings", params={"sort": "length", **every}).json()
    lengths = [f["length_mm"] for f in by_length if f["length_mm"] is not None]
    assert lengths == sorted(lengths, reverse=True)
    assert client.get(f"/api/flights/{flight.id}/findings", params={"sort": "colour"}).status_code == 422


def test_finding_detail_lists_its_observations(client, db, flight):
    finding = db.scalars(select(Finding).where(Finding.flight_id == flight.id).order_by(Finding.id)).first()
    detail = client.get(f"/api/findings/{finding.id}").json()
    linked = db.scalars(
        select(Detection)
        .join(FindingDetection, FindingDetection.detection_id == Detection.id)
        .where(FindingDetection.finding_id == finding.id)
    ).all()
    assert detail["observations"] == finding.observation_count == len(detail["observation_list"]) == len(linked)
    assert detail["position"] == [finding.x, finding.y, finding.z]
    frame_of = {d.id: d.frame.index for d in linked}
    for observation in detail["observation_list"]:
        assert observation["frame_index"] == frame_of[observation["detection_id"]]
    best = max(linked, key=lambda d: d.confidence)
    assert detail["best_frame_index"] == best.frame.index


@pytest.mark.parametrize(
    "path",
    [
        "/api/flights/999999",
        "/api/flights/no-such-flight/frames",
        "/api/flights/{flight}/frames/99999/image",
        "/api/flights/{flight}/frames/99999/overlay",
        "/api/flights/{flight}/frames/99999/detections",
        "/api/findings/999999",
        "/api/flights/999999/findings.csv",
        "/api/flights/999999/scene",
    ],
)
def test_unknown_things_answer_404_json(client, flight, path):
    response = client.get(path.format(flight=flight.id))
    assert response.status_code == 404
    assert response.headers["content-type"] == "application/json"
    assert "no " in response.json()["detail"]


def test_csv_export_matches_the_json_export(client, flight):
    exported = client.get(f"/api/flights/{flight.id}/findings.json")
    assert exported.status_code == 200 and "attachment" in exported.headers["content-disposition"]
    records = exported.json()["findings"]
    table = client.get(f"/api/flights/{flight.id}/findings.csv")
    assert table.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(table.text)))
    assert len(rows) == len(records) == len(client.get(f"/api/flights/{flight.id}/findings").json())
    for row, record in zip(rows, records, strict=False):
        assert int(row["id"]) == record["id"] and row["kind"] == record["kind"]
        assert [float(row[axis]) for axis in "xyz"] == pytest.approx(record["position"])
        assert float(row["confidence"]) == record["confidence"]
        assert int(row["observations"]) == record["observations"]
        assert (float(row["length_mm"]) if row["length_mm"] else None) == record["length_mm"]


def test_pipelines_lists_baseline_with_bounded_parameters(client):
    entries = client.get("/api/pipelines").json()
    baseline = next(e for e in entries if e["name"] == "baseline")
    assert baseline["kind"] == "detector" and baseline["summary"]
    properties = baseline["params"]["properties"]
    numeric = [p for p in properties.values() if p.get("type") in ("number", "integer")]
    assert numeric and all(
        "minimum" in p and "maximum" in p and p["minimum"] <= p["default"] <= p["maximum"] for p in numeric
    )


def test_pages_and_openapi_are_served(client, flight):
    assert 'id="flights"' in client.get("/").text
    page = client.get(f"/flights/{flight.id}")
    assert page.status_code == 200 and 'id="findings"' in page.text and 'id="scene"' in page.text
    script = client.get("/static/app.js")
    assert script.headers["content-type"].startswith(("text/javascript", "application/javascript"))
    assert "/api/flights/{flight_id}/findings" in client.get("/openapi.json").json()["paths"]
    assert client.get("/docs").status_code == 200


def test_an_empty_migrated_database_lists_no_flights(migrated_settings):
    with api_client(migrated_settings) as empty:
        assert empty.get("/api/flights").json() == []
        assert empty.get("/api/health").json()["status"] == "ok"


def test_startup_refuses_a_database_not_at_the_migration_head(tmp_path):
    settings = Settings(data_dir=tmp_path / "data", database_url=f"sqlite:///{tmp_path / 'unmigrated.sqlite3'}")
    with pytest.raises(SchemaOutOfDate, match="iiw db upgrade"):
        with api_client(settings):
            pass


def test_a_flight_still_ingesting_is_listed_but_has_no_scene(migrated_settings):
    engine = make_engine(migrated_settings.resolved_database_url)
    with transaction(session_factory(engine)) as session:
        session.add(
            Flight(
                name="half-done",
                structure=Structure(kind="bridge", identifier="span-2"),
                source_path="/nowhere",
                source_format="native",
                status="ingesting",
                artefact_dir="flights/none",
                pipeline={},
                fusion_gate_m=0.15,
            )
        )
    engine.dispose()
    with api_client(migrated_settings) as app:
        (listed,) = app.get("/api/flights").json()
        assert (listed["status"], listed["ready"], listed["finding_count"]) == ("ingesting", False, 0)
        scene = app.get(f"/api/flights/{listed['id']}/scene")
        assert scene.status_code == 409 and "ingesting" in scene.json()["detail"]
