"""Ingest with the coverage frame policy on worker processes: the flight equals the serial ingest's exactly, every
frame is stored while only the picked ones are processed, and an ingest SIGKILLed while its workers run leaves no
flight and no worker behind."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import psutil
import pytest
from sqlalchemy import select

from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.recordings import open_recording
from iiw.server.db import make_engine, session_factory
from iiw.server.models import Detection, Finding, Flight, Frame
from tests.server.test_crash_safety import iiw_process
from tests.support import ingest_into

pytestmark = pytest.mark.slow

COVERAGE = PipelineChoice(frame_policy={"mode": "coverage", "lag_frames": 4, "views_per_candidate": 3})


@pytest.fixture(scope="module")
def fast_recording(tmp_path_factory) -> Path:
    """36 frames of the line flight at 30 Hz (seed 1): frames a few millimetres apart, most adding nothing."""
    from iiw.pipelines.sample.options import RenderOptions
    from iiw.server.cli_commands import write_sample_flight

    out = tmp_path_factory.mktemp("recordings") / "sample-line-s1-30hz"
    return write_sample_flight(
        out, trajectory="line", seed=1, frames=36, layout="native", options=RenderOptions(frame_rate_hz=30.0)
    )


def stored(settings, flight_id: int) -> dict:
    """What an ingest stored, without ids or paths: frames, each detection and each finding with its evidence."""
    engine = make_engine(settings.resolved_database_url)
    try:
        with session_factory(engine)() as session:
            flight = session.get_one(Flight, flight_id)
            frames = session.scalars(select(Frame).where(Frame.flight_id == flight_id).order_by(Frame.index)).all()
            detections = session.execute(
                select(Frame.index, Detection.x0, Detection.y0, Detection.x1, Detection.y1, Detection.x, Detection.z)
                .join(Frame, Detection.frame_id == Frame.id)
                .where(Frame.flight_id == flight_id)
                .order_by(Detection.id)
            ).all()
            findings = session.scalars(select(Finding).where(Finding.flight_id == flight_id).order_by(Finding.id))
            return {
                "frames": [(f.index, f.timestamp, Path(f.colour_path).name) for f in frames],
                "processed": flight.runs[0].pipeline["frame_policy"]["processed_frames"],
                "policy": flight.runs[0].pipeline["frame_policy"]["params"],
                "detections": [tuple(d) for d in detections],
                "findings": [(f.kind, f.x, f.y, f.z, f.confidence, f.observation_count, f.evidence) for f in findings],
                "structure": (settings.data_dir / flight.artefact_dir / "structure.npz").stat().st_size,
            }
    finally:
        engine.dispose()


def test_a_parallel_ingest_stores_what_a_serial_one_does_and_processes_only_the_frames_the_policy_picks(
    migrated_settings, fast_recording, tmp_path
):
    from iiw.server.config import Settings
    from iiw.server.db import upgrade

    serial_settings = Settings(data_dir=tmp_path / "serial", database_url=f"sqlite:///{tmp_path / 'serial.db'}")
    upgrade(serial_settings.resolved_database_url)
    serial = stored(serial_settings, ingest_into(serial_settings, fast_recording, choice=COVERAGE, workers=0))
    parallel = stored(migrated_settings, ingest_into(migrated_settings, fast_recording, choice=COVERAGE, workers=2))
    assert parallel == serial
    assert [index for index, _, _ in serial["frames"]] == list(range(36))  # every frame is stored
    processed = serial["processed"]
    assert processed[0] == 0 and 3 <= len(processed) < 30, processed
    assert {index for index, *_ in serial["detections"]} <= set(processed) and serial["detections"]
    assert serial["policy"]["mode"] == "coverage" and serial["findings"]
    # The evidence counts only the processed frames as ones that could have seen a finding.
    for *_, evidence in serial["findings"]:
        assert set(evidence["detected"]) | set(evidence["missed"]) <= set(processed)


def test_a_parallel_ingest_killed_while_its_workers_run_leaves_no_flight_and_no_worker(
    migrated_settings, fast_recording
):
    settings = migrated_settings
    flights_dir = settings.data_dir / "flights"
    ingest = iiw_process(
        "ingest", str(fast_recording), "--workers", "2", "--frame-policy", "coverage", settings=settings
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and ingest.poll() is None and not list(flights_dir.glob("*.partial/frames/*")):
        time.sleep(0.05)
    workers = psutil.Process(ingest.pid).children(recursive=True)
    assert ingest.poll() is None and workers, "the ingest should be storing frames on its workers by now"
    ingest.send_signal(signal.SIGKILL)
    ingest.wait(timeout=30)
    assert ingest.returncode == -signal.SIGKILL
    gone, alive = psutil.wait_procs(workers, timeout=90)  # a worker may still be importing on a busy machine
    assert not alive, f"workers outlived the ingest: {alive}"
    engine = make_engine(settings.resolved_database_url)
    try:
        with session_factory(engine)() as session:
            assert session.scalars(select(Flight)).all() == []
            assert session.scalars(select(Frame)).all() == []
    finally:
        engine.dispose()
    # Nothing was renamed into place: the only folder is the partial one, which a later ingest sweeps when stale.
    assert all(p.name.endswith(".partial") for p in flights_dir.iterdir())
    # The recording is still whole and ingests after the kill.
    assert open_recording(fast_recording).frame_count == 36
