"""The synthetic sample flight and the recording writers, checked against hand-computed geometry."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from iiw.pipelines.errors import ParameterError, RecordingError
from iiw.pipelines.frames import Frame
from iiw.pipelines.geometry.poses import quaternion_to_matrix
from iiw.pipelines.recordings.writers import write_native, write_tum
from iiw.pipelines.sample import ACIS_CAMERA_TO_BODY, SAMPLE_CAMERA, generate_flight

ACIS_RIG = np.array([[0, 0, 1, 0.13], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=float)


@pytest.fixture(scope="module")
def line_flight():
    return generate_flight(trajectory="line", seed=3, frames=10)


@pytest.fixture(scope="module")
def line_frames(line_flight):
    return list(line_flight.frames())


def _panel_x(flight) -> float:
    """The panel plane, from the ground truth: every rivet sits on it."""
    xs = np.array([r["position"][0] for r in flight.ground_truth["rivets"]])
    assert np.ptp(xs) == 0.0
    return float(xs[0])


def _project(point_world, frame, camera):
    """Pixel (u, v) and camera depth of a world point, through pose, rig and intrinsics."""
    camera_to_world = frame.body_to_world @ ACIS_RIG
    in_camera = camera_to_world[:3, :3].T @ (np.asarray(point_world) - camera_to_world[:3, 3])
    u = camera.fx * in_camera[0] / in_camera[2] + camera.cx
    v = camera.fy * in_camera[1] / in_camera[2] + camera.cy
    return u, v, in_camera[2]


def _plane_depth(frame, camera, panel_x):
    """(H, W) depth of the plane x = panel_x along each pixel's ray."""
    camera_to_world = frame.body_to_world @ ACIS_RIG
    u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones(u.shape)], axis=-1)
    world_x_per_metre = rays @ camera_to_world[0, :3]
    return (panel_x - camera_to_world[0, 3]) / world_x_per_metre


def test_flight_describes_the_sample_camera_and_rig(line_flight, line_frames):
    assert line_flight.name == "sample-line-s3"
    assert line_flight.structure == {"kind": "aircraft", "identifier": "N-SAMPLE"}
    camera = line_flight.camera
    assert camera is SAMPLE_CAMERA
    assert (camera.width, camera.height, camera.cx, camera.cy, camera.depth_scale) == (848, 480, 424, 240, 1000)
    assert camera.fx == camera.fy == 600
    np.testing.assert_array_equal(camera.camera_to_body, ACIS_RIG)
    np.testing.assert_array_equal(ACIS_CAMERA_TO_BODY, ACIS_RIG)
    assert line_flight.frame_count == len(line_frames) == 10
    assert [f.index for f in line_frames] == list(range(10))
    np.testing.assert_allclose([f.timestamp for f in line_frames], np.arange(10) * 0.1)
    for frame in line_frames:
        assert frame.colour.shape == (480, 848, 3) and frame.colour.dtype == np.uint8
        assert frame.depth.shape == (480, 848) and frame.depth.dtype == np.float32
        standoff = _panel_x(line_flight) - frame.camera_to_world(camera)[0, 3]
        assert 0.9 <= standoff <= 1.1


def test_same_arguments_give_byte_identical_frames(line_flight, line_frames):
    again = generate_flight(trajectory="line", seed=3, frames=10)
    assert again.ground_truth == line_flight.ground_truth
    for first, second, third in zip(line_frames, again.frames(), line_flight.frames(), strict=False):
        for other in (second, third):
            assert first.colour.tobytes() == other.colour.tobytes()
            assert first.depth.tobytes() == other.depth.tobytes()
            assert first.body_to_world.tobytes() == other.body_to_world.tobytes()
    other_seed = generate_flight(trajectory="line", seed=4, frames=10)
    assert other_seed.ground_truth != line_flight.ground_truth


