"""Recording readers: native flights and TUM RGB-D (standard and key-frame layouts), on folders written
here by hand, and on the real TUM subsets in ../shared/data when present."""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.geometry.poses import quaternion_to_matrix, rotation_about
from iiw.pipelines.recordings import open_recording

SHARED_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
FR1_DESK = SHARED_DATA / "tum_rgbd_fr1_desk_subset"
FR3_CABINET = SHARED_DATA / "tum_rgbd_fr3_cabinet_keyframes"

WIDTH, HEIGHT = 8, 6
# A quarter turn about z: x -> y, y -> -x (quaternion x y z w = 0 0 sin45 cos45).
QUARTER_TURN_Z = "0 0 0.7071067811865476 0.7071067811865476"
QUARTER_TURN_Z_MATRIX = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def colour_image(seed: int) -> np.ndarray:
    """(HEIGHT, WIDTH, 3) uint8 RGB with a pure red top-left pixel so channel order is checkable."""
    image = np.random.default_rng(seed).integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    image[0, 0] = (255, 0, 0)
    return image


def red_and_blue() -> np.ndarray:
    """(HEIGHT, WIDTH, 3) uint8 RGB, red left half and blue right half: flat enough to survive JPEG."""
    image = np.zeros((HEIGHT, WIDTH, 3), dtype=np.uint8)
    image[:, : WIDTH // 2, 0] = 255
    image[:, WIDTH // 2 :, 2] = 255
    return image


def depth_raw(seed: int) -> np.ndarray:
    """(HEIGHT, WIDTH) uint16 raw depth with a hole at (0, 0)."""
    raw = np.random.default_rng(seed).integers(500, 4000, (HEIGHT, WIDTH), dtype=np.uint16)
    raw[0, 0] = 0
    return raw


def write_rgb(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def write_depth(path: Path, raw: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), raw)


def manifest(frames: list[dict]) -> dict:
    return {
        "format": "iiw-flight",
        "version": 1,
        "name": "hand-made",
        "structure": {"kind": "aircraft", "identifier": "N-TEST"},
        "camera": {
            "fx": 10.0,
            "fy": 11.0,
            "cx": 4.0,
            "cy": 3.0,
            "width": WIDTH,
            "height": HEIGHT,
            "depth_scale": 1000.0,
            "camera_to_body": [[1, 0, 0, 0.5], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            "right": None,
        },
        "frames": frames,
    }


@pytest.fixture
def native(tmp_path: Path) -> Path:
    """Two frames at t = 0 and 0.09 s; poses at 0.0 (identity) and 0.1 s (quarter turn, at (1, 2, 3))."""
    folder = tmp_path / "flight"
    frames = []
    for index, timestamp in enumerate([0.0, 0.09]):
        write_rgb(folder / f"colour/{index:06d}.png", colour_image(index))
        write_depth(folder / f"depth/{index:06d}.png", depth_raw(index))
        frames.append({"timestamp": timestamp, "colour": f"colour/{index:06d}.png", "depth": f"depth/{index:06d}.png"})
    (folder / "manifest.json").write_text(json.dumps(manifest(frames)))
    (folder / "poses.txt").write_text(
        f"# timestamp tx ty tz qx qy qz qw\n0.0 0 0 0 0 0 0 1\n0.1 1 2 3 {QUARTER_TURN_Z}\n"
    )
    return folder


@pytest.fixture
def tum(tmp_path: Path) -> Path:
    """Standard TUM layout: rgb.txt lists 4 frames of which 2 exist; depth within 0.02 s of each."""
    folder = tmp_path / "tum_scene"
    rgb_lines, depth_lines = ["# color images", "# timestamp filename"], ["# depth maps"]
    for index, timestamp in enumerate([10.0, 10.03, 10.06, 10.09]):
        rgb_lines.append(f"{timestamp:.6f} rgb/{timestamp:.6f}.png")
        depth_time = timestamp + 0.012
        depth_lines.append(f"{depth_time:.6f} depth/{depth_time:.6f}.png")
        if index in (1, 2):
            write_rgb(folder / f"rgb/{timestamp:.6f}.png", colour_image(index))
            write_depth(folder / f"depth/{depth_time:.6f}.png", depth_raw(index))
    (folder / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (folder / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    (folder / "groundtruth.txt").write_text(
        f"# timestamp tx ty tz qx qy qz qw\n10.00 0 0 0 0 0 0 1\n10.04 1 2 3 {QUARTER_TURN_Z}\n10.07 4 5 6 0 0 0 1\n"
    )
    (folder / "intrinsics.json").write_text(json.dumps({"fx": 20.0, "fy": 21.0, "cx": 3.5, "cy": 2.5}))
    return folder


@pytest.fixture
def keyframes(tmp_path: Path) -> Path:
    """Key-frame layout: frames 0 and 2 present, pose lines for 0, 2 and 4."""
    folder = tmp_path / "keys"
    for index in (0, 2):
        write_rgb(folder / f"rgb/{index:04d}_rgb_raw.jpg", red_and_blue())
        write_depth(folder / f"depth/{index:04d}_depth_raw.png", depth_raw(index))
    (folder / "groundtruth_keyframes.txt").write_text(
        "# keyframe_index timestamp tx ty tz qx qy qz qw\n"
        f"0 100.0 0 0 0 0 0 0 1\n2 101.5 1 2 3 {QUARTER_TURN_Z}\n4 103.0 0 0 0 0 0 0 1\n"
    )
    intrinsics = {"fx": 20.0, "fy": 21.0, "cx": 3.5, "cy": 2.5, "width": WIDTH, "height": HEIGHT}
    (folder / "intrinsics.json").write_text(json.dumps(intrinsics))
    return folder


def raises_naming(text: str):
    return pytest.raises(RecordingError, match=text)


# --- native ---------------------------------------------------------------------------------------


def test_native_reads_manifest_frames_and_interpolated_pose(native: Path):
    recording = open_recording(native)
    assert (recording.format, recording.name, recording.frame_count, recording.skipped) == ("native", "hand-made", 2, 0)
    assert recording.structure == {"kind": "aircraft", "identifier": "N-TEST"}
    assert recording.ground_truth is None
    camera = recording.camera
    assert (camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height) == (10, 11, 4, 3, WIDTH, HEIGHT)
    assert camera.camera_to_body[0, 3] == 0.5
    frames = list(recording.frames())
    assert [f.index for f in frames] == [0, 1]
    for index, frame in enumerate(frames):
        np.testing.assert_array_equal(frame.colour, colour_image(index))
        assert tuple(frame.colour[0, 0]) == (255, 0, 0)
        assert frame.depth.dtype == np.float32
        np.testing.assert_allclose(frame.depth, depth_raw(index) / 1000.0, rtol=1e-6)
        assert frame.depth[0, 0] == 0
    np.testing.assert_array_equal(frames[0].body_to_world, np.eye(4))
    # t = 0.09 is 0.9 of the way from the identity at 0.0 s to the quarter turn at (1, 2, 3) at 0.1 s:
    # SLERP turns 0.9 * 90 = 81 degrees about z, the position moves linearly.
    np.testing.assert_allclose(frames[1].body_to_world[:3, :3], rotation_about("z", 81.0), atol=1e-9)
    np.testing.assert_allclose(frames[1].body_to_world[:3, 3], [0.9, 1.8, 2.7], atol=1e-9)


def test_native_ground_truth_and_intrinsics_override(native: Path):
    truth = {"world_frame": "panel", "defects": [{"id": 1, "kind": "crack", "position": [0.1, 0.2, 0.0]}]}
    (native / "ground_truth.json").write_text(json.dumps(truth))
    recording = open_recording(native, format="native", intrinsics=(50.0, 51.0, 3.0, 2.0))
    assert recording.ground_truth == truth
    assert (recording.camera.fx, recording.camera.fy, recording.camera.cx, recording.camera.cy) == (50, 51, 3, 2)


def test_native_bad_ground_truth(native: Path):
    (native / "ground_truth.json").write_text(
        json.dumps({"defects": [{"id": 1, "kind": "dent", "position": [0, 0, 0]}]})
    )
    with raises_naming(r"ground_truth\.json: defect 0 has kind 'dent'"):
        open_recording(native)
    (native / "ground_truth.json").write_text(json.dumps({"defects": [{"id": 1, "kind": "crack", "position": [0, 0]}]}))
    with raises_naming(r"ground_truth\.json: defect 0 'position' must be \[x, y, z\]"):
        open_recording(native)


def test_native_frame_without_depth_has_none(native: Path):
    data = json.loads((native / "manifest.json").read_text())
    del data["frames"][1]["depth"]
    (native / "manifest.json").write_text(json.dumps(data))
    depths = [frame.depth for frame in open_recording(native).frames()]
    assert depths[0] is not None and depths[1] is None


def edit_manifest(folder: Path, edit) -> None:
    data = json.loads((folder / "manifest.json").read_text())
    edit(data)
    (folder / "manifest.json").write_text(json.dumps(data))


def test_native_missing_keys_are_named(native: Path):
    edit_manifest(native, lambda m: (m.pop("structure"), m["camera"].pop("fy")))
    with raises_naming(r"manifest\.json: manifest is missing 'structure'"):
        open_recording(native)
    edit_manifest(native, lambda m: m.update(structure={"kind": "aircraft", "identifier": "N"}))
    with raises_naming(r"manifest\.json: 'camera' is missing 'fy'"):
        open_recording(native)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m["camera"].update(fx="600"), r"camera 'fx' must be a positive number, not '600'"),
        (lambda m: m["camera"].update(width=8.5), r"camera 'width' must be a positive whole number"),
        (
            lambda m: m["camera"].update(camera_to_body=[[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]),
            "rigid transform",
        ),
        (lambda m: m.update(format="something-else"), "'format' must be 'iiw-flight'"),
        (lambda m: m.update(frames=[]), "'frames' must be a non-empty list"),
        (lambda m: m["frames"][0].update(timestamp="zero"), "frame 0 'timestamp' must be a number"),
        (lambda m: m["frames"][1].pop("colour"), "frame 1 is missing 'colour'"),
    ],
)
def test_native_bad_manifest_values(native: Path, edit, message: str):
    edit_manifest(native, edit)
    with raises_naming(r"manifest\.json: .*" + message):
        open_recording(native)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        # Finite numbers, so only bounds tell them from a camera: projecting through them overflows.
        (
            lambda m: m["camera"].update(fx=1e300),
            r"camera fx must be a focal length in \(0, 1e\+06\] pixels, not 1e\+300",
        ),
        (lambda m: m["camera"].update(cy=-5e6), r"camera cy must be within 1e\+06 pixels, not -5000000\.0"),
        (
            lambda m: m["camera"].update(depth_scale=1e-9),
            r"camera depth_scale must be 0\.001-1e\+06 raw units per metre",
        ),
        (
            lambda m: m["camera"].update(distortion=[0.0, 1e9, 0.0, 0.0]),
            r"camera distortion coefficients must be finite",
        ),
        (
            lambda m: m["camera"].update(camera_to_body=[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1e6], [0, 0, 0, 1]]),
            r"camera camera_to_body's translation \[0\.0, 0\.0, 1000000\.0\] is more than 100 m along an axis",
        ),
    ],
)
def test_native_camera_past_any_real_one_is_named(native: Path, edit, message: str):
    edit_manifest(native, edit)
    with raises_naming(re.escape(str(native)) + ": " + message):
        open_recording(native)


