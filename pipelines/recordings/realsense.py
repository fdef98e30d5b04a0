"""Intel RealSense recordings as librealsense writes them, read without pyrealsense2 (docs/flight-format.md).

Layout (both the ROS 1 .bag and the lone SQLite .db3 of newer librealsense):
  /device_0/sensor_N/Depth_0/image/data            sensor_msgs/Image, Z16 ('mono16' or '16UC1')
  /device_0/sensor_N/Color_0/image/data            sensor_msgs/Image, rgb8 / bgr8 / ...
  /device_0/sensor_N/<stream>/info/camera_info     intrinsics of each stream
  /device_0/sensor_N/<stream>/tf/<ref>             geometry_msgs/Transform: this stream's frame into stream <ref>'s
  /device_0/sensor_N/option/Depth_Units/value      std_msgs/Float32, metres per depth unit (0.001 when absent)
  /device_0/sensor_N/Pose_0/pose/transform/data    optional geometry_msgs/Transform: the device's pose
Timestamps are the bag's log times (the pose stream has no header). Depth is registered to the colour camera with
the two streams' intrinsics and extrinsics, so frames carry depth in colour pixels as every reader's do.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.recordings.bagfile import BagSource, open_bag
from iiw.pipelines.recordings.ros_messages import MessageError, camera_info, transform_matrix
from iiw.pipelines.recordings.rosbag import (
    DEFAULT_METRES_PER_UNIT,
    Streams,
    check_encodings,
    index_bag,
    plan_frames,
    stream_frames,
    track_from,
)
from iiw.pipelines.recordings.types import Intrinsics, RecordingOptions, StreamedRecording

_STREAM = re.compile(r"^/device_0/sensor_(\d+)/(Color|Depth|Infrared)_(\d+)/image/data$")
_POSE = re.compile(r"^/device_0/sensor_\d+/Pose_\d+/pose/transform/data$")
_UNITS = re.compile(r"^/device_0/sensor_\d+/option/Depth_Units/value$")


def is_realsense(topics: dict) -> bool:
    """True when the bag has librealsense's /device_0/sensor_N/<stream>/image/data topics."""
    return any(_STREAM.match(name) for name in topics)


def log_stamp(_topic: str, log_ns: int, _message) -> float:
    return log_ns * 1e-9


def _stream(source: BagSource, kind: str, wanted: str | None, flag: str) -> str | None:
    found = [name for name in source.topics if (m := _STREAM.match(name)) and m.group(2) == kind]
    if wanted is not None:
        if wanted not in source.topics:
            raise RecordingError(
                source.path, f"has no topic {wanted} ({flag}); RealSense streams: {', '.join(sorted(found)) or 'none'}"
            )
        return wanted
    if len(found) > 1:
        raise RecordingError(
            source.path, f"has several {kind} streams ({', '.join(sorted(found))}); choose with {flag}"
        )
    return found[0] if found else None


def _root(image_topic: str) -> str:
    return image_topic.removesuffix("/image/data")


def read_realsense(
    path: Path, *, intrinsics: Intrinsics | None = None, options: RecordingOptions = RecordingOptions()
) -> StreamedRecording:
    """Validate and index a RealSense .bag or .db3; frames() decodes it message by message."""
    with open_bag(path) as source:
        if not is_realsense(source.topics):
            raise RecordingError(path, "is not a RealSense recording: no /device_0/sensor_N/<stream>/image/data topics")
        colour = _stream(source, "Color", options.colour_topic, "--colour-topic")
        depth = _stream(source, "Depth", options.depth_topic, "--depth-topic")
        if colour is None:
            raise RecordingError(
                path,
                "has no Color stream; IIW needs colour images (a depth-only recording has nothing to detect cracks on)",
            )
        poses = [n for n in source.topics if _POSE.match(n)]
        if options.pose_topic is not None and options.pose_topic not in source.topics:
            raise RecordingError(
                path, f"has no topic {options.pose_topic} (--pose-topic); pose streams: {', '.join(poses) or 'none'}"
            )
        pose_topic = options.pose_topic or (poses[0] if len(poses) == 1 else None)
        units = [n for n in source.topics if _UNITS.match(n)]
        extra = tuple(
            n
            for n in source.topics
            if n.startswith((_root(colour) + "/", *([_root(depth) + "/"] if depth else []))) and "/image/" not in n
        ) + tuple(units)
        streams = Streams(colour, depth, None, log_stamp, DEFAULT_METRES_PER_UNIT)
        index = index_bag(source, streams, info_topic=None, pose_topic=pose_topic, body_frame=None, extra_topics=extra)
        types = {name: t.msgtype for name, t in source.topics.items()}
    metres_per_unit = _depth_units(path, index.extra, units, options)
    streams = Streams(colour, depth, None, log_stamp, metres_per_unit)
    check_encodings(path, streams, index, types)
    colour_camera = _stream_camera(
        path, index.extra, colour, intrinsics=intrinsics, options=options, depth_scale=1.0 / metres_per_unit
    )
    align = None
    if depth is not None:
        depth_camera = _stream_camera(
            path, index.extra, depth, intrinsics=None, options=options, depth_scale=1.0 / metres_per_unit
        )
        depth_to_colour = _extrinsic(path, index.extra, depth, colour)
        if not _same_view(depth_camera, colour_camera, depth_to_colour):

            def align(metres, _d=depth_camera, _c=colour_camera, _x=depth_to_colour):
                return register_depth(metres, depth_camera=_d, colour_camera=_c, depth_to_colour=_x)

    track, warnings = track_from(index, path=path, topic=pose_topic)
    planned, skipped, plan_warnings = plan_frames(index, streams, track=track, path=path)
    return StreamedRecording(
        path=path,
        format="realsense",
        name=path.stem,
        structure={"kind": "scene", "identifier": path.stem},
        camera=colour_camera,
        skipped=skipped,
        ground_truth=None,
        sources=(),
        planned=len(planned),
        warnings=tuple(warnings + plan_warnings),
        topics={
            "colour": colour,
            "depth": depth,
            "right": None,
            "camera_info": f"{_root(colour)}/info/camera_info",
            "pose": pose_topic,
        },
        reader=lambda: stream_frames(path, streams, planned, camera=colour_camera, depth_to_colour=align),
    )