def test_ground_truth_lists_cracks_scratches_and_chips(line_flight):
    truth = line_flight.ground_truth
    assert truth["world_frame"] == "panel"
    defects = truth["defects"]
    cracks = [d for d in defects if d["kind"] == "crack"]
    assert 8 <= len(cracks) <= 14
    assert any(d["from_rivet"] for d in cracks) and not all(d["from_rivet"] for d in cracks)
    assert {d["kind"] for d in defects} == {"crack", "scratch", "paint-chip"}
    assert [d["id"] for d in defects] == list(range(1, len(defects) + 1))
    for defect in defects:
        polyline = np.array(defect["polyline"])
        steps = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
        assert defect["length_mm"] == pytest.approx(steps.sum() * 1000, abs=0.01)
        ends = np.concatenate([[0.0], np.cumsum(steps)])
        halfway = [np.interp(ends[-1] / 2, ends, polyline[:, axis]) for axis in range(3)]
        np.testing.assert_allclose(defect["position"], halfway, atol=2e-6)
    for crack in cracks:
        assert 15 <= crack["length_mm"] <= (60 if crack["from_rivet"] else 120) + 0.01
        assert 1.0 <= crack["width_mm"] <= 2.5
    rivet_cracks = [d for d in cracks if d["from_rivet"]]
    rivets = np.array([r["position"] for r in truth["rivets"]])
    for crack in rivet_cracks:
        start = np.array(crack["polyline"][0])
        assert np.linalg.norm(rivets - start, axis=1).min() < 0.004


def test_crack_midpoints_project_onto_dark_pixels_at_the_plane_depth(line_flight, line_frames):
    camera = line_flight.camera
    checked = 0
    for frame in line_frames:
        grey = cv2.cvtColor(frame.colour, cv2.COLOR_RGB2GRAY).astype(float)
        for defect in line_flight.ground_truth["defects"]:
            u, v, depth = _project(defect["position"], frame, camera)
            if not (20 <= u < camera.width - 20 and 20 <= v < camera.height - 20):
                continue
            col, row = int(round(u)), int(round(v))
            around = np.median(grey[row - 20 : row + 21, col - 20 : col + 21])
            at = grey[row - 1 : row + 2, col - 1 : col + 2]
            if defect["kind"] == "crack":
                assert at.min() < around - 40, f"crack {defect['id']} not dark in frame {frame.index}"
                sensed = frame.depth[row - 3 : row + 4, col - 3 : col + 4]
                assert abs(np.median(sensed[sensed > 0]) - depth) < 0.004
                checked += 1
            elif defect["kind"] == "scratch":
                assert at.max() > around + 10, f"scratch {defect['id']} not light in frame {frame.index}"
    assert checked >= 40


def test_depth_noise_is_005_z_squared_and_quantised_to_millimetres(line_flight, line_frames):
    panel_x = _panel_x(line_flight)
    for frame in line_frames[::3]:
        truth = _plane_depth(frame, line_flight.camera, panel_x)
        valid = frame.depth > 0
        residual = frame.depth[valid] - truth[valid]
        expected_std = 0.005 * np.sqrt(np.mean(truth[valid] ** 4))
        assert 0.004 < expected_std < 0.007
        assert np.std(residual) == pytest.approx(expected_std, rel=0.05)
        assert abs(np.mean(residual)) < 0.0003
        millimetres = frame.depth.astype(np.float64) * 1000
        assert np.abs(millimetres - np.rint(millimetres)).max() < 1e-3


def test_depth_has_blob_holes_and_about_one_percent_dropout(line_frames):
    for frame in line_frames:
        holes = (frame.depth == 0).astype(np.uint8)
        assert 0.01 < holes.mean() < 0.08
        count, _, stats, _ = cv2.connectedComponentsWithStats(holes, connectivity=4)
        areas = stats[1:, cv2.CC_STAT_AREA]
        assert areas.max() >= 100
        scattered = areas[areas < 10].sum() / holes.size
        assert 0.007 < scattered < 0.012


def test_line_moves_along_y_and_zigzag_sweeps_three_heights():
    line = generate_flight(trajectory="line", seed=0)
    assert line.frame_count == 40
    positions = np.array([pose[:3, 3] for pose in line.body_poses])
    steps = np.diff(positions[:, 1])
    assert np.all((steps > -0.045) & (steps < -0.02)) and 0.028 < -steps.mean() < 0.035
    assert np.ptp(positions[:, 2]) < 0.02
    np.testing.assert_allclose(positions[:, 0], -0.13, atol=0.09)

    zigzag = generate_flight(trajectory="zigzag", seed=0, frames=60)
    assert zigzag.name == "sample-zigzag-s0"
    heights = np.array([pose[2, 3] for pose in zigzag.body_poses])
    levels = np.unique(np.round(heights, 1))
    assert len(levels) >= 3
    y = np.array([pose[1, 3] for pose in zigzag.body_poses])
    turns = np.sum(np.diff(np.sign(np.diff(y[np.abs(np.diff(y, append=y[-1])) > 0.01]))) != 0)
    assert turns >= 2