def test_native_invalid_json(native: Path):
    (native / "manifest.json").write_text('{"format": "iiw-flight",')
    with raises_naming(r"manifest\.json: is not valid JSON"):
        open_recording(native)


def test_native_listed_file_absent(native: Path):
    (native / "depth/000001.png").unlink()
    with raises_naming(r"depth/000001\.png: is listed as frame 1 'depth' in manifest\.json but does not exist"):
        open_recording(native)


@pytest.mark.parametrize(
    ("poses", "message"),
    [
        ("0.0 0 0 0 0 0 0 1\n0.1 1 2 3 0 0 0\n", r"line 2: expected 8 fields"),
        ("# header\n0.0 0 0 0 0 0 0 1\n0.1 1 two 3 0 0 0 1\n", r"line 3: ty 'two' is not a number"),
        ("0.0 0 0 0 0 0 0 1\n0.1 1 2 3 0 0 0 0\n", r"line 2: quaternion qx qy qz qw is zero"),
        ("0.0 0 nan 0 0 0 0 1\n", r"line 1: ty is nan, not a finite number"),
        (
            "0.0 0 0 0 0 0 0 1\n0.1 1e300 2 3 0 0 0 1\n",
            r"line 2: position tx ty tz \[1e\+300, 2\.0, 3\.0\] is not a place",
        ),
        ("# nothing\n", "has no pose lines"),
    ],
)
def test_native_bad_pose_lines(native: Path, poses: str, message: str):
    (native / "poses.txt").write_text(poses)
    with raises_naming(r"poses\.txt: " + message):
        open_recording(native)


