"""Lossless, reproducible runs: the database keeps the whole camera, and a flight processed again with the chain and
detector of its ingest finds exactly what the ingest found, for a distorted lens and for a stereo-only rig."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from sqlalchemy import select

from iiw.pipelines.frames import CameraModel, StereoCalibration
from iiw.pipelines.recordings import open_recording
from iiw.pipelines.recordings.writers import write_native
from iiw.pipelines.sample import generate_flight
from iiw.pipelines.sample.options import RenderOptions
from iiw.server.db import make_engine, session_factory
from iiw.server.flights.cameras import camera_model, camera_row
from iiw.server.flights.ingest import ingest_recording
from iiw.server.models import Detection, Finding, Flight, ProcessingRun
from iiw.server.runs.process import execute_run, rerun_choice, start_run

# A mild barrel lens (OpenCV k1 k2 p1 p2 k3): pixels near the corners move by several pixels when undistorted.
DISTORTION = (-0.12, 0.03, 0.0008, -0.0005, 0.002)


def test_a_camera_row_keeps_the_whole_camera():
    tilted = np.eye(4)
    tilted[:3, :3] = [[1, 0, 0], [0, 0.8, -0.6], [0, 0.6, 0.8]]
    tilted[:3, 3] = [0.01, -0.02, 0.3]
    right_from_left = np.eye(4)
    right_from_left[:3, 3] = [-0.095, 0.001, 0.0]
    camera = CameraModel(
        fx=610.5,
        fy=611.25,
        cx=322.1,
        cy=241.7,
        width=640,
        height=480,
        depth_scale=5000.0,
        camera_to_body=tilted,
        distortion=DISTORTION,
        right=StereoCalibration(
            fx=605.0,
            fy=606.0,
            cx=318.0,
            cy=238.5,
            baseline_m=0.095,
            distortion=(0.01, -0.002, 0.0, 0.0),
            right_from_left=right_from_left,
        ),
    )
    back = camera_model(camera_row(camera))
    for name in ("fx", "fy", "cx", "cy", "width", "height", "depth_scale", "distortion"):
        assert getattr(back, name) == getattr(camera, name), name
    np.testing.assert_array_equal(back.camera_to_body, tilted)
    for name in ("fx", "fy", "cx", "cy", "baseline_m", "distortion"):
        assert getattr(back.right, name) == getattr(camera.right, name), name
    np.testing.assert_array_equal(back.right.right_from_left, right_from_left)
    single = camera_model(camera_row(replace(camera, distortion=(), right=None)))
    assert single.right is None and single.distortion == ()


def _recording(tmp_path, *, options: RenderOptions, distortion: tuple[float, ...] = ()):
    flight = generate_flight(trajectory="line", seed=7, frames=4, options=options)
    folder = write_native(
        tmp_path / "recording",
        name=flight.name,
        structure=flight.structure,
        camera=replace(flight.camera, distortion=distortion),
        frames=flight.frames(),
        ground_truth=flight.ground_truth,
    )
    return open_recording(folder)


def _run_contents(session, run_id: int) -> dict:
    """What a run found, in a form two runs can be compared by: detections and findings, exactly."""
    detections = session.execute(
        select(
            Detection.frame_id,
            Detection.kind,
            Detection.x0,
            Detection.y0,
            Detection.x1,
            Detection.y1,
            Detection.x,
            Detection.y,
            Detection.z,
            Detection.length_mm,
        )
        .where(Detection.run_id == run_id)
        .order_by(Detection.id)
    ).all()
    findings = session.scalars(select(Finding).where(Finding.run_id == run_id).order_by(Finding.id)).all()
    return {
        "detections": [tuple(row) for row in detections],
        "findings": [
            (f.kind, f.x, f.y, f.z, f.length_mm, f.observation_count, f.confidence, f.width_mean_mm) for f in findings
        ],
    }


def _ingest_and_run_again(settings, recording) -> tuple[dict, dict, CameraModel]:
    factory = session_factory(make_engine(settings.resolved_database_url))
    flight_id = ingest_recording(factory, recording=recording, data_dir=settings.data_dir)
    with factory() as session:
        flight = session.get(Flight, flight_id)
        ingest = flight.pipeline
        choice = rerun_choice(
            flight,
            detector=ingest["detector"]["name"],
            params=ingest["detector"]["params"],
            chain=[{"name": f["name"], "params": f["params"]} for f in ingest["filters"]],
        )
        stored_camera = camera_model(flight.camera)
    started = start_run(factory, flight_ref=flight_id, choice=choice)
    execute_run(factory, started=started, data_dir=settings.data_dir)
    with factory() as session:
        runs = {r.number: r for r in session.scalars(select(ProcessingRun).where(ProcessingRun.flight_id == flight_id))}
        assert runs[2].status == "complete", runs[2].error
        return _run_contents(session, runs[1].id), _run_contents(session, runs[2].id), stored_camera


@pytest.mark.slow
def test_a_distorted_flight_processed_again_finds_exactly_its_ingest(migrated_settings, tmp_path):
    recording = _recording(tmp_path, options=RenderOptions(), distortion=DISTORTION)
    assert recording.camera.distortion == pytest.approx(DISTORTION)
    first, again, camera = _ingest_and_run_again(migrated_settings, recording)
    assert camera.distortion == recording.camera.distortion  # the re-run undistorts as the ingest did
    assert first["findings"] and any(d[6] is not None for d in first["detections"])
    assert again == first


@pytest.mark.slow
def test_a_stereo_only_flight_processed_again_finds_exactly_its_ingest(migrated_settings, tmp_path):
    recording = _recording(tmp_path, options=RenderOptions(stereo_baseline_m=0.095, depth=False))
    assert all(f.depth is None and f.right is not None for f in recording.frames())
    first, again, camera = _ingest_and_run_again(migrated_settings, recording)
    # Without its right camera the re-run would have no depth and so no located detection and no finding.
    assert camera.right is not None and camera.right.baseline_m == pytest.approx(0.095)
    assert first["findings"] and any(d[6] is not None for d in first["detections"])
    assert again == first