@pytest.mark.parametrize("trajectory", ["line", "zigzag"])
def test_every_view_stays_on_the_panel(trajectory):
    flight = generate_flight(trajectory=trajectory, seed=1)
    camera, panel_x = flight.camera, _panel_x(flight)
    rivets = np.array([r["position"] for r in flight.ground_truth["rivets"]])
    for pose in flight.body_poses:
        camera_to_world = pose @ ACIS_RIG
        for u, v in [(0, 0), (camera.width - 1, 0), (0, camera.height - 1), (camera.width - 1, camera.height - 1)]:
            ray = camera_to_world[:3, :3] @ [(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0]
            hit = camera_to_world[:3, 3] + ray * (panel_x - camera_to_world[0, 3]) / ray[0]
            # The rivets stand at least two pitches in from the panel edges.
            assert rivets[:, 1].min() - 0.05 < hit[1] < rivets[:, 1].max() + 0.05
            assert rivets[:, 2].min() - 0.05 < hit[2] < rivets[:, 2].max() + 0.05


@pytest.mark.parametrize("arguments", [{"trajectory": "circle"}, {"frames": 0}, {"seed": -1}, {"seed": 1.5}])
def test_bad_arguments_raise_parameter_error(arguments):
    with pytest.raises(ParameterError):
        generate_flight(**arguments)


def _read_png(path):
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert image is not None, f"{path} is not a PNG"
    return image


def test_native_writer_writes_the_documented_layout(tmp_path, line_flight, line_frames):
    frames = line_frames[:3]
    called = []
    out = write_native(
        tmp_path / "flight",
        name=line_flight.name,
        structure=line_flight.structure,
        camera=line_flight.camera,
        frames=iter(frames),
        ground_truth=line_flight.ground_truth,
        progress=called.append,
    )
    assert out == tmp_path / "flight"
    assert called == [1, 2, 3]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flight"]
    expected = ["colour", "depth", "ground_truth.json", "manifest.json", "poses.txt"]
    assert sorted(p.name for p in out.iterdir()) == expected
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["format"] == "iiw-flight" and manifest["version"] == 1
    assert manifest["name"] == "sample-line-s3"
    assert manifest["structure"] == {"kind": "aircraft", "identifier": "N-SAMPLE"}
    assert manifest["camera"] == {
        "fx": 600.0,
        "fy": 600.0,
        "cx": 424.0,
        "cy": 240.0,
        "width": 848,
        "height": 480,
        "depth_scale": 1000.0,
        "camera_to_body": ACIS_RIG.tolist(),
        "right": None,
    }
    assert manifest["frames"] == [
        {"timestamp": t, "colour": f"colour/00000{i}.png", "depth": f"depth/00000{i}.png"}
        for i, t in enumerate([0.0, 0.1, 0.2])
    ]
    assert json.loads((out / "ground_truth.json").read_text()) == line_flight.ground_truth
    pose_lines = (out / "poses.txt").read_text().splitlines()
    assert len(pose_lines) == 3
    for frame, entry, line in zip(frames, manifest["frames"], pose_lines, strict=False):
        colour = _read_png(out / entry["colour"])
        np.testing.assert_array_equal(colour[:, :, ::-1], frame.colour)
        raw = _read_png(out / entry["depth"])
        assert raw.dtype == np.uint16
        np.testing.assert_allclose(raw / 1000.0, frame.depth, atol=0.0005)
        values = [float(v) for v in line.split()]
        assert values[0] == pytest.approx(frame.timestamp)
        np.testing.assert_allclose(values[1:4], frame.body_to_world[:3, 3], atol=1e-8)
        np.testing.assert_allclose(quaternion_to_matrix(np.array(values[4:])), frame.body_to_world[:3, :3], atol=1e-8)


def test_native_recording_reads_back_through_the_reader(tmp_path, line_flight, line_frames):
    from iiw.pipelines.recordings import open_recording

    out = write_native(
        tmp_path / "flight",
        name=line_flight.name,
        structure=line_flight.structure,
        camera=line_flight.camera,
        frames=line_frames[:2],
        ground_truth=line_flight.ground_truth,
    )
    recording = open_recording(out)
    assert recording.format == "native" and recording.name == line_flight.name
    np.testing.assert_array_equal(recording.camera.camera_to_body, ACIS_RIG)
    for written, read in zip(line_frames[:2], recording.frames(), strict=False):
        np.testing.assert_array_equal(read.colour, written.colour)
        np.testing.assert_allclose(read.depth, written.depth, atol=0.0005)
        np.testing.assert_allclose(read.body_to_world, written.body_to_world, atol=1e-8)


def test_tum_writer_writes_camera_poses_and_depth_at_5000_per_metre(tmp_path, line_flight, line_frames):
    frames = line_frames[:3]
    called = []
    out = write_tum(
        tmp_path / "tum",
        camera=line_flight.camera,
        frames=frames,
        ground_truth=line_flight.ground_truth,
        progress=called.append,
    )
    assert called == [1, 2, 3]
    stamps = ["1700000000.000000", "1700000000.100000", "1700000000.200000"]
    assert sorted(p.name for p in (out / "rgb").iterdir()) == [f"{s}.png" for s in stamps]
    assert sorted(p.name for p in (out / "depth").iterdir()) == [f"{s}.png" for s in stamps]

    def data_lines(name):
        return [line.split() for line in (out / name).read_text().splitlines() if not line.startswith("#")]

    assert data_lines("rgb.txt") == [[s, f"rgb/{s}.png"] for s in stamps]
    assert data_lines("depth.txt") == [[s, f"depth/{s}.png"] for s in stamps]
    intrinsics = json.loads((out / "intrinsics.json").read_text())
    assert intrinsics == {
        "fx": 600.0,
        "fy": 600.0,
        "cx": 424.0,
        "cy": 240.0,
        "width": 848,
        "height": 480,
        "depth_scale": 5000.0,
    }
    assert json.loads((out / "ground_truth.json").read_text()) == line_flight.ground_truth
    for frame, stamp, pose_fields in zip(frames, stamps, data_lines("groundtruth.txt"), strict=False):
        np.testing.assert_array_equal(_read_png(out / "rgb" / f"{stamp}.png")[:, :, ::-1], frame.colour)
        raw = _read_png(out / "depth" / f"{stamp}.png")
        assert raw.dtype == np.uint16
        np.testing.assert_allclose(raw / 5000.0, frame.depth, atol=0.001)
        values = [float(v) for v in pose_fields]
        assert values[0] == pytest.approx(1_700_000_000.0 + frame.timestamp, abs=1e-6)
        camera_to_world = frame.body_to_world @ ACIS_RIG
        np.testing.assert_allclose(values[1:4], camera_to_world[:3, 3], atol=1e-8)
        np.testing.assert_allclose(quaternion_to_matrix(np.array(values[4:])), camera_to_world[:3, :3], atol=1e-8)


@pytest.mark.parametrize("writer", ["native", "tum"])
def test_writers_refuse_a_folder_that_is_not_empty(tmp_path, line_flight, line_frames, writer):
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(RecordingError, match="not empty"):
        _write(writer, out, line_flight, line_frames[:1])
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]

    empty = tmp_path / "empty"
    empty.mkdir()
    _write(writer, empty, line_flight, line_frames[:1])
    assert len(list(empty.iterdir())) > 3


@pytest.mark.parametrize("writer", ["native", "tum"])
def test_a_failed_write_leaves_nothing_behind(tmp_path, line_flight, line_frames, writer):
    good = line_frames[0]
    bad = Frame(index=1, timestamp=0.1, colour=good.colour[:100], depth=good.depth, body_to_world=good.body_to_world)
    with pytest.raises(RecordingError, match="colour must be uint8 of shape"):
        _write(writer, tmp_path / "out", line_flight, [good, bad])
    assert list(tmp_path.iterdir()) == []


def _write(writer, out, flight, frames):
    if writer == "native":
        return write_native(
            out,
            name=flight.name,
            structure=flight.structure,
            camera=flight.camera,
            frames=frames,
            ground_truth=flight.ground_truth,
        )
    return write_tum(out, camera=flight.camera, frames=frames, ground_truth=flight.ground_truth)
