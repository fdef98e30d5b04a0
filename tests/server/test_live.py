"""Live sessions over the real WebSocket endpoint: a replayed sample flight gives its ingest's findings while it
plays, an overflowing queue drops frames from processing (stored, counted and reported), bad messages are refused,
and a flight left live by a stopped server is marked failed with its frames kept. The frame policy's part is in
test_live_policy.py."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from sqlalchemy import select

from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.recordings import open_recording
from iiw.pipelines.sample import generate_flight
from iiw.server.db import make_engine, session_factory
from iiw.server.findings.service import export_json
from iiw.server.flights.ingest import ingest_recording
from iiw.server.flights.service import get_flight
from iiw.server.live.cli import stream_recording
from iiw.server.live.protocol import encode_frame
from iiw.server.live.service import start_session
from iiw.server.models import Flight
from tests.server.test_recording_formats import matched_distances
from tests.support import LiveServer, api_client, ensure_user, wait_for

pytestmark = pytest.mark.slow

VEHICLE, PASSWORD = "vehicle-7", "a long vehicle password"
EVERY_FRAME = {"mode": "every_frame"}


@pytest.fixture(scope="module")
def short_flight(tmp_path_factory):
    flight = generate_flight(trajectory="line", seed=5, frames=4)
    return flight.write(tmp_path_factory.mktemp("live") / "flight")


def _factory(settings):
    return session_factory(make_engine(settings.resolved_database_url))


def test_replayed_flight_gives_its_ingest_findings_while_it_plays(short_flight, migrated_settings, tmp_path):
    recording = open_recording(short_flight)
    # A queue long enough that no frame is dropped however busy the machine, and a twentieth of real time (2 s
    # between frames), so that the first frames are answered while later ones are still to be sent.
    settings = migrated_settings.model_copy(update={"live_queue_frames": 8})
    with LiveServer(settings) as live:
        ensure_user(live.app, name=VEHICLE, role="inspector", password=PASSWORD)
        report = stream_recording(
            recording, url=live.url, user=VEHICLE, password=PASSWORD, speed=0.05, frame_policy=EVERY_FRAME
        )
    assert report.sent == 4 and report.dropped == 0 and report.processed == 4
    assert report.processed_while_playing >= 1  # findings arrived before the replay ended
    factory = _factory(migrated_settings)
    with factory() as session:
        flight = get_flight(session, report.flight_id)
        assert flight.status == "complete" and flight.source_format == "live" and flight.frame_count == 4
        live_findings = export_json(session, flight=flight, include_weak=True)["findings"]
    assert report.findings and len(report.findings) == len(live_findings)
    reference = _factory(migrated_settings)
    ingested = ingest_recording(reference, recording=recording, data_dir=tmp_path / "reference")
    with reference() as session:
        ingest_findings = export_json(session, flight=get_flight(session, ingested), include_weak=True)["findings"]
    assert len(live_findings) == len(ingest_findings)
    assert max(matched_distances(live_findings, ingest_findings)) <= 0.005
    # Settling gives each live finding the evidence over the whole flight that the ingest gives its twin.
    for finding in live_findings:
        twin = min(ingest_findings, key=lambda f: np.linalg.norm(np.subtract(f["position"], finding["position"])))
        counts = ("frames_in_view", "frames_detected")
        assert [finding["evidence"][k] for k in counts] == [twin["evidence"][k] for k in counts]


def test_an_overflowing_queue_drops_frames_from_processing_and_reports_them(short_flight, migrated_settings):
    settings = migrated_settings.model_copy(update={"live_queue_frames": 1, "live_workers": 0})
    recording = open_recording(short_flight)
    with LiveServer(settings) as live:
        ensure_user(live.app, name=VEHICLE, role="inspector", password=PASSWORD)
        report = stream_recording(
            recording, url=live.url, user=VEHICLE, password=PASSWORD, speed=50.0, frame_policy=EVERY_FRAME
        )
    # Four frames within 60 ms, every one picked: one is processing, one waits, the rest find the queue full.
    assert report.dropped >= 1 and report.skipped == 0 and report.processed + report.dropped == report.sent == 4
    assert report.complete["dropped"] == report.dropped == len(report.dropped_sequences)
    with _factory(settings)() as session:
        flight = session.get(Flight, report.flight_id)
        assert flight.status == "complete" and flight.dropped_frames == report.dropped
        # Dropped frames are stored all the same, only not processed.
        assert flight.frame_count == report.sent == len(flight.frames)
        assert not {d.frame.index for d in flight.runs[0].detections} & set(report.dropped_sequences)


def _start(camera, *, frame_policy: dict | None = None) -> dict:
    return {
        "type": "start",
        "name": "ws-test",
        "camera": {
            "fx": camera.fx,
            "fy": camera.fy,
            "cx": camera.cx,
            "cy": camera.cy,
            "width": camera.width,
            "height": camera.height,
        },
        "pipeline": {"frame_policy": frame_policy or {}},
    }


def test_bad_start_and_bad_frames_are_refused_and_the_session_goes_on(short_flight, migrated_settings):
    recording = open_recording(short_flight)
    frame = next(recording.frames())
    with api_client(migrated_settings, role="inspector") as client:
        with client.websocket_connect("/api/live") as socket:
            socket.send_text(json.dumps({"type": "start", "name": "x", "camera": {"fx": -1}}))
            answer = json.loads(socket.receive_text())
            assert answer["type"] == "error" and answer["message"].startswith("start message: camera.fx")
        with client.websocket_connect("/api/live") as socket:
            socket.send_text(json.dumps(_start(recording.camera)))
            started = json.loads(socket.receive_text())
            assert started["type"] == "started"
            socket.send_bytes(b"\x00\x00\x00\x05{bad}")
            rejected = json.loads(socket.receive_text())
            assert (
                rejected["type"] == "rejected" and rejected["sequence"] == 0 and "frame header" in rejected["message"]
            )
            socket.send_bytes(encode_frame(frame))
            processed = json.loads(socket.receive_text())
            assert processed["type"] == "processed" and processed["sequence"] == 1 and processed["index"] == 0
            socket.send_text(json.dumps({"type": "end"}))
            complete = json.loads(socket.receive_text())
            assert {k: complete[k] for k in ("type", "flight_id", "frames", "processed", "skipped", "dropped")} == {
                "type": "complete",
                "flight_id": started["flight_id"],
                "frames": 1,
                "processed": 1,
                "skipped": 0,
                "dropped": 0,
            }
            assert complete["latency_ms"]["median"] == complete["latency_ms"]["p95"] == processed["server_ms"]
        status = client.get(f"/api/live/{started['flight_id']}").json()
        assert status["status"] == "complete" and status["frame_count"] == 1
        view = client.get(f"/api/live/{started['flight_id']}/view.jpg")
        assert view.status_code == 200 and view.headers["content-type"] == "image/jpeg"


@pytest.mark.parametrize(
    "camera, named",
    [
        ({"fx": 1e300}, "camera fx must be a focal length"),  # finite, but no projection through it stays finite
        ({"fx": float("inf")}, "camera fx must be a focal length"),
        ({"cx": -1e9}, "camera cx must be within"),
        ({"distortion": [0.1, 1e9]}, "camera distortion coefficients must be"),
        (
            {"camera_to_body": [[1, 0, 0, 1e6], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
            "camera camera_to_body's translation",
        ),
    ],
)
def test_a_camera_past_any_real_one_is_refused_by_name(short_flight, migrated_settings, camera, named):
    start = _start(open_recording(short_flight).camera)
    start["camera"] |= camera
    with api_client(migrated_settings, role="inspector") as client, client.websocket_connect("/api/live") as socket:
        socket.send_text(json.dumps(start))  # json writes inf as Infinity, which a lenient parser would take
        answer = json.loads(socket.receive_text())
    # Refused by the camera model's own bounds (pipelines.frames), which every source of a camera meets.
    assert answer["type"] == "error" and answer["message"].startswith(named), answer


def test_a_frame_posed_off_the_planet_is_refused_and_the_session_goes_on(short_flight, migrated_settings):
    recording = open_recording(short_flight)
    frame = next(recording.frames())
    far = frame.body_to_world.copy()
    far[0, 3] = 1e300
    with api_client(migrated_settings, role="inspector") as client, client.websocket_connect("/api/live") as socket:
        socket.send_text(json.dumps(_start(recording.camera, frame_policy=EVERY_FRAME)))
        assert json.loads(socket.receive_text())["type"] == "started"
        socket.send_bytes(encode_frame(dataclasses.replace(frame, body_to_world=far)))
        rejected = json.loads(socket.receive_text())
        assert rejected["type"] == "rejected" and "world origin" in rejected["message"], rejected
        socket.send_bytes(encode_frame(frame))
        assert json.loads(socket.receive_text())["type"] == "processed"


def test_viewers_may_not_push_a_live_session(migrated_settings):
    from starlette.websockets import WebSocketDisconnect

    with api_client(migrated_settings, role="viewer") as client:
        with pytest.raises(WebSocketDisconnect) as refused:
            with client.websocket_connect("/api/live") as socket:
                socket.receive_text()
        assert refused.value.code == 4403


def test_flight_left_live_by_a_stopped_server_is_marked_failed_with_its_frames(short_flight, migrated_settings):
    recording = open_recording(short_flight)
    factory = _factory(migrated_settings)
    session = start_session(
        factory,
        data_dir=migrated_settings.data_dir,
        name="crashed",
        structure=recording.structure,
        camera=recording.camera,
        choice=PipelineChoice(),
    )
    session.add_frame(next(recording.frames()))
    with factory() as db:
        assert db.get(Flight, session.flight_id).status == "live"
    with api_client(migrated_settings):  # a new server starts
        pass
    with factory() as db:
        flight = db.scalars(select(Flight).where(Flight.id == session.flight_id)).one()
        assert flight.status == "failed" and flight.frame_count == 1 and len(flight.frames) == 1
        assert "server stopped" in flight.status_detail
        assert (migrated_settings.data_dir / flight.frames[0].colour_path).is_file()


def test_live_findings_show_in_the_console_and_the_3d_scene_as_frames_commit(short_flight, migrated_settings):
    recording = open_recording(short_flight)
    frames = list(recording.frames())
    with api_client(migrated_settings, role="inspector") as client:
        with client.websocket_connect("/api/live") as socket:
            socket.send_text(json.dumps(_start(recording.camera, frame_policy=EVERY_FRAME)))
            flight_id = json.loads(socket.receive_text())["flight_id"]
            socket.send_bytes(encode_frame(frames[0]))
            first = json.loads(socket.receive_text())
            assert first["type"] == "processed" and first["findings"]
            # The console's findings of the live flight are the ones just committed.
            listed = client.get(f"/api/flights/{flight_id}/findings", params={"all": "true"}).json()
            assert sorted(f["id"] for f in listed) == sorted(f["id"] for f in first["findings"])
            assert client.get(f"/api/flights/{flight_id}/scene").status_code == 200
            scene = client.app.state.scenes.running(flight_id)

            def markers_show(findings, *, atol=1e-6):
                return scene.facts.keys() == {f["id"] for f in findings} and all(
                    np.allclose(scene.facts[f["id"]].position, f["position"], atol=atol) for f in findings
                )

            assert markers_show(first["findings"])
            assert len(scene.point_cloud.points) == 0  # the structure is fused when the session ends
            for frame in frames[1:3]:
                socket.send_bytes(encode_frame(frame))
                answer = json.loads(socket.receive_text())
                assert answer["type"] == "processed"
                wait_for(
                    lambda findings=answer["findings"]: markers_show(findings),
                    timeout_s=10,
                    what="the scene's markers to follow",
                )
            # Findings seen again keep their ids while the session goes on.
            assert {f["id"] for f in first["findings"]} & {f["id"] for f in answer["findings"]}
            assert len(scene.camera_to_world) == 3
            socket.send_text(json.dumps({"type": "end"}))
            assert json.loads(socket.receive_text())["type"] == "complete"
        wait_for(lambda: len(scene.point_cloud.points) > 0, timeout_s=10, what="the structure in the scene")
        with _factory(migrated_settings)() as session:
            # The scene draws every finding, the weak-evidence ones too.
            stored = export_json(session, flight=get_flight(session, flight_id), include_weak=True)["findings"]
        # (the export rounds positions to 0.01 mm)
        wait_for(lambda: markers_show(stored, atol=1e-5), timeout_s=10, what="the settled findings in the scene")
