"""Ingest through the service on both databases, TUM layouts (rendered and real), and atomicity."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sqlalchemy import func, inspect, select

from iiw.pipelines.geometry.evaluation import score_localization, visible_defects
from iiw.pipelines.recordings import open_recording
from iiw.server.db import current_revision, downgrade, head_revision, make_engine, session_factory, upgrade
from iiw.server.findings.service import export_json
from iiw.server.flights.ingest import PipelineChoice, ingest_recording
from iiw.server.flights.service import get_flight
from iiw.server.models import Detection, Finding, FindingDetection, Flight, Frame
from tests.conftest import DATABASES, shared_data


def _factory(settings):
    return session_factory(make_engine(settings.resolved_database_url))


@pytest.mark.parametrize("database_url", DATABASES, indirect=True)
def test_migrations_upgrade_and_downgrade(database_url):
    engine = make_engine(database_url)
    upgrade(database_url)
    assert current_revision(engine) == head_revision()
    assert {"flights", "frames", "detections", "findings", "finding_detections", "review_events"} <= set(
        inspect(engine).get_table_names()
    )
    downgrade(database_url, "base")
    assert current_revision(engine) is None
    assert "flights" not in inspect(engine).get_table_names()
    engine.dispose()


@pytest.mark.parametrize("database_url", DATABASES, indirect=True)
def test_ingest_stores_frames_detections_and_linked_findings(migrated_settings, sample_recording):
    recording = open_recording(sample_recording)
    factory = _factory(migrated_settings)
    flight_id = ingest_recording(factory, recording=recording, data_dir=migrated_settings.data_dir)
    with factory() as session:
        flight = session.get(Flight, flight_id)
        assert flight.status == "complete" and flight.frame_count == recording.frame_count
        assert flight.pipeline["detector"]["name"] == "baseline"
        frames = session.scalars(select(Frame).where(Frame.flight_id == flight_id)).all()
        assert [f.index for f in frames] == list(range(recording.frame_count))
        assert all((migrated_settings.data_dir / f.colour_path).is_file() for f in frames)
        detections = session.scalars(select(Detection).join(Frame).where(Frame.flight_id == flight_id)).all()
        assert detections and all(d.params == flight.pipeline["detector"]["params"] for d in detections)
        findings = session.scalars(select(Finding).where(Finding.flight_id == flight_id)).all()
        links = session.scalar(select(func.count()).select_from(FindingDetection))
        assert sum(f.observation_count for f in findings) == links
        located = [d for d in detections if d.x is not None]
        assert links == len(located)
        # Each finding's position is the robust fusion of its full-view observations (IIW's default): close to
        # their median; it carries a positive-definite covariance, widths and its crack line in the world.
        for finding in findings:
            members = [d for d in finding.detections if not d.truncated] or finding.detections
            median = np.median([[d.x, d.y, d.z] for d in members], axis=0)
            assert np.linalg.norm(np.array([finding.x, finding.y, finding.z]) - median) < 0.003
            covariance = np.array(finding.covariance)
            assert covariance.shape == (3, 3) and np.allclose(covariance, covariance.T)
            assert np.all(np.linalg.eigvalsh(covariance) > 0)
            line = np.array(finding.polyline)
            assert line.shape[1] == 3 and len(line) >= 2 and 0 < finding.width_mean_mm <= finding.width_max_mm
    # Re-ingesting the same recording makes a second flight with a distinct name.
    second = ingest_recording(factory, recording=recording, data_dir=migrated_settings.data_dir)
    with factory() as session:
        assert get_flight(session, second).name == f"{recording.name} (2)"


@pytest.mark.slow
def test_failed_ingest_leaves_nothing(migrated_settings, sample_recording, tmp_path):
    """A depth frame that cannot be decoded late in the flight rolls the whole ingest back."""
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(sample_recording, broken)
    last = sorted((broken / "depth").iterdir())[-1]
    last.write_bytes(last.read_bytes()[: len(last.read_bytes()) // 3])
    factory = _factory(migrated_settings)
    from iiw.pipelines.errors import RecordingError

    with pytest.raises(RecordingError, match=last.name):
        ingest_recording(factory, recording=open_recording(broken), data_dir=migrated_settings.data_dir)
    with factory() as session:
        assert session.scalar(select(func.count()).select_from(Flight)) == 0
        assert session.scalar(select(func.count()).select_from(Frame)) == 0
    flights_dir = migrated_settings.data_dir / "flights"
    assert not flights_dir.exists() or not any(flights_dir.iterdir())


@pytest.mark.slow
def test_rendered_tum_layout_with_intrinsics_flag_is_located(migrated_settings, tmp_path):
    """The TUM layout (camera poses, depth scale 5000) gives the same quality as the native one."""
    from iiw.server.cli_commands import write_sample_flight

    out = write_sample_flight(tmp_path / "tum", trajectory="zigzag", seed=7, frames=16, layout="tum")
    (out / "intrinsics.json").unlink()  # force the --intrinsics path a user of a bare TUM folder takes
    native_camera = open_recording(
        write_sample_flight(tmp_path / "nat", trajectory="zigzag", seed=7, frames=1, layout="native")
    ).camera
    intrinsics = (native_camera.fx, native_camera.fy, native_camera.cx, native_camera.cy)
    recording = open_recording(out, format="tum", intrinsics=intrinsics)
    assert recording.format == "tum" and recording.camera.depth_scale == 5000
    factory = _factory(migrated_settings)
    flight_id = ingest_recording(factory, recording=recording, data_dir=migrated_settings.data_dir)
    with factory() as session:
        findings = export_json(session, flight=get_flight(session, flight_id))["findings"]
    poses = [f.camera_to_world(recording.camera) for f in recording.frames()]
    truth = json.loads((out / "ground_truth.json").read_text())
    shown = visible_defects(
        [d for d in truth["defects"] if d["kind"] == "crack"], camera=recording.camera, camera_to_world=poses
    )
    score = score_localization([f["position"] for f in findings], [d["position"] for d in shown])
    assert score.recall >= 0.6 and score.mean_error_m <= 0.1, score


@pytest.mark.slow
@pytest.mark.shared_data
@pytest.mark.parametrize("folder, frames", [("tum_rgbd_fr1_desk_subset", 9), ("tum_rgbd_fr3_cabinet_keyframes", 29)])
def test_real_tum_recordings_ingest(migrated_settings, folder, frames):
    recording = open_recording(shared_data(folder), format="tum")
    factory = _factory(migrated_settings)
    flight_id = ingest_recording(
        factory, recording=recording, data_dir=migrated_settings.data_dir, choice=PipelineChoice()
    )
    with factory() as session:
        flight = session.get(Flight, flight_id)
        assert flight.status == "complete" and flight.frame_count == frames
        assert flight.source_format == "tum"
