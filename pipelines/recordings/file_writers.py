"""Writing a recording as the files vehicles produce: ROS 1 / ROS 2 bags with the ACIS topics, RealSense .bag and
.db3 recordings, and video. The sample flight is written this way so every reader is tested on data made in code.

Each writer builds its output under a hidden temporary name beside the target and renames it into place at the
end, so a failed write never leaves a half-written recording under the requested name.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.frames import CameraModel, Frame, StereoCalibration
from iiw.pipelines.geometry.poses import matrix_to_quaternion
from iiw.pipelines.recordings.staging import staged
from iiw.pipelines.recordings.writers import Progress, pose_line

if TYPE_CHECKING:
    from rosbags import rosbag1, rosbag2
    from rosbags.interfaces import Connection

BAG_TIME_ORIGIN_S = 1_700_000_000.0
ACIS_TOPICS = {
    "colour": "/camera/color/image_raw",
    "camera_info": "/camera/color/camera_info",
    "depth": "/camera/aligned_depth_to_color/image_raw",
    "pose": "/mavros/local_position/pose",
}
RIGHT_TOPICS = {"image": "/camera/right/image_rect", "camera_info": "/camera/right/camera_info"}
CAMERA_FRAME = "camera_color_optical_frame"
RIGHT_FRAME = "camera_right_optical_frame"
BODY_FRAME = "base_link"
WORLD_FRAME = "map"
REALSENSE_DEPTH = "/device_0/sensor_0/Depth_0"
REALSENSE_COLOUR = "/device_0/sensor_1/Color_0"
REALSENSE_POSE = "/device_0/sensor_2/Pose_0/pose/transform/data"
REALSENSE_DEPTH_UNITS = "/device_0/sensor_0/option/Depth_Units/value"


class _BagWriter:
    """rosbags' ROS 1 or ROS 2 writer with a typestore and one connection per topic."""

    def __init__(self, path: Path, *, version: int, storage: str = "sqlite3"):
        from rosbags.typesys import Stores, get_typestore

        self.ros2 = version == 2
        self.store = get_typestore(Stores.ROS2_HUMBLE if self.ros2 else Stores.ROS1_NOETIC)
        if "tf2_msgs/msg/TFMessage" not in self.store.types:
            from rosbags.typesys import get_types_from_msg

            # rosbags' Noetic store lacks tf2_msgs; ROS 1 bags embed the definition, so readers need nothing.
            self.store.register(
                get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
            )
        self.writer: rosbag1.Writer | rosbag2.Writer
        if self.ros2:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Ros2Writer

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self.writer = Ros2Writer(path, version=9, storage_plugin=plugin)
        else:
            from rosbags.rosbag1 import Writer as Ros1Writer

            self.writer = Ros1Writer(path)
        self.connections: dict[str, Connection] = {}

    def __enter__(self):
        self.writer.open()
        return self

    def __exit__(self, *exc):
        self.writer.close()

    def t(self, name: str):
        return self.store.types[name]

    def header(self, seconds: float, frame_id: str):
        sec = int(np.floor(seconds))
        stamp = self.t("builtin_interfaces/msg/Time")(sec=sec, nanosec=int(round((seconds - sec) * 1e9)))
        if self.ros2:
            return self.t("std_msgs/msg/Header")(stamp=stamp, frame_id=frame_id)
        return self.t("std_msgs/msg/Header")(seq=0, stamp=stamp, frame_id=frame_id)

    def write(self, topic: str, message, seconds: float) -> None:
        msgtype = message.__msgtype__
        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
        data = self.store.serialize_cdr(message, msgtype) if self.ros2 else self.store.serialize_ros1(message, msgtype)
        self.writer.write(self.connections[topic], int(round(seconds * 1e9)), data)

    def image(self, seconds: float, frame_id: str, array: np.ndarray, encoding: str):
        array = np.ascontiguousarray(array)
        height, width = array.shape[:2]
        return self.t("sensor_msgs/msg/Image")(
            header=self.header(seconds, frame_id),
            height=height,
            width=width,
            encoding=encoding,
            is_bigendian=0,
            step=width * (array.shape[2] if array.ndim == 3 else 1) * array.dtype.itemsize,
            data=np.frombuffer(array.tobytes(), dtype=np.uint8),
        )

    def compressed(self, seconds: float, frame_id: str, rgb: np.ndarray, fmt: str):
        ok, encoded = cv2.imencode(f".{fmt}", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        assert ok
        return self.t("sensor_msgs/msg/CompressedImage")(
            header=self.header(seconds, frame_id), format=fmt, data=encoded.reshape(-1)
        )

    def camera_info(
        self, seconds: float, frame_id: str, camera: CameraModel, *, right: StereoCalibration | None = None
    ):
        """CameraInfo of `camera`, or of its rectified `right` camera, whose P carries Tx = -fx B (REP 104)."""
        lens: CameraModel | StereoCalibration = camera if right is None else right
        tx = 0.0 if right is None else -right.fx * right.baseline_m
        k = np.array([lens.fx, 0, lens.cx, 0, lens.fy, lens.cy, 0, 0, 1], dtype=np.float64)
        p = np.array([lens.fx, 0, lens.cx, tx, 0, lens.fy, lens.cy, 0, 0, 0, 1, 0], dtype=np.float64)
        roi = self.t("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        fields = dict(
            header=self.header(seconds, frame_id),
            height=camera.height,
            width=camera.width,
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
        )
        if self.ros2:
            return self.t("sensor_msgs/msg/CameraInfo")(d=np.zeros(5), k=k, r=np.eye(3).reshape(-1), p=p, **fields)
        return self.t("sensor_msgs/msg/CameraInfo")(D=np.zeros(5), K=k, R=np.eye(3).reshape(-1), P=p, **fields)

    def transform(self, matrix: np.ndarray):
        x, y, z = (float(v) for v in matrix[:3, 3])
        qx, qy, qz, qw = (float(v) for v in matrix_to_quaternion(matrix[:3, :3]))
        return self.t("geometry_msgs/msg/Transform")(
            translation=self.t("geometry_msgs/msg/Vector3")(x=x, y=y, z=z),
            rotation=self.t("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw),
        )

    def pose_stamped(self, seconds: float, frame_id: str, matrix: np.ndarray):
        x, y, z = (float(v) for v in matrix[:3, 3])
        qx, qy, qz, qw = (float(v) for v in matrix_to_quaternion(matrix[:3, :3]))
        pose = self.t("geometry_msgs/msg/Pose")(
            position=self.t("geometry_msgs/msg/Point")(x=x, y=y, z=z),
            orientation=self.t("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw),
        )
        return self.t("geometry_msgs/msg/PoseStamped")(header=self.header(seconds, frame_id), pose=pose)

    def tf(self, seconds: float, parent: str, child: str, matrix: np.ndarray):
        stamped = self.t("geometry_msgs/msg/TransformStamped")(
            header=self.header(seconds, parent), child_frame_id=child, transform=self.transform(matrix)
        )
        return self.t("tf2_msgs/msg/TFMessage")(transforms=[stamped])


def _depth_mm(frame: Frame) -> np.ndarray:
    depth = np.nan_to_num(np.asarray(frame.depth, dtype=np.float64), nan=0.0)
    return np.clip(np.rint(depth * 1000.0), 0, 65535).astype(np.uint16)


def write_ros_bag(
    out: Path,
    *,
    camera: CameraModel,
    frames: Iterable[Frame],
    version: int,
    storage: str = "sqlite3",
    colour_format: str = "raw",
    progress: Progress | None = None,
) -> Path:
    """Write a ROS 1 bag file (version 1) or ROS 2 bag folder (version 2, SQLite or MCAP) with the ACIS topics:
    colour (rgb8 Image, or CompressedImage with colour_format 'png'/'jpeg'), camera_info, aligned depth (16UC1
    millimetres), the body pose on /mavros/local_position/pose and the camera-to-body rig on /tf_static; frames
    with a right image add RIGHT_TOPICS (rgb8 and a camera_info whose P carries the baseline).
    Stamps are BAG_TIME_ORIGIN_S + frame.timestamp."""
    out = Path(out)
    with staged(out, folder=False) as staging, _BagWriter(staging, version=version, storage=storage) as bag:
        bag.write(
            "/tf_static", bag.tf(BAG_TIME_ORIGIN_S, BODY_FRAME, CAMERA_FRAME, camera.camera_to_body), BAG_TIME_ORIGIN_S
        )
        count = 0
        for count, frame in enumerate(frames, start=1):
            t = BAG_TIME_ORIGIN_S + float(frame.timestamp)
            bag.write(ACIS_TOPICS["pose"], bag.pose_stamped(t, WORLD_FRAME, frame.body_to_world), t)
            bag.write(ACIS_TOPICS["camera_info"], bag.camera_info(t, CAMERA_FRAME, camera), t)
            colour = (
                bag.image(t, CAMERA_FRAME, frame.colour, "rgb8")
                if colour_format == "raw"
                else bag.compressed(t, CAMERA_FRAME, frame.colour, colour_format)
            )
            bag.write(ACIS_TOPICS["colour"] + ("" if colour_format == "raw" else "/compressed"), colour, t)
            if frame.depth is not None:
                bag.write(ACIS_TOPICS["depth"], bag.image(t, CAMERA_FRAME, _depth_mm(frame), "16UC1"), t)
            if frame.right is not None:
                if camera.right is None:
                    raise RecordingError(out, "frames have right images but the camera has no right calibration")
                bag.write(RIGHT_TOPICS["camera_info"], bag.camera_info(t, RIGHT_FRAME, camera, right=camera.right), t)
                bag.write(RIGHT_TOPICS["image"], bag.image(t, RIGHT_FRAME, frame.right, "rgb8"), t)
            if progress is not None:
                progress(count)
        if not count:
            raise RecordingError(out, "no frames to write; a recording needs at least one")
    return out


def write_realsense(
    out: Path,
    *,
    camera: CameraModel,
    frames: Iterable[Frame],
    layout: str = "bag",
    progress: Progress | None = None,
) -> Path:
    """Write a RealSense recording in librealsense's layout: layout 'bag' (ROS 1 .bag) or 'db3' (a lone SQLite
    .db3 file). Depth and colour streams with camera_info, stream extrinsics (tf/0, to the depth stream),
    Depth_Units 0.001 m and a pose stream holding the colour camera's camera-to-world pose. The depth stream
    shares the colour camera's intrinsics (the sample's depth is rendered registered to colour)."""
    out = Path(out)
    if layout not in ("bag", "db3"):
        raise RecordingError(out, f"RealSense layout must be 'bag' or 'db3', not {layout!r}")
    with staged(out, folder=False) as staging:
        target = staging if layout == "bag" else staging.parent / "rosbag2"
        with _BagWriter(target, version=1 if layout == "bag" else 2) as bag:
            _write_realsense_messages(bag, camera, frames, progress, out)
        if layout == "db3":  # librealsense writes the SQLite file alone, without metadata.yaml
            (db3,) = target.glob("*.db3")
            os.replace(db3, staging)
    return out


def _write_realsense_messages(bag: _BagWriter, camera: CameraModel, frames: Iterable[Frame], progress, out) -> None:
    start = 0.0
    float32 = bag.t("std_msgs/msg/Float32")
    bag.write(REALSENSE_DEPTH_UNITS, float32(data=0.001), start)
    for stream in (REALSENSE_DEPTH, REALSENSE_COLOUR):
        bag.write(f"{stream}/info/camera_info", bag.camera_info(start, "0", camera), start)
        bag.write(f"{stream}/tf/0", bag.transform(np.eye(4)), start)
    count = 0
    for count, frame in enumerate(frames, start=1):
        t = float(frame.timestamp) + 0.001  # librealsense log times start just after the recording does
        bag.write(REALSENSE_POSE, bag.transform(frame.camera_to_world(camera)), t)
        bag.write(f"{REALSENSE_COLOUR}/image/data", bag.image(t, "0", frame.colour, "rgb8"), t)
        if frame.depth is not None:
            bag.write(f"{REALSENSE_DEPTH}/image/data", bag.image(t, "0", _depth_mm(frame), "mono16"), t)
        if progress is not None:
            progress(count)
    if not count:
        raise RecordingError(out, "no frames to write; a recording needs at least one")


def write_video(out: Path, *, frames: Iterable[Frame], fps: float = 10.0, progress: Progress | None = None) -> Path:
    """Write the colour frames as a video (.mp4 as MPEG-4 part 2, .avi as lossless FFV1) at `fps` frames/s."""
    out = Path(out)
    codec = {".mp4": "mp4v", ".avi": "FFV1", ".mkv": "FFV1"}.get(out.suffix.lower())
    if codec is None:
        raise RecordingError(out, "video files must end in .mp4, .avi or .mkv")
    with staged(out, folder=False) as staging:
        writer = None
        count = 0
        try:
            for count, frame in enumerate(frames, start=1):
                if writer is None:
                    height, width = frame.colour.shape[:2]
                    writer = cv2.VideoWriter(str(staging), cv2.VideoWriter.fourcc(*codec), fps, (width, height))
                    if not writer.isOpened():
                        raise RecordingError(out, f"OpenCV cannot write {codec} video here")
                writer.write(cv2.cvtColor(frame.colour, cv2.COLOR_RGB2BGR))
                if progress is not None:
                    progress(count)
        finally:
            if writer is not None:
                writer.release()
        if not count:
            raise RecordingError(out, "no frames to write; a video needs at least one")
    return out


def write_stereo(
    out: Path,
    *,
    camera: CameraModel,
    frames: Iterable[Frame],
    calibration: str = "kitti",
    progress: Progress | None = None,
) -> Path:
    """Write a stereo folder: left/ and right/ PNGs, times.txt, poses.txt (body-to-world TUM lines) and the
    calibration of camera.right as KITTI calib.txt ('kitti') or OpenCV calibration.yaml ('opencv')."""
    out = Path(out)
    if camera.right is None:
        raise RecordingError(out, "a stereo recording needs a camera with a right calibration")
    with staged(out, folder=False) as staging:
        (staging / "left").mkdir(parents=True)
        (staging / "right").mkdir()
        times, poses = [], []
        count = 0
        for count, frame in enumerate(frames, start=1):
            if frame.right is None:
                raise RecordingError(out, f"frame {frame.index} has no right image")
            for side, image in (("left", frame.colour), ("right", frame.right)):
                cv2.imwrite(str(staging / side / f"{count - 1:06d}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            times.append(f"{frame.timestamp:.6f}\n")
            poses.append(pose_line(frame.timestamp, np.asarray(frame.body_to_world, dtype=np.float64)))
            if progress is not None:
                progress(count)
        if not count:
            raise RecordingError(out, "no frames to write; a recording needs at least one")
        (staging / "times.txt").write_text("".join(times), encoding="utf-8")
        (staging / "poses.txt").write_text("".join(poses), encoding="utf-8")
        right = camera.right
        if calibration == "kitti":

            def row(fx, fy, cx, cy, tx):
                return " ".join(f"{v:.12e}" for v in (fx, 0, cx, tx, 0, fy, cy, 0, 0, 0, 1, 0))

            (staging / "calib.txt").write_text(
                f"P0: {row(camera.fx, camera.fy, camera.cx, camera.cy, 0.0)}\n"
                f"P1: {row(right.fx, right.fy, right.cx, right.cy, -right.fx * right.baseline_m)}\n",
                encoding="utf-8",
            )
        else:
            storage = cv2.FileStorage(str(staging / "calibration.yaml"), cv2.FILE_STORAGE_WRITE)
            storage.write("K1", camera.matrix)
            storage.write("D1", np.array(camera.distortion or (0.0,) * 5, dtype=np.float64))
            storage.write("K2", right.matrix)
            storage.write("D2", np.array(right.distortion or (0.0,) * 5, dtype=np.float64))
            extrinsics = right.extrinsics()
            storage.write("R", extrinsics[:3, :3])
            storage.write("T", extrinsics[:3, 3].reshape(3, 1))
            storage.release()
        # The camera-to-body rig travels as a sidecar, since neither calibration format has one.
        (staging / "camera_to_body.json").write_text(json.dumps(np.asarray(camera.camera_to_body).tolist()))
    return out
