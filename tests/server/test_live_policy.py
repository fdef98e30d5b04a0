"""Live sessions and the frame policy: every frame is stored, the policy's picks are processed and none of them is
dropped, skipped frames are counted apart from dropped ones, the decisions are the ingest driver's, a completed
live flight equals an ingest of the same frames with the same policy, and each processed frame's latency is
measured."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.frames import Frame
from iiw.pipelines.recordings import open_recording
from iiw.pipelines.sample import generate_flight
from iiw.pipelines.sample.options import RenderOptions
from iiw.server.db import make_engine, session_factory
from iiw.server.findings.service import export_json
from iiw.server.flights.ingest import ingest_recording
from iiw.server.flights.service import get_flight
from iiw.server.frames.storage import decode_colour, depth_millimetres, encode_jpeg
from iiw.server.live.cli import start_message
from iiw.server.live.protocol import encode_frame
from iiw.server.live.schemas import LatencySummary
from iiw.server.models import Flight
from tests.support import api_client

pytestmark = pytest.mark.slow

STRUCTURE = {"kind": "aircraft", "identifier": "N-POLICY"}


def _start(camera, *, frame_policy: dict) -> dict:
    return start_message(name="policy-test", structure=STRUCTURE, camera=camera, frame_policy=frame_policy)


def _session(client, camera, frames: list[Frame], *, frame_policy: dict) -> tuple[dict, list[dict]]:
    """Stream `frames` (JPEG colour, as stored) as fast as the socket takes them and end the session: the
    started message and every answer after it, up to and with the complete message."""
    with client.websocket_connect("/api/live") as socket:
        socket.send_text(json.dumps(_start(camera, frame_policy=frame_policy)))
        started = json.loads(socket.receive_text())
        assert started["type"] == "started", started
        for frame in frames:
            socket.send_bytes(encode_frame(frame, colour_format="jpeg"))
        socket.send_text(json.dumps({"type": "end"}))
        answers: list[dict] = []
        while not answers or answers[-1]["type"] not in ("complete", "error"):
            answers.append(json.loads(socket.receive_text()))
    return started, answers


def _in_process(settings):
    """Settings whose live sessions process frames in the server process (no worker processes to start)."""
    return settings.model_copy(update={"live_workers": 0})


def _sequences(answers: list[dict], kind: str) -> list[int]:
    return [a["sequence"] for a in answers if a["type"] == kind]


@pytest.fixture(scope="module")
def line_frames():
    flight = generate_flight(trajectory="line", seed=5, frames=4)
    return flight.camera, list(flight.frames())


def test_a_static_camera_is_processed_once_and_new_surface_again(line_frames, migrated_settings):
    """By hand: five frames from one pose show nothing the first did not (no new cells, no finer view), and the
    first frame's detections only steer decisions lag_frames (16) frames later, so frames 1-4 are skipped; frame 5
    comes from the end of the 1.2 m line, 1.2 m along a 1.4 m wide view, so most of its surface is new."""
    camera, frames = line_frames
    still = [replace(frames[0], index=i, timestamp=i / 30.0) for i in range(5)]
    moved = replace(frames[3], index=5, timestamp=5 / 30.0)
    with api_client(_in_process(migrated_settings), role="inspector") as client:
        started, answers = _session(client, camera, [*still, moved], frame_policy={"mode": "coverage"})
        status = client.get(f"/api/live/{started['flight_id']}").json()
    complete = answers[-1]
    assert complete["type"] == "complete"
    assert sorted(_sequences(answers, "processed")) == [0, 5]
    assert sorted(_sequences(answers, "skipped")) == [1, 2, 3, 4]
    assert not _sequences(answers, "dropped")
    assert (complete["frames"], complete["processed"], complete["skipped"], complete["dropped"]) == (6, 2, 4, 0)
    reasons = {a["sequence"]: a["reason"] for a in answers if a["type"] == "skipped"}
    assert all(reason.startswith("adds nothing") for reason in reasons.values()), reasons
    # Skipped frames are stored all the same; the finished session's counts stay in its status.
    assert (status["frame_count"], status["processed_frames"], status["skipped_frames"]) == (6, 2, 4)
    assert status["dropped_frames"] == 0 and status["latency"] is None
    with session_factory(make_engine(migrated_settings.resolved_database_url))() as session:
        flight = session.get(Flight, started["flight_id"])
        assert [frame.index for frame in flight.frames] == list(range(6))
        assert {d.frame.index for d in flight.runs[0].detections} <= {0, 5}
        policy = flight.runs[0].pipeline["frame_policy"]
        assert policy["processed_frames"] == [0, 5] and policy["params"]["mode"] == "coverage"


def _as_stored(frame: Frame) -> Frame:
    """The frame as the console stores and reads it back: JPEG colour, millimetre depth."""
    assert frame.depth is not None
    return replace(
        frame,
        colour=decode_colour(encode_jpeg(frame.colour), name="reference"),
        depth=depth_millimetres(frame.depth).astype(np.float32) / np.float32(1000.0),
    )


def _ingest_decisions(frames: list[Frame], camera, frame_policy: dict) -> list[bool]:
    """What the ingest driver (FlightPipeline.select, serially) processes of `frames`."""
    pipeline = PipelineChoice(frame_policy=frame_policy).resolve()

    def submit(frame: Frame):
        from concurrent.futures import Future

        done: Future = Future()
        done.set_result(pipeline.process(frame, camera=camera))
        return done

    picked = pipeline.select(((f, f) for f in frames), camera=camera, submit=submit, result_of=lambda r: r)
    return [decision.process for _, decision, _ in picked]


@pytest.fixture(scope="module")
def fast_flight(tmp_path_factory):
    """24 frames at 30 Hz along the line (a quick flight: the policy picks runs of frames, then skips)."""
    flight = generate_flight(trajectory="line", seed=5, frames=24, options=RenderOptions(frame_rate_hz=30.0))
    return flight.write(tmp_path_factory.mktemp("live-policy") / "flight")


def test_a_live_flight_decides_and_finds_what_its_ingest_does(fast_flight, migrated_settings, tmp_path):
    """The coverage policy on a 30 Hz flight, frames sent faster than they are processed: the live session picks
    exactly the frames the ingest driver picks (the policy's lag keeps that so while picked frames are processed
    two at once), drops none, and its completed flight has the ingest's findings."""
    recording = open_recording(fast_flight)
    frames = list(recording.frames())
    policy = {"mode": "coverage"}
    expected = _ingest_decisions([_as_stored(f) for f in frames], recording.camera, policy)
    assert 2 <= sum(expected) < len(frames)  # the flight tests both kinds of decision
    settings = migrated_settings.model_copy(update={"live_workers": 2})
    with api_client(settings, role="inspector") as client:
        started, answers = _session(client, recording.camera, frames, frame_policy=policy)
    processed = _sequences(answers, "processed")
    assert processed == sorted(processed)  # committed and answered in frame order
    assert processed == [i for i, picked in enumerate(expected) if picked]
    assert sorted(_sequences(answers, "skipped")) == [i for i, picked in enumerate(expected) if not picked]
    assert answers[-1]["dropped"] == 0 and not _sequences(answers, "dropped")
    factory = session_factory(make_engine(migrated_settings.resolved_database_url))
    ingested = ingest_recording(
        factory, recording=recording, data_dir=tmp_path / "reference", choice=PipelineChoice(frame_policy=policy)
    )
    with factory() as session:
        live = export_json(session, flight=get_flight(session, started["flight_id"]), include_weak=True)["findings"]
        reference = export_json(session, flight=get_flight(session, ingested), include_weak=True)["findings"]
        runs = [get_flight(session, f).runs[0].pipeline["frame_policy"] for f in (started["flight_id"], ingested)]
    assert runs[0] == runs[1]  # the same policy and the same frames processed, in the provenance

    def described(finding: dict) -> tuple:
        return (
            finding["kind"],
            tuple(round(v, 6) for v in finding["position"]),
            finding["observations"],
            round(finding["confidence"], 6),
            finding["evidence"]["frames_in_view"],
            finding["evidence"]["frames_detected"],
        )

    assert live and sorted(map(described, live)) == sorted(map(described, reference))


