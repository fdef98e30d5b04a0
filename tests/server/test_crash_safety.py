"""Crash safety, on SQLite and PostgreSQL: a real `iiw ingest` process SIGKILLed at seeded random points (while
frames are written, while results are fused and committed, at start-up), then restarted: the database ends with one
flight identical to an uninterrupted ingest (nothing lost, nothing duplicated) and no artefact folder a flight does
not own. A real `iiw serve` SIGKILLed during a live session: the next start marks the flight failed, and the frames
committed before are whole and each there once, and its worker processes end with it."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from sqlalchemy import select

from iiw.server.db import make_engine, session_factory
from iiw.server.models import Detection, Finding, Flight, Frame
from tests.support import console_answers, free_port, wait_for

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
KILLS_PER_BACKEND = 4
SEED = 9


def iiw_process(*args: str, settings, extra_env: dict[str, str] | None = None) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if not k.startswith("IIW_")}
    env.update(
        IIW_DATA_DIR=str(settings.data_dir), IIW_DATABASE_URL=settings.resolved_database_url, **(extra_env or {})
    )
    return subprocess.Popen(
        [sys.executable, "-m", "iiw.server.cli", *args],
        env=env,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def contents(session, flight: Flight) -> dict:
    """What an ingest stored for a flight, without ids: frames, detections per frame and fused findings."""
    frames = session.scalars(select(Frame).where(Frame.flight_id == flight.id).order_by(Frame.index)).all()
    detections = session.execute(
        select(Frame.index, Detection.kind, Detection.x0, Detection.y0, Detection.x1, Detection.y1)
        .join(Frame, Detection.frame_id == Frame.id)
        .where(Frame.flight_id == flight.id)
    ).all()
    findings = session.scalars(select(Finding).where(Finding.flight_id == flight.id)).all()
    return {
        "status": flight.status,
        "frame_count": flight.frame_count,
        "frames": [(f.index, round(f.timestamp, 6)) for f in frames],
        "detections": sorted(tuple(d) for d in detections),
        "findings": sorted(
            (f.kind, round(f.x, 6), round(f.y, 6), round(f.z, 6), f.observation_count) for f in findings
        ),
    }


def kill_points(frame_count: int) -> list[tuple[str, int, float]]:
    """Seeded (phase, frame, extra delay in s) points: mid-frames, after the last frame (fusion and commit), or
    during start-up."""
    rng = random.Random(SEED)
    points = [("frame", rng.randrange(frame_count), rng.uniform(0, 0.2)) for _ in range(KILLS_PER_BACKEND - 2)]
    points.append(("fusion", frame_count - 1, rng.uniform(0, 0.3)))
    points.append(("startup", 0, rng.uniform(0.3, 1.5)))
    return points


def wait_for_point(process: subprocess.Popen, flights_dir: Path, phase: str, frame: int, timeout_s: float = 90):
    deadline = time.monotonic() + timeout_s
    if phase == "frame":
        marker = f"*.partial/frames/{frame:06d}.jpg"
    elif phase == "fusion":
        marker = "*.partial/structure.npz"
    else:
        return
    while time.monotonic() < deadline and process.poll() is None:
        if list(flights_dir.glob(marker)):
            return
        time.sleep(0.01)


@pytest.fixture(scope="module")
def reference(tmp_path_factory, tiny_recording) -> dict:
    """What an uninterrupted in-process ingest of `tiny_recording` stores (its own SQLite database)."""
    from iiw.pipelines.recordings import open_recording
    from iiw.server.db import upgrade
    from iiw.server.flights.ingest import ingest_recording

    root = tmp_path_factory.mktemp("reference")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    engine = make_engine(url)
    factory = session_factory(engine)
    flight_id = ingest_recording(factory, recording=open_recording(tiny_recording), data_dir=root / "data")
    with factory() as session:
        stored = contents(session, session.get(Flight, flight_id))
    engine.dispose()
    assert stored["status"] == "complete" and stored["detections"] and stored["findings"]
    return stored


def test_an_ingest_killed_anywhere_restarts_to_one_identical_flight(migrated_settings, tiny_recording, reference):
    settings = migrated_settings
    flights_dir = settings.data_dir / "flights"
    engine = make_engine(settings.resolved_database_url)
    factory = session_factory(engine)

    def stored() -> list[dict]:
        """Every flight in the database, as contents: after any kill, none or one identical to the reference."""
        with factory() as session:
            flights = [contents(session, flight) for flight in session.scalars(select(Flight))]
        assert flights in ([], [reference]), flights
        return flights

    outcomes = []
    for phase, frame, delay in kill_points(reference["frame_count"]):
        process = iiw_process("ingest", str(tiny_recording), settings=settings)
        wait_for_point(process, flights_dir, phase, frame)
        time.sleep(delay)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
        assert process.returncode in (-signal.SIGKILL, 0), process.stderr.read()
        outcomes.append((phase, process.returncode, len(stored())))
        if outcomes[-1][2]:
            break  # it committed before the kill: another ingest of the same recording is refused as a duplicate
    print("kill points (phase, exit code, flights stored):", outcomes)
    assert any(code == -signal.SIGKILL for _, code, _ in outcomes), outcomes

    restarted = iiw_process("ingest", str(tiny_recording), settings=settings)
    _, stderr = restarted.communicate(timeout=300)
    committed_before = outcomes[-1][2] == 1
    assert restarted.returncode == (2 if committed_before else 0), stderr
    assert stored() == [reference]
    with factory() as session:
        flight = session.scalars(select(Flight)).one()
        assert all((settings.data_dir / row.colour_path).is_file() for row in flight.frames)
        owned = Path(flight.artefact_dir).name
    engine.dispose()
    # Killed ingests leave only their .partial staging folders (swept once stale), never a folder that looks
    # committed without a flight.
    assert {p.name for p in flights_dir.iterdir() if not p.name.endswith(".partial")} == {owned}


@pytest.mark.parametrize("database_backend", ["sqlite"], indirect=True)
def test_killed_staging_folders_are_swept_once_stale(migrated_settings, tiny_recording):
    from iiw.server.flights.ingest import STALE_PARTIAL_S, sweep_partial_folders

    settings = migrated_settings
    flights_dir = settings.data_dir / "flights"
    process = iiw_process("ingest", str(tiny_recording), settings=settings)
    wait_for_point(process, flights_dir, "frame", 1)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    partial = list(flights_dir.glob("*.partial"))
    assert len(partial) == 1
    sweep_partial_folders(flights_dir)
    assert partial[0].exists(), "a recent staging folder may still be written by a live ingest"
    old = time.time() - STALE_PARTIAL_S - 60
    for path in (partial[0], partial[0] / "frames"):
        os.utime(path, (old, old))
    sweep_partial_folders(flights_dir)
    assert not partial[0].exists()


def test_a_console_killed_during_a_live_session_keeps_whole_frames_and_marks_it_failed(
    migrated_settings, tiny_recording, reference
):
    """`iiw stream` feeds a real `iiw serve`, which is SIGKILLed after a seeded number of committed frames; the next
    server start marks the flight failed, and every frame committed before is whole (files, detections exactly as an
    ingest of that frame finds them), none twice."""
    settings = migrated_settings
    rng = random.Random(SEED + 1)
    committed_before_kill, delay = rng.randint(1, reference["frame_count"] - 1), rng.uniform(0, 0.4)
    env_user = {"IIW_USER": "vehicle-live", "IIW_PASSWORD": "a long vehicle password"}
    added = iiw_process(
        "user",
        "add",
        env_user["IIW_USER"],
        "--role",
        "inspector",
        "--password",
        env_user["IIW_PASSWORD"],
        settings=settings,
    )
    assert added.wait(timeout=120) == 0, added.stderr.read()
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    server = iiw_process("serve", "--port", str(port), settings=settings)
    stream = None
    engine = make_engine(settings.resolved_database_url)
    factory = session_factory(engine)

    def live_frames() -> int | None:
        with factory() as session:
            flight = session.scalars(select(Flight)).first()
            return None if flight is None else flight.frame_count if flight.status == "live" else -1

    try:
        wait_for(lambda: console_answers(base), timeout_s=120, what="iiw serve to answer")
        stream = iiw_process(
            "stream", str(tiny_recording), "--url", base, "--speed", "0.05", settings=settings, extra_env=env_user
        )
        wait_for(
            lambda: (live_frames() or 0) >= committed_before_kill or (live_frames() == -1),
            timeout_s=180,
            what=f"{committed_before_kill} live frames committed",
        )
        assert live_frames() != -1, "the live session ended before the kill point"
        time.sleep(delay)
        workers = psutil.Process(server.pid).children(recursive=True)
        assert workers, "the live session's worker processes should be running by now"
        server.send_signal(signal.SIGKILL)
        assert server.wait(timeout=30) == -signal.SIGKILL
        stream.wait(timeout=120)
        _, alive = psutil.wait_procs(workers, timeout=60)
        assert not alive, f"the live session's workers outlived their console: {alive}"
    finally:
        for process in (stream, server):
            if process is not None and process.poll() is None:
                process.kill()
                process.wait(timeout=30)
    restarted = iiw_process("serve", "--port", str(port), settings=settings)
    try:
        wait_for(lambda: console_answers(base), timeout_s=120, what="the restarted iiw serve to answer")
    finally:
        restarted.send_signal(signal.SIGTERM)
        restarted.wait(timeout=60)

    by_time = {timestamp: index for index, timestamp in reference["frames"]}
    with factory() as session:
        flight = session.scalars(select(Flight)).one()
        stored = contents(session, flight)
        assert flight.status == "failed" and "server stopped" in (flight.status_detail or ""), flight.status_detail
        assert flight.frame_count == len(stored["frames"]) >= committed_before_kill
        assert [index for index, _ in stored["frames"]] == list(range(len(stored["frames"])))
        timestamps = [timestamp for _, timestamp in stored["frames"]]
        assert len(set(timestamps)) == len(timestamps) and set(timestamps) <= set(by_time)
        for row in flight.frames:
            assert (settings.data_dir / row.colour_path).is_file() and (settings.data_dir / row.depth_path).is_file()
        # Each committed frame holds exactly the detections an ingest (same frame policy) finds in the same recorded
        # frame, except that the latest stored frames may not have been processed yet: frames are stored as they
        # arrive, and processed and committed in frame order after, so from the first one missing its detections
        # on, none has any.
        unprocessed_from = None
        for index, timestamp in stored["frames"]:
            mine = [d[1:] for d in stored["detections"] if d[0] == index]
            theirs = [d[1:] for d in reference["detections"] if d[0] == by_time[timestamp]]
            if unprocessed_from is None and not mine and theirs:
                unprocessed_from = index
            assert mine == (theirs if unprocessed_from is None else []), f"live frame {index} (t={timestamp})"
    engine.dispose()