def test_native_frame_without_pose_in_tolerance(native: Path):
    (native / "poses.txt").write_text("0.0 0 0 0 0 0 0 1\n0.2 0 0 0 0 0 0 1\n")
    with raises_naming(r"poses\.txt: has no pose within 0.05 s of frame 1 \(t = 0.09\)"):
        open_recording(native)


def test_native_missing_pose_file(native: Path):
    (native / "poses.txt").unlink()
    with raises_naming(r"poses\.txt: is missing"):
        open_recording(native)


def test_corrupt_colour_png_fails_on_decode_naming_the_file(native: Path):
    (native / "colour/000001.png").write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    recording = open_recording(native)  # validation does not decode images
    frames = recording.frames()
    next(frames)
    with raises_naming(r"colour/000001\.png: is not a decodable PNG or JPEG"):
        next(frames)


def test_truncated_depth_png(native: Path):
    path = native / "depth/000000.png"
    path.write_bytes(path.read_bytes()[:-20])
    with raises_naming(r"depth/000000\.png: is not a decodable PNG or JPEG image \(corrupt or truncated\)"):
        next(open_recording(native).frames())


def test_eight_bit_depth(native: Path):
    write_depth(native / "depth/000000.png", (depth_raw(0) // 16).astype(np.uint8))
    with raises_naming(r"depth/000000\.png: is a 8-bit image; depth frames must be 16-bit"):
        next(open_recording(native).frames())


def test_colour_of_wrong_size(native: Path):
    write_rgb(native / "colour/000000.png", np.zeros((HEIGHT + 1, WIDTH, 3), dtype=np.uint8))
    with raises_naming(r"colour/000000\.png: is 8x7 pixels, but the camera is 8x6"):
        next(open_recording(native).frames())


def test_empty_colour_file(native: Path):
    (native / "colour/000000.png").write_bytes(b"")
    with raises_naming(r"colour/000000\.png: is empty"):
        next(open_recording(native).frames())


# --- folders and format detection -------------------------------------------------------------------


def test_path_problems(tmp_path: Path):
    with raises_naming("nowhere: does not exist"):
        open_recording(tmp_path / "nowhere")
    (tmp_path / "file.txt").write_text("x")
    with raises_naming(r"file\.txt: is not a folder"):
        open_recording(tmp_path / "file.txt")
    (tmp_path / "empty").mkdir()
    with raises_naming("empty: is empty"):
        open_recording(tmp_path / "empty")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    with raises_naming("other: is not a recognisable recording: expected manifest.json"):
        open_recording(tmp_path / "other")


def test_auto_tells_the_layouts_apart(native: Path, tum: Path, keyframes: Path):
    assert open_recording(native).format == "native"
    assert open_recording(tum).format == "tum"
    assert open_recording(keyframes).format == "tum"


def test_explicit_format_mismatch(tum: Path, native: Path):
    with raises_naming(r"manifest\.json: is missing; a native flight needs one"):
        open_recording(tum, format="native")
    with raises_naming("needs exactly one groundtruth"):
        open_recording(native, format="tum")


def test_bad_intrinsics_argument(tum: Path):
    with raises_naming("intrinsics fx and fy must be positive"):
        open_recording(tum, intrinsics=(0.0, 1.0, 2.0, 3.0))
    with raises_naming("intrinsics must be four numbers"):
        open_recording(tum, intrinsics=(1.0, 2.0, 3.0))


# --- TUM standard layout ----------------------------------------------------------------------------


def test_tum_skips_absent_frames_and_pairs_depth_and_pose(tum: Path):
    recording = open_recording(tum)
    assert (recording.frame_count, recording.skipped) == (2, 2)
    assert recording.name == "tum_scene"
    assert recording.structure == {"kind": "scene", "identifier": "tum_scene"}
    camera = recording.camera
    assert (camera.fx, camera.fy, camera.cx, camera.cy, camera.depth_scale) == (20, 21, 3.5, 2.5, 5000)
    assert (camera.width, camera.height) == (WIDTH, HEIGHT)  # from the first colour image
    np.testing.assert_array_equal(camera.camera_to_body, np.eye(4))
    frames = list(recording.frames())
    assert [f.timestamp for f in frames] == [10.03, 10.06]
    for frame, seed in zip(frames, (1, 2), strict=False):
        np.testing.assert_array_equal(frame.colour, colour_image(seed))
        np.testing.assert_allclose(frame.depth, depth_raw(seed) / 5000.0, rtol=1e-6)
    # Interpolated: 10.03 is 3/4 of the way from the identity at the origin (10.00) to the quarter turn at
    # (1, 2, 3) (10.04); 10.06 is 2/3 of the way from there back to the identity at (4, 5, 6) (10.07).
    np.testing.assert_allclose(frames[0].body_to_world[:3, :3], rotation_about("z", 67.5), atol=1e-9)
    np.testing.assert_allclose(frames[0].body_to_world[:3, 3], [0.75, 1.5, 2.25], atol=1e-9)
    np.testing.assert_allclose(frames[1].body_to_world[:3, :3], rotation_about("z", 30.0), atol=1e-9)
    np.testing.assert_allclose(frames[1].body_to_world[:3, 3], [3, 4, 5], atol=1e-9)


def test_tum_depth_outside_tolerance_is_missing(tum: Path):
    (tum / "depth.txt").write_text("10.1 depth/10.042000.png\n10.072000 depth/10.072000.png\n")
    frames = list(open_recording(tum).frames())
    assert frames[0].depth is None  # the only depth file of frame 10.03 is listed 0.07 s away
    np.testing.assert_allclose(frames[1].depth, depth_raw(2) / 5000.0, rtol=1e-6)


def test_tum_needs_intrinsics(tum: Path):
    (tum / "intrinsics.json").unlink()
    with raises_naming(r"tum_scene: has no intrinsics\.json; pass the camera intrinsics with --intrinsics fx,fy,cx,cy"):
        open_recording(tum)
    recording = open_recording(tum, intrinsics=(30.0, 31.0, 4.0, 3.0))
    assert (recording.camera.fx, recording.camera.fy, recording.camera.cx, recording.camera.cy) == (30, 31, 4, 3)


def test_tum_bad_intrinsics_file(tum: Path):
    (tum / "intrinsics.json").write_text(json.dumps({"fx": 20.0, "fy": 21.0, "cx": 3.5}))
    with raises_naming(r"intrinsics\.json: is missing 'cy'"):
        open_recording(tum)


def test_tum_no_present_frame(tum: Path):
    for path in (tum / "rgb").iterdir():
        path.unlink()
    with raises_naming(r"rgb\.txt: lists 4 colour frames but none has both its image file and a pose"):
        open_recording(tum)


def test_tum_bad_index_and_groundtruth_lines(tum: Path):
    (tum / "rgb.txt").write_text("# x\n10.0 rgb/a.png extra\n")
    with raises_naming(r"rgb\.txt: line 2: expected 'timestamp filename', found 3 fields"):
        open_recording(tum)


def test_tum_bad_groundtruth_line(tum: Path):
    (tum / "groundtruth.txt").write_text("10.0 0 0 0 0 0 0 1\n10.04 0 0 0 0 0 x 1\n")
    with raises_naming(r"groundtruth\.txt: line 2: qz 'x' is not a number"):
        open_recording(tum)


def test_tum_frame_without_pose_is_left_out(tum: Path):
    """Frame 10.06 has no pose within 0.05 s: it is skipped, as the TUM association tools do."""
    (tum / "groundtruth.txt").write_text("10.0 0 0 0 0 0 0 1\n")
    recording = open_recording(tum)
    assert [s.timestamp for s in recording.sources] == [10.03]
    assert recording.skipped == 3


def test_tum_with_no_posed_frame(tum: Path):
    (tum / "groundtruth.txt").write_text("20.0 0 0 0 0 0 0 1\n")
    with raises_naming(r"rgb\.txt: lists 4 colour frames but none has both its image file and a pose within 0.05 s"):
        open_recording(tum)


# --- TUM key-frame layout ---------------------------------------------------------------------------


def test_keyframes_pair_by_index(keyframes: Path):
    recording = open_recording(keyframes)
    assert (recording.frame_count, recording.skipped) == (2, 1)
    frames = list(recording.frames())
    assert [f.timestamp for f in frames] == [100.0, 101.5]
    np.testing.assert_allclose(frames[1].body_to_world[:3, 3], [1, 2, 3])
    np.testing.assert_allclose(frames[1].body_to_world[:3, :3], QUARTER_TURN_Z_MATRIX, atol=1e-12)
    np.testing.assert_allclose(frames[1].depth, depth_raw(2) / 5000.0, rtol=1e-6)
    # JPEG is lossy: the colour only has to be close (and in RGB order).
    assert np.abs(frames[0].colour.astype(int) - red_and_blue()).mean() < 20


def test_keyframe_without_pose(keyframes: Path):
    (keyframes / "groundtruth_keyframes.txt").write_text("0 100.0 0 0 0 0 0 0 1\n")
    with raises_naming(r"groundtruth_keyframes\.txt: has no pose for key-frame 2 \(0002_rgb_raw\.jpg\)"):
        open_recording(keyframes)


def test_keyframe_bad_index(keyframes: Path):
    (keyframes / "groundtruth_keyframes.txt").write_text("# c\nzero 100.0 0 0 0 0 0 0 1\n")
    with raises_naming(r"groundtruth_keyframes\.txt: line 2: index 'zero' is not a whole number"):
        open_recording(keyframes)


def test_corrupt_jpeg(keyframes: Path):
    path = keyframes / "rgb/0002_rgb_raw.jpg"
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    frames = open_recording(keyframes).frames()
    next(frames)
    with raises_naming(r"0002_rgb_raw\.jpg: is not a decodable PNG or JPEG"):
        next(frames)


# --- the real TUM subsets ---------------------------------------------------------------------------


def depth_agreement(camera, depth_a, depth_b, a_to_world, b_to_world) -> float:
    """Median |predicted - measured| depth in metres when frame a's depth is moved into frame b."""
    v, u = np.nonzero(depth_a > 0)
    v, u = v[::8], u[::8]  # a sample is plenty for a median and keeps the test fast
    z = depth_a[v, u].astype(np.float64)
    in_a = np.column_stack([(u - camera.cx) * z / camera.fx, (v - camera.cy) * z / camera.fy, z])
    a_to_b = np.linalg.inv(b_to_world) @ a_to_world
    in_b = in_a @ a_to_b[:3, :3].T + a_to_b[:3, 3]
    in_front = in_b[:, 2] > 0.1
    in_b = in_b[in_front]
    ub = np.rint(in_b[:, 0] * camera.fx / in_b[:, 2] + camera.cx).astype(int)
    vb = np.rint(in_b[:, 1] * camera.fy / in_b[:, 2] + camera.cy).astype(int)
    inside = (ub >= 0) & (ub < camera.width) & (vb >= 0) & (vb < camera.height)
    measured = depth_b[vb[inside], ub[inside]]
    valid = measured > 0
    return float(np.median(np.abs(in_b[inside, 2][valid] - measured[valid])))


@pytest.mark.shared_data
@pytest.mark.skipif(not FR1_DESK.is_dir(), reason=f"{FR1_DESK} is absent")
def test_fr1_desk_subset():
    recording = open_recording(FR1_DESK)
    listed = sum(1 for line in (FR1_DESK / "rgb.txt").read_text().splitlines() if not line.startswith("#"))
    assert recording.frame_count == 9 and recording.skipped == listed - 9 == 604
    camera = recording.camera
    assert (camera.fx, camera.fy, camera.cx, camera.cy) == (517.3, 516.5, 318.6, 255.3)
    assert (camera.width, camera.height, camera.depth_scale) == (640, 480, 5000)
    frames = list(recording.frames())
    interpolated = np.loadtxt(FR1_DESK / "groundtruth_at_rgb_present.txt", comments="#")
    for frame, expected in zip(frames, interpolated, strict=False):
        assert frame.timestamp == pytest.approx(expected[0], abs=1e-6)
        # The poses are interpolated to the frame's time, as the benchmark's own interpolated trajectory is
        # (given to 4 decimals).
        np.testing.assert_allclose(frame.body_to_world[:3, 3], expected[1:4], atol=1.5e-4)
        np.testing.assert_allclose(frame.body_to_world[:3, :3], quaternion_to_matrix(expected[4:8]), atol=5e-4)
        valid = frame.depth[frame.depth > 0]
        assert 0.3 < np.median(valid) < 5.0 and valid.size > 0.5 * frame.depth.size
    first, last = frames[0], frames[8]
    with_poses = depth_agreement(camera, first.depth, last.depth, first.body_to_world, last.body_to_world)
    identity = depth_agreement(camera, first.depth, last.depth, np.eye(4), np.eye(4))
    assert with_poses < 0.02 and with_poses < 0.25 * identity


@pytest.mark.shared_data
@pytest.mark.skipif(not FR3_CABINET.is_dir(), reason=f"{FR3_CABINET} is absent")
def test_fr3_cabinet_keyframes():
    recording = open_recording(FR3_CABINET)
    colour_files = sorted((FR3_CABINET / "rgb").glob("*_rgb_raw.jpg"))
    assert recording.frame_count == len(colour_files) == 29 and recording.skipped == 0
    rows = np.loadtxt(FR3_CABINET / "groundtruth_keyframes.txt", comments="#")
    frames = list(recording.frames())
    for frame, row in zip(frames, rows, strict=False):
        assert frame.timestamp == row[1]
        np.testing.assert_allclose(frame.body_to_world[:3, 3], row[2:5])
        valid = frame.depth[frame.depth > 0]
        assert 0.3 < np.median(valid) < 5.0
    camera = recording.camera
    assert (camera.fx, camera.fy, camera.cx, camera.cy) == (535.4, 539.2, 320.1, 247.6)
    # The camera circles the cabinet, so for some pairs the scene's depth barely changes even with identity
    # poses; compare over every consecutive pair (README: 0.4-7 cm with poses, 2-30 cm without).
    pairs = list(zip(frames[:-1], frames[1:], strict=False))
    with_poses = [depth_agreement(camera, a.depth, b.depth, a.body_to_world, b.body_to_world) for a, b in pairs]
    identity = [depth_agreement(camera, a.depth, b.depth, np.eye(4), np.eye(4)) for a, b in pairs]
    assert max(with_poses) < 0.07
    assert np.median(with_poses) < 0.5 * np.median(identity)


def test_a_ros_pose_off_the_planet_is_a_message_error():
    from types import SimpleNamespace

    from iiw.pipelines.recordings.ros_messages import MessageError, transform_matrix

    far = SimpleNamespace(
        translation=SimpleNamespace(x=1e300, y=0.0, z=0.0), rotation=SimpleNamespace(x=0, y=0, z=0, w=1)
    )
    with pytest.raises(MessageError, match=r"holds a pose whose position \[1e\+300, 0\.0, 0\.0\] is not a place"):
        transform_matrix(far)
    far.translation.x = 1e6  # an Earth-centred frame is still a place
    assert transform_matrix(far)[0, 3] == 1e6
