"""Fuzzing the file parsers with hypothesis: damaged bags, RealSense files, videos, calibration files, image
messages and live frame messages raise only the documented errors (RecordingError, MessageError, BadInput).
Bounded: a few hundred examples in all, on tiny recordings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.recordings import open_recording
from iiw.pipelines.recordings.file_writers import write_realsense, write_ros_bag, write_video
from iiw.pipelines.recordings.ros_messages import MessageError, decode_colour, decode_depth
from iiw.pipelines.recordings.stereo import read_calibration

pytestmark = pytest.mark.slow

CAMERA = CameraModel(fx=10.0, fy=10.0, cx=3.5, cy=2.5, width=8, height=6)
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _frames(count: int = 2) -> list[Frame]:
    rng = np.random.default_rng(0)
    return [
        Frame(
            index=i,
            timestamp=0.1 * i,
            colour=rng.integers(0, 256, (6, 8, 3), dtype=np.uint8),
            depth=np.full((6, 8), 1.5, np.float32),
            body_to_world=np.eye(4),
        )
        for i in range(count)
    ]


@pytest.fixture(scope="module")
def originals(tmp_path_factory) -> dict[str, bytes]:
    root = tmp_path_factory.mktemp("fuzz")
    mcap = write_ros_bag(root / "m", camera=CAMERA, frames=_frames(), version=2, storage="mcap")
    return {
        ".mcap": next(mcap.glob("*.mcap")).read_bytes(),
        "metadata.yaml": (mcap / "metadata.yaml").read_bytes(),
        ".bag": write_ros_bag(root / "a.bag", camera=CAMERA, frames=_frames(), version=1).read_bytes(),
        ".db3": write_realsense(root / "a.db3", camera=CAMERA, frames=_frames(), layout="db3").read_bytes(),
        ".avi": write_video(root / "a.avi", frames=_frames()).read_bytes(),
    }


def _read_all(path: Path) -> None:
    recording = open_recording(path)
    for _ in recording.frames():
        pass


damage = st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=8)


@pytest.mark.parametrize("suffix", [".bag", ".db3", ".mcap", ".avi"])
@FUZZ
@given(cut=st.floats(0.0, 1.0), flips=damage)
def test_damaged_files_raise_only_recording_errors(originals, tmp_path, suffix, cut, flips):
    data = bytearray(originals[suffix])
    for where, value in flips:
        data[int(where * len(data))] = value
    data = data[: max(1, int(len(data) * cut))] if cut < 1 else data
    path = tmp_path / f"damaged{suffix}"
    target = path
    if suffix == ".mcap":  # an MCAP file is read inside its ROS 2 bag folder
        target = tmp_path / "bag"
        target.mkdir(exist_ok=True)
        (target / "metadata.yaml").write_bytes(originals["metadata.yaml"])
        path = target / "m.mcap"  # the name metadata.yaml lists
    path.write_bytes(bytes(data))
    try:
        _read_all(target)
    except RecordingError:
        pass
    finally:
        path.unlink()


@FUZZ
@given(text=st.text(max_size=400), suffix=st.sampled_from(["calib.txt", "calibration.json", "calibration.yaml"]))
def test_calibration_parser_raises_only_recording_errors(tmp_path, text, suffix):
    path = tmp_path / suffix
    path.write_text(text, encoding="utf-8")
    try:
        read_calibration(path, width=8, height=6)
    except RecordingError:
        pass


class _Image:
    """A stand-in sensor_msgs/Image with whatever fields hypothesis draws."""

    def __init__(self, **fields):
        self.__dict__.update(fields)


@FUZZ
@given(
    height=st.integers(-2, 8),
    width=st.integers(-2, 8),
    step=st.integers(-4, 40),
    encoding=st.sampled_from(["rgb8", "bgr8", "mono8", "mono16", "16UC1", "32FC1", "rgba8", "yuv422", ""]),
    bigendian=st.integers(0, 1),
    data=st.binary(max_size=400),
)
def test_image_decoding_raises_only_message_errors(height, width, step, encoding, bigendian, data):
    message = _Image(
        height=height,
        width=width,
        step=step,
        encoding=encoding,
        is_bigendian=bigendian,
        data=np.frombuffer(data, np.uint8),
    )
    for decode in (
        lambda m: decode_colour(m, "sensor_msgs/msg/Image"),
        lambda m: decode_depth(m, "sensor_msgs/msg/Image", metres_per_unit=0.001),
    ):
        try:
            decode(message)
        except MessageError:
            pass


@FUZZ
@given(data=st.binary(max_size=600))
def test_live_frame_parser_raises_only_bad_input(data):
    from iiw.server.errors import BadInput
    from iiw.server.live.protocol import decode_message

    try:
        decode_message(data, camera=CAMERA, index=0)
    except BadInput:
        pass