def test_each_processed_frame_has_its_latency(line_frames, migrated_settings):
    camera, frames = line_frames
    with api_client(_in_process(migrated_settings), role="inspector") as client:
        _, answers = _session(client, camera, frames[:2], frame_policy={"mode": "every_frame"})
    complete = answers[-1]
    latencies = [a["server_ms"] for a in answers if a["type"] == "processed"]
    assert len(latencies) == 2 and all(latency > 0 for latency in latencies)
    # Two frames: the median is their mean and the 95th percentile lies 95 % of the way from one to the other.
    low, high = sorted(latencies)
    assert complete["latency_ms"]["median"] == pytest.approx((low + high) / 2, abs=0.1)
    assert complete["latency_ms"]["p95"] == pytest.approx(low + 0.95 * (high - low), abs=0.1)


def test_latency_summary_is_the_median_and_95th_percentile():
    summary = LatencySummary.of([0.1, 0.4, 0.2, 0.3])
    # Sorted 100, 200, 300, 400 ms: median halfway between 200 and 300; p95 at rank 0.95 * 3 = 2.85.
    assert (summary.frames, summary.median_ms, summary.p95_ms) == (4, 250.0, 385.0)
    assert LatencySummary.of([]).median_ms is None


def test_a_bad_frame_policy_is_refused_before_any_flight(line_frames, migrated_settings):
    camera, _ = line_frames
    with api_client(migrated_settings, role="inspector") as client:
        with client.websocket_connect("/api/live") as socket:
            socket.send_text(json.dumps(_start(camera, frame_policy={"mode": "some_frames"})))
            answer = json.loads(socket.receive_text())
        assert answer["type"] == "error" and "frame_policy" in answer["message"] and "mode" in answer["message"]
    with session_factory(make_engine(migrated_settings.resolved_database_url))() as session:
        assert session.query(Flight).filter(Flight.name == "policy-test").count() == 0
