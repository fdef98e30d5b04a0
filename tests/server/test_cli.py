"""The `iiw` command end to end, as a user runs it: a real process, a real database, a rendered sample flight."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from sqlalchemy import func, select

from iiw.pipelines.geometry.evaluation import score_localization, visible_defects
from iiw.pipelines.recordings import open_recording
from iiw.server.db import head_revision, make_engine, upgrade
from iiw.server.models import Flight

COMMANDS = ["serve", "demo", "sample-flight", "ingest", "findings", "detect", "db", "db upgrade", "db current"]


def run_iiw(*args: str, env_dir: Path, database_url: str | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("IIW_")}
    env["IIW_DATA_DIR"] = str(env_dir)
    if database_url:
        env["IIW_DATABASE_URL"] = database_url
    return subprocess.run(
        [sys.executable, "-m", "iiw.server.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        cwd=Path(__file__).resolve().parents[2],
    )


def flight_count(database_url: str) -> int:
    with make_engine(database_url).connect() as connection:
        return connection.scalar(select(func.count()).select_from(Flight))


@pytest.mark.slow  # a fresh interpreter per command
@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(command, tmp_path):
    result = run_iiw(*command.split(), "--help", env_dir=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "usage: iiw" in result.stdout


@pytest.mark.slow
def test_sample_flight_ingest_and_export_recover_the_ground_truth(tmp_path, sample_recording):
    """The ingested sample flight's findings lie near its ground-truth cracks (ACIS reports 130 mm mean error)."""
    data = tmp_path / "data"
    ingest = run_iiw("ingest", str(sample_recording), env_dir=data)
    assert ingest.returncode == 0, ingest.stderr
    flight_id = ingest.stdout.strip().splitlines()[-1]
    assert flight_id.isdigit()

    exported = run_iiw("findings", flight_id, "--format", "json", env_dir=data)
    assert exported.returncode == 0, exported.stderr
    document = json.loads(exported.stdout)
    assert document["flight"]["id"] == int(flight_id)
    findings = document["findings"]
    assert findings, "the sample flight has cracks in view; ingest found none"
    for finding in findings:
        assert set(finding) >= {"id", "kind", "position", "confidence", "observations", "length_mm", "status"}
        assert finding["status"] == "new" and finding["observations"] >= 1

    recording = open_recording(sample_recording)
    poses = [frame.camera_to_world(recording.camera) for frame in recording.frames()]
    cracks = [d for d in recording.ground_truth["defects"] if d["kind"] == "crack"]
    shown = visible_defects(cracks, camera=recording.camera, camera_to_world=poses)
    assert shown, "the sample flight must show cracks"
    score = score_localization(
        [f["position"] for f in findings if f["kind"] == "crack"], [d["position"] for d in shown], gate_m=0.15
    )
    assert score.recall >= 0.6, score
    assert score.mean_error_m <= 0.1, score

    by_name = run_iiw("findings", "sample-line-s0", "--format", "csv", env_dir=data)
    assert by_name.returncode == 0, by_name.stderr
    rows = by_name.stdout.strip().splitlines()
    assert (
        rows[0]
        == "id,kind,x,y,z,confidence,observations,length_mm,length_sigma_mm,status,sigma_x_mm,sigma_y_mm,sigma_z_mm,"
        "width_max_mm,width_mean_mm,detector_confidence,weak_evidence,frames_in_view,frames_detected"
    )
    assert len(rows) == len(findings) + 1


def _corrupt_png(recording: Path) -> None:
    first = sorted((recording / "colour").iterdir())[3]
    first.write_bytes(first.read_bytes()[:200])