def _depth_units(path: Path, extra: dict, units: list[str], options: RecordingOptions) -> float:
    if options.depth_scale is not None:
        return 1.0 / options.depth_scale
    for topic in units:
        for _log, message in extra.get(topic, []):
            # A float32 option: its shortest decimal form (0.001, not 0.0010000000475) is what was meant.
            value = float(np.format_float_positional(np.float32(message.data)))
            if not (np.isfinite(value) and 0 < value < 1):
                raise RecordingError(path, f"{topic} gives depth units of {value} m; expected e.g. 0.001")
            return value
    return DEFAULT_METRES_PER_UNIT


def _stream_camera(
    path: Path, extra: dict, image_topic: str, *, intrinsics, options: RecordingOptions, depth_scale: float
) -> CameraModel:
    topic = f"{_root(image_topic)}/info/camera_info"
    messages = extra.get(topic, [])
    if not messages and intrinsics is None:
        raise RecordingError(path, f"has no {topic}; give --intrinsics fx,fy,cx,cy")
    try:
        info = camera_info(messages[0][1]) if messages else None
    except MessageError as error:
        raise RecordingError(path, f"topic {topic} message 0 {error}") from None
    if info is None:
        raise RecordingError(path, f"has no {topic}, which IIW needs for the image size")
    fx, fy, cx, cy = intrinsics or (info["fx"], info["fy"], info["cx"], info["cy"])
    rig = np.eye(4) if options.camera_to_body is None else np.asarray(options.camera_to_body, dtype=np.float64)
    return CameraModel(
        fx=float(fx),
        fy=float(fy),
        cx=float(cx),
        cy=float(cy),
        width=info["width"],
        height=info["height"],
        depth_scale=depth_scale,
        camera_to_body=rig,
        distortion=info["distortion"],
    )


def _extrinsic(path: Path, extra: dict, depth: str, colour: str) -> np.ndarray:
    """(4, 4) depth-camera -> colour-camera transform from the streams' tf/<ref> topics (both to one reference)."""

    def to_reference(image_topic: str) -> dict[str, np.ndarray]:
        found = {}
        for topic, messages in extra.items():
            if topic.startswith(f"{_root(image_topic)}/tf/") and messages:
                try:
                    found[topic.rsplit("/", 1)[1]] = transform_matrix(messages[0][1])
                except MessageError as error:
                    raise RecordingError(path, f"topic {topic} message 0 {error}") from None
        return found

    depth_refs, colour_refs = to_reference(depth), to_reference(colour)
    shared = sorted(set(depth_refs) & set(colour_refs))
    if not shared:
        if not depth_refs and not colour_refs:
            return np.eye(4)  # no extrinsics recorded: the streams are taken as one camera
        raise RecordingError(path, f"has extrinsics for {depth} and {colour} to different reference streams")
    ref = shared[0]
    return np.linalg.inv(colour_refs[ref]) @ depth_refs[ref]


def _same_view(depth: CameraModel, colour: CameraModel, depth_to_colour: np.ndarray) -> bool:
    same_intrinsics = np.allclose(
        [depth.fx, depth.fy, depth.cx, depth.cy, depth.width, depth.height],
        [colour.fx, colour.fy, colour.cx, colour.cy, colour.width, colour.height],
    )
    return same_intrinsics and np.allclose(depth_to_colour, np.eye(4), atol=1e-9)


def register_depth(
    depth: np.ndarray, *, depth_camera: CameraModel, colour_camera: CameraModel, depth_to_colour: np.ndarray
) -> np.ndarray:
    """Depth (H_d, W_d) float32 metres seen by `depth_camera`, re-projected into `colour_camera`'s pixels.

    Each valid depth pixel is lifted to 3D, moved by depth_to_colour (4, 4) and projected to the nearest colour
    pixel; where several land on one pixel the nearest surface wins. Returns (H_c, W_c) float32 metres, 0 = none.
    """
    rows, cols = np.nonzero(depth > 0)
    z = depth[rows, cols].astype(np.float64)
    points = np.stack(
        [(cols - depth_camera.cx) / depth_camera.fx * z, (rows - depth_camera.cy) / depth_camera.fy * z, z], axis=1
    )
    moved = points @ depth_to_colour[:3, :3].T + depth_to_colour[:3, 3]
    ahead = moved[:, 2] > 0
    moved = moved[ahead]
    u = np.rint(moved[:, 0] / moved[:, 2] * colour_camera.fx + colour_camera.cx).astype(np.int64)
    v = np.rint(moved[:, 1] / moved[:, 2] * colour_camera.fy + colour_camera.cy).astype(np.int64)
    inside = (u >= 0) & (u < colour_camera.width) & (v >= 0) & (v < colour_camera.height)
    out = np.full(colour_camera.height * colour_camera.width, np.inf)
    np.minimum.at(out, v[inside] * colour_camera.width + u[inside], moved[inside, 2])
    out[~np.isfinite(out)] = 0.0
    return out.reshape(colour_camera.height, colour_camera.width).astype(np.float32)
