"""One sample flight written as every format IIW reads gives the same findings; corrupt inputs exit non-zero with
one line and leave the database as it was; a second ingest of the same recording is reported."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import func, select

from iiw.pipelines.recordings import open_recording, write_recording
from iiw.pipelines.recordings.writers import write_tum
from iiw.pipelines.sample import generate_flight
from iiw.pipelines.sample.options import RenderOptions
from iiw.server import cli
from iiw.server.config import get_settings
from iiw.server.db import make_engine, session_factory
from iiw.server.findings.service import export_json
from iiw.server.flights.ingest import ingest_recording
from iiw.server.flights.service import get_flight
from iiw.server.models import Flight, Frame

FRAMES = 3
FORMATS = ["tum", "ros1", "ros2", "ros2-mcap", "realsense-bag", "realsense-db3"]
NAMES = {
    "native": "native",
    "tum": "tum",
    "ros1": "flight.bag",
    "ros2": "ros2",
    "ros2-mcap": "mcap",
    "realsense-bag": "d455.bag",
    "realsense-db3": "d455.db3",
    "video": "clip.mp4",
    "stereo": "stereo",
}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """The line sample flight (seed 3, 3 frames) in every layout, written once for the module."""
    # With a right camera rendered too; colour and depth are those of the plain RGB-D flight of this seed.
    flight = generate_flight(trajectory="line", seed=3, frames=FRAMES, options=RenderOptions(stereo_baseline_m=0.1))
    root = tmp_path_factory.mktemp("formats")
    paths = {
        "native": flight.write(root / NAMES["native"]),
        "tum": write_tum(root / NAMES["tum"], camera=flight.camera, frames=flight.frames(), ground_truth=None),
    }
    for layout in [*FORMATS[1:], "video", "stereo"]:
        paths[layout] = write_recording(
            root / NAMES[layout], layout=layout, camera=flight.camera, frames=flight.frames()
        )
    return paths


def _findings(settings, path) -> list[dict]:
    factory = session_factory(make_engine(settings.resolved_database_url))
    flight_id = ingest_recording(factory, recording=open_recording(path), data_dir=settings.data_dir)
    with factory() as session:
        return export_json(session, flight=get_flight(session, flight_id), include_weak=True)["findings"]


@pytest.fixture(scope="module")
def native_findings(recordings, tmp_path_factory):
    from iiw.server.config import Settings
    from iiw.server.db import upgrade

    root = tmp_path_factory.mktemp("native-db")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    found = _findings(Settings(data_dir=root / "data", database_url=url), recordings["native"])
    assert len(found) >= 3
    return found


@pytest.mark.parametrize("layout", FORMATS)
@pytest.mark.slow
def test_every_format_gives_the_native_findings_within_5_mm(layout, recordings, native_findings, migrated_settings):
    found = _findings(migrated_settings, recordings[layout])
    assert len(found) == len(native_findings)
    assert max(matched_distances(found, native_findings)) <= 0.005
    assert sorted(f["kind"] for f in found) == sorted(f["kind"] for f in native_findings)


def matched_distances(found: list[dict], reference: list[dict]) -> list[float]:
    """For each reference finding, the distance (m) to its nearest found finding of the same kind; each found
    finding may be the nearest of one reference finding only."""
    distances, used = [], set()
    for finding in reference:
        candidates = [
            (np.linalg.norm(np.subtract(f["position"], finding["position"])), i)
            for i, f in enumerate(found)
            if f["kind"] == finding["kind"]
        ]
        distance, nearest = min(candidates)
        assert nearest not in used, "two reference findings share one nearest finding"
        used.add(nearest)
        distances.append(float(distance))
    return distances


def test_stereo_sequence_gives_the_native_findings_within_50_mm(recordings, native_findings, migrated_settings):
    """Depth from the stereo matcher instead of the depth sensor: every native finding is found again within 50 mm,
    and a finding away from all of them (a stereo mismatch) is only weak evidence, never reported."""
    found = _findings(migrated_settings, recordings["stereo"])
    assert len(found) >= len(native_findings) - 1
    ours = np.array([f["position"] for f in found])
    theirs = np.array([f["position"] for f in native_findings])
    assert max(np.linalg.norm(ours - f["position"], axis=1).min() for f in native_findings) <= 0.05
    for finding in found:
        if np.linalg.norm(theirs - finding["position"], axis=1).min() > 0.05:
            assert finding["weak_evidence"], finding


def test_video_gives_detections_on_frames_but_no_3d_findings(recordings, migrated_settings):
    factory = session_factory(make_engine(migrated_settings.resolved_database_url))
    flight_id = ingest_recording(
        factory, recording=open_recording(recordings["video"]), data_dir=migrated_settings.data_dir
    )
    with factory() as session:
        flight = get_flight(session, flight_id)
        assert flight.status == "complete" and flight.frame_count == FRAMES and flight.source_format == "video"
        assert all(frame.depth_path is None for frame in flight.frames)
        assert sum(len(frame.detections) for frame in flight.frames) > 0
        assert all(d.x is None for frame in flight.frames for d in frame.detections)
        assert export_json(session, flight=flight, include_weak=True)["findings"] == []


@pytest.fixture
def iiw(migrated_settings, monkeypatch, capsys):
    """Run `iiw ARGS...` in this process on migrated_settings; returns (exit code, stdout, stderr)."""
    monkeypatch.setenv("IIW_DATA_DIR", str(migrated_settings.data_dir))
    monkeypatch.setenv("IIW_DATABASE_URL", migrated_settings.resolved_database_url)
    get_settings.cache_clear()

    def run(*args: str) -> tuple[int, str, str]:
        capsys.readouterr()
        code = cli.main(list(args))
        out = capsys.readouterr()
        return code, out.out, out.err

    yield run
    get_settings.cache_clear()


def _database_rows(settings) -> tuple[int, int]:
    with make_engine(settings.resolved_database_url).connect() as connection:
        return (
            connection.scalar(select(func.count()).select_from(Flight)),
            connection.scalar(select(func.count()).select_from(Frame)),
        )


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])


CORRUPT_CASES = {
    "truncated ROS 1 bag": ("ros1", _truncate, "cannot be read as a ROS1 bag"),
    "truncated RealSense bag": ("realsense-bag", _truncate, "cannot be read as a ROS1 bag"),
    "truncated RealSense db3": ("realsense-db3", _truncate, "cannot be read"),
    "garbage video": ("video", lambda p: p.write_bytes(b"\x00not a video" * 100), "cannot be opened as a video"),
    "bag that is not a bag": ("ros1", lambda p: p.write_text("hello"), "cannot be read as a ROS1 bag"),
}


@pytest.mark.parametrize("case", list(CORRUPT_CASES))
@pytest.mark.slow
def test_corrupt_recordings_exit_non_zero_with_one_line_and_leave_the_database(
    case, recordings, iiw, migrated_settings, tmp_path
):
    import shutil

    layout, damage, message = CORRUPT_CASES[case]
    source = recordings[layout]
    broken = tmp_path / source.name
    shutil.copy(source, broken)
    damage(broken)
    before = _database_rows(migrated_settings)
    code, out, err = iiw("ingest", str(broken))
    assert code != 0 and out == ""
    assert len(err.strip().splitlines()) == 1 and err.startswith("iiw: error: ") and message in err, err
    assert _database_rows(migrated_settings) == before
    flights_dir = migrated_settings.data_dir / "flights"
    assert not flights_dir.exists() or not any(flights_dir.iterdir())


def test_missing_topic_flag_and_unknown_format_are_one_line(recordings, iiw):
    code, _, err = iiw("ingest", str(recordings["ros1"]), "--depth-topic", "/camera/depth")
    assert code == 2 and len(err.splitlines()) == 1 and "has no topic /camera/depth (--depth-topic)" in err
    code, _, err = iiw("ingest", str(recordings["ros1"]), "--format", "realsense")
    assert code == 2 and len(err.splitlines()) == 1 and "is not a RealSense recording" in err
    code, _, err = iiw("ingest", str(recordings["ros1"]), "--pose-topic", "/camera/color/camera_info")
    assert code == 2 and len(err.splitlines()) == 1 and "is a sensor_msgs/msg/CameraInfo, not one of" in err
    code, _, err = iiw("ingest", str(recordings["realsense-bag"]), "--pose-topic", "/none")
    assert code == 2 and len(err.splitlines()) == 1 and "has no topic /none (--pose-topic)" in err


def test_second_ingest_of_the_same_file_is_reported_unless_allowed(recordings, iiw, migrated_settings):
    code, out, _ = iiw("ingest", str(recordings["ros2"]))
    assert code == 0
    first = int(out)
    code, out, err = iiw("ingest", str(recordings["ros2"]))
    assert code == 2 and out == "" and f"already ingested as flight {first}" in err and "--allow-duplicate" in err
    assert _database_rows(migrated_settings)[0] == 1
    code, out, _ = iiw("ingest", str(recordings["ros2"]), "--allow-duplicate", "--name", "again")
    assert code == 0 and int(out) != first