def _bad_pose_line(recording: Path) -> None:
    poses = recording / "poses.txt"
    lines = poses.read_text().splitlines()
    lines[2] = "0.2 1.0 two 3.0 0 0 0 1"
    poses.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    "damage, expected",
    [
        (None, "does not exist"),
        ("empty", "is empty"),
        (_corrupt_png, "000003"),
        (_bad_pose_line, "poses.txt"),
    ],
    ids=["missing-path", "empty-folder", "corrupt-png", "bad-pose-line"],
)
@pytest.mark.slow
def test_bad_recordings_fail_with_one_line_and_leave_no_flight(tmp_path, sample_recording, damage, expected):
    url = f"sqlite:///{tmp_path / 'iiw.sqlite3'}"
    upgrade(url)
    target = tmp_path / "recording"
    if damage == "empty":
        target.mkdir()
    elif damage is not None:
        shutil.copytree(sample_recording, target)
        damage(target)
    result = run_iiw("ingest", str(target), env_dir=tmp_path / "data", database_url=url)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("iiw: error:") and expected in lines[0], lines[0]
    assert "Traceback" not in result.stderr
    assert flight_count(url) == 0
    flights_dir = tmp_path / "data" / "flights"
    assert not flights_dir.exists() or not any(flights_dir.iterdir())


def test_wrong_parameter_is_named(tmp_path, sample_recording):
    result = run_iiw("ingest", str(sample_recording), "--params", '{"min_length_px": -5}', env_dir=tmp_path)
    assert result.returncode != 0
    assert "min_length_px" in result.stderr and "Traceback" not in result.stderr


def test_findings_of_unknown_flight(tmp_path):
    result = run_iiw("findings", "no-such-flight", env_dir=tmp_path)
    assert result.returncode != 0
    assert result.stderr.strip() == "iiw: error: no flight with id or name 'no-such-flight'"


def test_detect_prints_boxes_and_writes_masks(tmp_path):
    """A dark zig-zag crack drawn on a grey image is found: box around it and mask pixels on it."""
    image = np.full((240, 320, 3), 170, np.uint8)
    crack = np.array([(60, 100), (90, 112), (115, 108), (140, 125), (165, 122)], np.int32)
    cv2.polylines(image, [crack], False, (60, 60, 60), 2)
    path = tmp_path / "panel.png"
    cv2.imwrite(str(path), image)
    result = run_iiw(
        "detect", str(path), "--detector", "baseline", "--masks", str(tmp_path / "masks"), env_dir=tmp_path / "data"
    )
    assert result.returncode == 0, result.stderr
    (entry,) = json.loads(result.stdout)["results"]
    assert (entry["width"], entry["height"]) == (320, 240)
    assert len(entry["detections"]) == 1
    x0, y0, x1, y1 = entry["detections"][0]["bbox"]
    assert x0 <= 62 and y0 <= 102 and x1 >= 163 and y1 >= 124
    mask = cv2.imread(str(tmp_path / "masks" / "panel.png"), cv2.IMREAD_GRAYSCALE)
    assert mask.shape == (240, 320) and set(np.unique(mask)) <= {0, 255}
    assert mask[108:118, 100:106].any()  # on the segment from (90, 112) to (115, 108)
    assert mask[20, 20] == 0


def test_detect_corrupt_image(tmp_path):
    path = tmp_path / "broken.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n not really")
    result = run_iiw("detect", str(path), env_dir=tmp_path)
    assert result.returncode != 0
    assert "broken.png" in result.stderr and len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_serve_refuses_a_database_behind_head(tmp_path):
    url = f"sqlite:///{tmp_path / 'external.sqlite3'}"
    make_engine(url).connect().close()
    result = run_iiw("serve", "--port", "1", env_dir=tmp_path, database_url=url)
    assert result.returncode != 0
    assert "iiw db upgrade" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    upgraded = run_iiw("db", "upgrade", env_dir=tmp_path, database_url=url)
    assert upgraded.returncode == 0, upgraded.stderr
    assert head_revision() in run_iiw("db", "current", env_dir=tmp_path, database_url=url).stdout


def test_a_malformed_flag_is_one_line_naming_it(tmp_path):
    result = run_iiw("ingest", str(tmp_path), "--intrinsics", "600,600,424", env_dir=tmp_path)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "iiw ingest: error: argument --intrinsics: expected four numbers fx,fy,cx,cy, got '600,600,424' "
        "(see iiw ingest --help)"
    ]
