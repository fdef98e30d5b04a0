"""File recordings (ROS 1/2 bags, MCAP, RealSense .bag/.db3, video) on small recordings written here with rosbags
and OpenCV: frames come back exactly as written, topics are chosen or refused clearly, tf gives the rig, clock
faults are counted, and corrupt files give one RecordingError."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.frames import CameraModel, Frame, StereoCalibration
from iiw.pipelines.geometry.poses import pose_matrix
from iiw.pipelines.recordings import open_recording
from iiw.pipelines.recordings.file_writers import (
    ACIS_TOPICS,
    BAG_TIME_ORIGIN_S,
    _BagWriter,
    write_realsense,
    write_ros_bag,
    write_stereo,
    write_video,
)
from iiw.pipelines.recordings.realsense import register_depth
from iiw.pipelines.recordings.types import RecordingOptions

WIDTH, HEIGHT = 16, 12
RIG = pose_matrix(np.array([0.13, 0.0, 0.02]), np.array([0.5, -0.5, 0.5, -0.5]))
CAMERA = CameraModel(fx=20.0, fy=21.0, cx=7.5, cy=5.5, width=WIDTH, height=HEIGHT, camera_to_body=RIG)


def frames(count: int = 3) -> list[Frame]:
    """Small frames with random colour, millimetre depth (a hole at (0, 0)) and distinct poses, at 10 Hz."""
    out = []
    for index in range(count):
        rng = np.random.default_rng(index)
        depth = rng.integers(400, 3000, (HEIGHT, WIDTH)).astype(np.float32) / 1000.0
        depth[0, 0] = 0.0
        pose = pose_matrix(
            np.array([0.1 * index, 1.0, -0.5]), np.array([0.0, 0.0, np.sin(index / 10), np.cos(index / 10)])
        )
        out.append(
            Frame(
                index=index,
                timestamp=round(0.1 * index, 6),
                colour=rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8),
                depth=depth,
                body_to_world=pose,
            )
        )
    return out


def assert_same_frames(recording, written: list[Frame], *, world_pose: bool = False) -> None:
    read = list(recording.frames())
    assert len(read) == recording.frame_count == len(written)
    for got, want in zip(read, written, strict=False):
        assert np.array_equal(got.colour, want.colour)
        assert np.allclose(got.depth, want.depth, atol=1e-6)
        if world_pose:  # RealSense stores the camera pose: compare where the camera was
            assert np.allclose(got.camera_to_world(recording.camera), want.camera_to_world(CAMERA), atol=1e-9)
        else:
            assert np.allclose(got.body_to_world, want.body_to_world, atol=1e-9)


@pytest.mark.parametrize(
    "version, storage, name", [(1, "sqlite3", "flight.bag"), (2, "sqlite3", "flight"), (2, "mcap", "flight_mcap")]
)
def test_ros_bags_read_back_with_camera_info_pose_and_tf_rig(tmp_path, version, storage, name):
    written = frames()
    path = write_ros_bag(tmp_path / name, camera=CAMERA, frames=written, version=version, storage=storage)
    recording = open_recording(path)
    assert recording.format == "rosbag" and recording.skipped == 0 and recording.warnings == ()
    assert recording.topics == {
        "colour": ACIS_TOPICS["colour"],
        "depth": ACIS_TOPICS["depth"],
        "right": None,
        "camera_info": ACIS_TOPICS["camera_info"],
        "pose": ACIS_TOPICS["pose"],
    }
    camera = recording.camera
    assert (camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height) == (20, 21, 7.5, 5.5, 16, 12)
    assert np.allclose(camera.camera_to_body, RIG, atol=1e-12)  # from /tf_static base_link -> camera frame
    assert_same_frames(recording, written)
    assert [f.timestamp for f in recording.frames()] == pytest.approx([BAG_TIME_ORIGIN_S + t for t in (0, 0.1, 0.2)])


def test_rig_flag_overrides_tf_and_no_pose_topic_places_frames_at_origin(tmp_path):
    path = write_ros_bag(tmp_path / "f.bag", camera=CAMERA, frames=frames(2), version=1)
    flagged = open_recording(path, options=RecordingOptions(camera_to_body=np.eye(4)))
    assert np.array_equal(flagged.camera.camera_to_body, np.eye(4))
    with pytest.raises(RecordingError, match="has no topic /nope .--pose-topic"):
        open_recording(path, options=RecordingOptions(pose_topic="/nope"))


def _custom_bag(
    path: Path,
    *,
    colour_topics: list[str],
    pose: str = "odometry",
    stamps=(0.0, 0.1, 0.2),
    encoding: str = "rgb8",
    with_info: bool = True,
) -> None:
    """A ROS 1 bag written message by message: several colour topics, Odometry or tf poses, any stamps."""
    with _BagWriter(path, version=1) as bag:
        for number, t in enumerate(stamps):
            # Header stamps as given; the bag's log (receipt) times always increase, as a recorder's do.
            t, log = BAG_TIME_ORIGIN_S + t, BAG_TIME_ORIGIN_S + 0.1 * number
            rng = np.random.default_rng(number)
            image = rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
            for topic in colour_topics:
                bag.write(topic, bag.image(t, "cam", image if encoding == "rgb8" else image[:, :, 0], encoding), log)
            if with_info:
                bag.write("/cam/camera_info", bag.camera_info(t, "cam", CAMERA), log)
            matrix = pose_matrix(np.array([number, 0.0, 0.0]), np.array([0, 0, 0, 1.0]))
            if pose == "odometry":
                odometry = bag.t("nav_msgs/msg/Odometry")
                covariance = bag.t("geometry_msgs/msg/PoseWithCovariance")
                twist = bag.t("geometry_msgs/msg/TwistWithCovariance")(
                    twist=bag.t("geometry_msgs/msg/Twist")(
                        linear=bag.t("geometry_msgs/msg/Vector3")(x=0, y=0, z=0),
                        angular=bag.t("geometry_msgs/msg/Vector3")(x=0, y=0, z=0),
                    ),
                    covariance=np.zeros(36),
                )
                stamped = bag.pose_stamped(t, "odom", matrix)
                bag.write(
                    "/odom",
                    odometry(
                        header=stamped.header,
                        child_frame_id="base_link",
                        pose=covariance(pose=stamped.pose, covariance=np.zeros(36)),
                        twist=twist,
                    ),
                    log,
                )
            else:
                bag.write("/tf", bag.tf(t, "map", "base_link", matrix), log)


def test_several_colour_topics_need_a_flag_and_the_flag_picks_one(tmp_path):
    path = tmp_path / "two.bag"
    _custom_bag(path, colour_topics=["/cam/image_raw", "/cam2/image_raw"])
    with pytest.raises(
        RecordingError, match=r"several colour image topics .*/cam/image_raw, /cam2/image_raw.*--colour-topic"
    ):
        open_recording(path)
    recording = open_recording(path, options=RecordingOptions(colour_topic="/cam/image_raw"))
    assert recording.frame_count == 3 and recording.camera.depth_scale == 1000
    # Odometry poses: frame i is at x = i; no depth topic, so depth is None.
    got = list(recording.frames())
    assert [f.body_to_world[0, 3] for f in got] == pytest.approx([0, 1, 2]) and got[0].depth is None


def test_acis_topic_names_settle_an_ambiguous_choice(tmp_path):
    path = tmp_path / "acis.bag"
    _custom_bag(path, colour_topics=["/camera/color/image_raw", "/camera/infra1/image_rect_raw"])
    recording = open_recording(path)
    assert recording.topics == {
        "colour": "/camera/color/image_raw",
        "depth": None,
        "right": None,
        "camera_info": "/cam/camera_info",
        "pose": "/odom",
    }


def test_tf_poses_of_the_body_frame(tmp_path):
    path = tmp_path / "tf.bag"
    _custom_bag(path, colour_topics=["/cam/image_raw"], pose="tf", stamps=(0.0, 0.1, 0.2))
    recording = open_recording(path)
    assert [f.body_to_world[0, 3] for f in recording.frames()] == pytest.approx([0, 1, 2])
    with pytest.raises(RecordingError, match=r"no transform to body frame 'drone' \(children: base_link\)"):
        open_recording(path, options=RecordingOptions(body_frame="drone"))


def test_clock_stepping_back_is_skipped_and_counted(tmp_path):
    path = tmp_path / "jump.bag"
    _custom_bag(path, colour_topics=["/cam/image_raw"], stamps=(0.0, 0.1, 0.05, 0.2, 5.0))
    recording = open_recording(path)
    # The image stamped 0.05 steps back (skipped, counted); 5.0 is a forward jump (kept, reported). The pose stamped
    # 0.05 also steps back and is dropped from the track, so the frames keep poses 0, 1, 3, 4.
    assert recording.frame_count == 4 and recording.skipped == 1
    assert any("steps back" in w for w in recording.warnings)
    assert any("clock jumps forward 4.80 s" in w for w in recording.warnings)
    assert [f.body_to_world[0, 3] for f in recording.frames()] == pytest.approx([0, 1, 3, 4])


def test_unknown_encoding_and_missing_camera_info_are_refused_at_open(tmp_path):
    path = tmp_path / "bayer.bag"
    _custom_bag(path, colour_topics=["/cam/image_raw"], encoding="bayer_rggb8")
    with pytest.raises(RecordingError, match=r"topic /cam/image_raw has image encoding 'bayer_rggb8'"):
        open_recording(path)
    bare = tmp_path / "bare.bag"
    _custom_bag(bare, colour_topics=["/cam/image_raw"], with_info=False)
    with pytest.raises(RecordingError, match=r"has no camera_info for /cam/image_raw; give --intrinsics"):
        open_recording(bare)
    assert open_recording(bare, intrinsics=(20, 21, 7.5, 5.5)).camera.fx == 20


def test_missing_colour_topic_names_the_topics_there_are(tmp_path):
    path = tmp_path / "poses.bag"
    with _BagWriter(path, version=1) as bag:
        bag.write("/pose", bag.pose_stamped(BAG_TIME_ORIGIN_S, "map", np.eye(4)), BAG_TIME_ORIGIN_S)
    with pytest.raises(RecordingError, match=r"has no colour image topic .*its topics are /pose \(PoseStamped\)"):
        open_recording(path)


def test_compressed_colour_topic(tmp_path):
    written = frames(2)
    path = write_ros_bag(tmp_path / "png.bag", camera=CAMERA, frames=written, version=1, colour_format="png")
    recording = open_recording(path)
    assert_same_frames(recording, written)


@pytest.mark.parametrize("layout", ["bag", "db3"])
def test_realsense_layouts_read_back(tmp_path, layout):
    written = frames()
    path = write_realsense(tmp_path / f"d455.{layout}", camera=CAMERA, frames=written, layout=layout)
    recording = open_recording(path)
    assert recording.format == "realsense" and recording.camera.depth_scale == 1000
    assert_same_frames(recording, written, world_pose=True)


def test_realsense_depth_is_registered_to_colour_with_the_stream_extrinsics():
    """Same intrinsics, depth camera 0.1 m to the colour camera's left: at 2 m a point moves fx * 0.1 / 2 = 1
    pixel right, at 1 m 2 pixels; where two land on one pixel the nearer surface wins."""
    camera = CameraModel(fx=20.0, fy=20.0, cx=7.5, cy=5.5, width=16, height=12)
    depth = np.full((12, 16), 2.0, np.float32)
    depth[5, 3] = 1.0  # lands on (5, 5), where the 2 m background from (5, 4) also lands
    depth_to_colour = np.eye(4)
    depth_to_colour[0, 3] = 0.1
    registered = register_depth(depth, depth_camera=camera, colour_camera=camera, depth_to_colour=depth_to_colour)
    assert np.all(registered[:, 0] == 0)  # nothing maps to the first column
    assert registered[5, 5] == pytest.approx(1.0)
    expected = np.full((12, 16), 2.0, np.float32)
    expected[:, 0] = 0
    expected[5, 5] = 1.0
    expected[5, 4] = 0  # its source (5, 3) moved 2 pixels, and (5, 3) of the background is gone
    assert np.allclose(registered, expected)


def test_video_frames_have_no_depth_and_no_pose(tmp_path):
    written = frames(4)
    path = write_video(tmp_path / "clip.avi", frames=written, fps=10)  # FFV1: lossless
    recording = open_recording(path)
    assert recording.format == "video" and recording.frame_count == 4
    got = list(recording.frames())
    assert all(np.array_equal(g.colour, w.colour) for g, w in zip(got, written, strict=False))
    assert all(g.depth is None and np.array_equal(g.body_to_world, np.eye(4)) for g in got)
    assert [g.timestamp for g in got] == pytest.approx([0, 0.1, 0.2, 0.3])


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda p: p.write_bytes(b""), "cannot be read as a ROS1 bag"),
        (lambda p: p.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4), "cannot be read as a ROS1 bag"),
    ],
)
def test_corrupt_bags_are_one_recording_error(tmp_path, make, match):
    path = tmp_path / "broken.bag"
    make(path)
    with pytest.raises(RecordingError, match=match):
        open_recording(path)


def test_truncated_bag_and_video(tmp_path):
    bag = write_ros_bag(tmp_path / "f.bag", camera=CAMERA, frames=frames(2), version=1)
    data = bag.read_bytes()
    bag.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match=r"f\.bag: cannot be read as a ROS1 bag"):
        open_recording(bag)
    video = write_video(tmp_path / "clip.mp4", frames=frames(2))
    video.write_bytes(video.read_bytes()[:200])
    with pytest.raises(RecordingError, match=r"clip\.mp4: (cannot be opened as a video|holds no decodable)"):
        open_recording(video)


def test_ros2_folder_without_its_storage_file(tmp_path):
    folder = write_ros_bag(tmp_path / "r2", camera=CAMERA, frames=frames(1), version=2)
    for db3 in folder.glob("*.db3"):
        db3.unlink()
    with pytest.raises(RecordingError, match=r"r2: cannot be read as a ROS2 bag"):
        open_recording(folder)


def test_lone_mcap_file_is_explained(tmp_path):
    folder = write_ros_bag(tmp_path / "m", camera=CAMERA, frames=frames(1), version=2, storage="mcap")
    lone = tmp_path / "lone.mcap"
    shutil.copy(next(folder.glob("*.mcap")), lone)
    with pytest.raises(RecordingError, match="MCAP file without its metadata.yaml"):
        open_recording(lone)


STEREO = replace(CAMERA, right=StereoCalibration(fx=20.0, fy=21.0, cx=7.5, cy=5.5, baseline_m=0.12))


def stereo_frames(count: int = 2) -> list[Frame]:
    return [replace(f, depth=None, right=np.roll(f.colour, 1, axis=1)) for f in frames(count)]


@pytest.mark.parametrize("calibration", ["kitti", "opencv"])
def test_stereo_folder_reads_back_with_its_calibration(tmp_path, calibration):
    written = stereo_frames()
    path = write_stereo(tmp_path / "pair", camera=STEREO, frames=written, calibration=calibration)
    recording = open_recording(path)
    assert recording.format == "stereo" and recording.frame_count == 2
    camera = recording.camera
    assert (camera.fx, camera.fy, camera.cx, camera.cy) == (20, 21, 7.5, 5.5)
    assert camera.right.baseline_m == pytest.approx(0.12)
    assert np.allclose(camera.right.extrinsics(), STEREO.right.extrinsics())
    assert np.allclose(camera.camera_to_body, RIG)
    for got, want in zip(recording.frames(), written, strict=False):
        assert got.depth is None and np.array_equal(got.colour, want.colour) and np.array_equal(got.right, want.right)
        assert np.allclose(got.body_to_world, want.body_to_world, atol=1e-8)


def test_side_by_side_video_needs_and_uses_a_calibration(tmp_path):
    written = stereo_frames(2)
    pair = write_stereo(tmp_path / "pair", camera=STEREO, frames=written)
    joined = [replace(f, colour=np.concatenate([f.colour, f.right], axis=1)) for f in written]
    video = write_video(tmp_path / "sbs.avi", frames=joined)
    with pytest.raises(RecordingError, match="give its calibration with --calibration"):
        open_recording(video, format="stereo")
    recording = open_recording(video, format="stereo", options=RecordingOptions(calibration=str(pair / "calib.txt")))
    got = list(recording.frames())
    assert recording.camera.width == WIDTH and recording.camera.right.baseline_m == pytest.approx(0.12)
    assert all(
        np.array_equal(g.colour, w.colour) and np.array_equal(g.right, w.right)
        for g, w in zip(got, written, strict=False)
    )


def test_kitti_pair_depth_matches_the_reference_disparity(tmp_path):
    """The KITTI frame of slambook2 as a stereo folder with a KITTI calib.txt (baseline 0.537 m, see its README):
    the matcher's depth agrees with the reference disparity's f B / d."""
    import json

    import cv2

    from iiw.pipelines.geometry.stereo import stereo_depth
    from tests.conftest import shared_data

    source = shared_data("kitti_stereo_pair_slambook2")
    calib = json.loads((source / "calib.json").read_text())
    folder = tmp_path / "kitti"
    for side in ("left", "right"):
        (folder / side).mkdir(parents=True)
        shutil.copy(source / f"{side}.png", folder / side / "000000.png")
    row = lambda tx: " ".join(map(str, (calib["fx"], 0, calib["cx"], tx, 0, calib["fy"], calib["cy"], 0, 0, 0, 1, 0)))  # noqa: E731
    (folder / "calib.txt").write_text(f"P0: {row(0)}\nP1: {row(-calib['fx'] * 0.537)}\n")
    recording = open_recording(folder)
    assert recording.camera.right.baseline_m == pytest.approx(0.537) and recording.camera.width == 1241
    frame = next(recording.frames())
    depth = stereo_depth(frame.colour, right=frame.right, camera=recording.camera)
    reference = cv2.imread(str(source / "disparity_reference.png"), cv2.IMREAD_UNCHANGED).astype(np.float64)
    valid = (depth > 0) & (reference > 0)
    reference_depth = calib["fx"] * 0.537 / reference[valid]
    relative = np.abs(depth[valid] - reference_depth) / reference_depth
    assert valid.mean() > 0.3 and np.median(relative) < 0.05 and np.mean(relative < 0.1) > 0.85


def test_ros_bag_with_a_right_topic_carries_the_stereo_baseline(tmp_path):
    written = [replace(f, right=np.roll(f.colour, 2, axis=1)) for f in frames(2)]
    path = write_ros_bag(tmp_path / "stereo.bag", camera=STEREO, frames=written, version=1)
    recording = open_recording(path)
    assert recording.camera.right.baseline_m == pytest.approx(0.12)
    got = list(recording.frames())
    assert all(
        np.array_equal(g.right, w.right) and np.allclose(g.depth, w.depth) for g, w in zip(got, written, strict=False)
    )


def test_reading_a_bag_streams_it_with_flat_memory(tmp_path):
    """Peak allocations while reading 80 frames stay near those of 20: frames are decoded one at a time."""
    import tracemalloc

    camera = CameraModel(fx=100.0, fy=100.0, cx=79.5, cy=59.5, width=160, height=120)
    colour = np.random.default_rng(1).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    peaks = {}
    for count in (20, 80):
        written = (
            Frame(
                index=i,
                timestamp=0.1 * i,
                colour=colour,
                depth=np.ones((120, 160), np.float32),
                body_to_world=np.eye(4),
            )
            for i in range(count)
        )
        recording = open_recording(write_ros_bag(tmp_path / f"{count}.bag", camera=camera, frames=written, version=1))
        tracemalloc.start()
        assert sum(1 for _ in recording.frames()) == count
        peaks[count] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    frame_bytes = colour.nbytes + 120 * 160 * (2 + 4)
    assert peaks[80] < 1.5 * peaks[20] and peaks[80] < 30 * frame_bytes, peaks
