"""ROS 1 and ROS 2 bags (and MCAP inside a ROS 2 bag folder): colour, aligned depth and right images, camera_info,
a pose topic or tf, and the camera-to-body rig from tf_static (docs/flight-format.md, "ROS bags").

Reading happens in two passes over the bag. The first (at open) reads every message header of the chosen topics,
the camera_info, the poses and tf, and plans the frames: each colour image with the depth and right image
nearest in time and the pose interpolated to its stamp. The second (frames()) decodes the images and yields the
planned frames in order, holding only the few messages between a colour image and its partners.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal, overload

import numpy as np

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.frames import CameraModel, Frame, StereoCalibration
from iiw.pipelines.geometry.poses import interpolate_pose
from iiw.pipelines.recordings.bagfile import BagSource, open_bag
from iiw.pipelines.recordings.ros_messages import (
    CAMERA_INFO,
    COLOUR_ENCODINGS,
    COMPRESSED,
    DEPTH_ENCODINGS,
    IMAGE,
    IMAGE_TYPES,
    POSE_TYPES,
    TF,
    MessageError,
    camera_info,
    decode_colour,
    decode_depth,
    image_encoding,
    pose_of,
    stamp_seconds,
    stated_size,
    transform_matrix,
)
from iiw.pipelines.recordings.streamed import clock_warnings
from iiw.pipelines.recordings.types import Intrinsics, RecordingOptions, StreamedRecording

DEPTH_TOLERANCE_S = 0.02
POSE_TOLERANCE_S = 0.05
DEFAULT_METRES_PER_UNIT = 0.001  # 16-bit depth in ROS is millimetres (REP 118)
DEFAULT_BODY_FRAME = "base_link"
# The ACIS UAV's topics (realsense-ros and mavros), preferred when several candidates exist.
ACIS_COLOUR = ("/camera/color/image_raw", "/camera/camera/color/image_raw")
ACIS_DEPTH = ("/camera/aligned_depth_to_color/image_raw", "/camera/camera/aligned_depth_to_color/image_raw")
ACIS_POSE = ("/mavros/local_position/pose", "/mavros/local_position/odom")


@dataclass(frozen=True)
class PlannedFrame:
    """One frame to decode: the per-topic message numbers of its parts, its stamp (s) and body-to-world pose."""

    colour: int
    depth: int | None
    right: int | None
    timestamp: float
    body_to_world: np.ndarray


@dataclass(frozen=True)
class Streams:
    """The image topics a reader decodes and how: stamp(topic, log_ns, message) gives a message's time in seconds."""

    colour: str
    depth: str | None
    right: str | None
    stamp: Callable[[str, int, object], float]
    metres_per_unit: float


def header_stamp(_topic: str, _log_ns: int, message) -> float:
    return stamp_seconds(message.header.stamp)


def message_error(path: Path, topic: str, number: int, error: MessageError) -> RecordingError:
    return RecordingError(path, f"topic {topic} message {number} {error}")


# ---- choosing topics ---------------------------------------------------------------------------------------


@overload
def _choose(
    source: BagSource,
    wanted: str | None,
    *,
    role: str,
    flag: str,
    types: tuple[str, ...],
    candidates: list[str],
    preferred: tuple[str, ...],
    required: Literal[True],
) -> str: ...


@overload
def _choose(
    source: BagSource,
    wanted: str | None,
    *,
    role: str,
    flag: str,
    types: tuple[str, ...],
    candidates: list[str],
    preferred: tuple[str, ...],
    required: Literal[False],
) -> str | None: ...


def _choose(
    source: BagSource,
    wanted: str | None,
    *,
    role: str,
    flag: str,
    types: tuple[str, ...],
    candidates: list[str],
    preferred: tuple[str, ...],
    required: bool,
) -> str | None:
    """The topic for `role`: the flag's, else the only candidate, else a preferred (ACIS) name among them."""
    if wanted is not None:
        topic = source.topics.get(wanted)
        if topic is None:
            raise RecordingError(source.path, f"has no topic {wanted} ({flag}); its topics are {_listing(source)}")
        if topic.msgtype not in types:
            raise RecordingError(source.path, f"topic {wanted} is a {topic.msgtype}, not one of {', '.join(types)}")
        return wanted
    if len(candidates) == 1:
        return candidates[0]
    for name in preferred:
        if name in candidates:
            return name
    if not candidates:
        if required:
            raise RecordingError(
                source.path, f"has no {role} topic ({' or '.join(types)}); its topics are {_listing(source)}"
            )
        return None
    raise RecordingError(source.path, f"has several {role} topics ({', '.join(candidates)}); choose one with {flag}")


def _listing(source: BagSource) -> str:
    return ", ".join(f"{t.name} ({t.msgtype.split('/')[-1]})" for t in source.topics.values()) or "none"


def _image_roles(source: BagSource) -> tuple[list[str], list[str], list[str]]:
    """Image topics split by name into (colour, depth, right) candidates."""
    colour, depth, right = [], [], []
    for topic in source.topics.values():
        if topic.msgtype not in IMAGE_TYPES or topic.count == 0:
            continue
        name = topic.name.lower()
        if "depth" in name or "disparity" in name:
            depth.append(topic.name)
        elif "right" in name or "infra2" in name:
            right.append(topic.name)
        else:
            colour.append(topic.name)
    aligned = [t for t in depth if "aligned" in t.lower()]
    return colour, aligned or depth, right


def choose_topics(source: BagSource, options: RecordingOptions) -> tuple[str, str | None, str | None, str | None]:
    """(colour, depth, right, pose) topics of a ROS bag."""
    colour, depth, right = _image_roles(source)
    poses = [t.name for t in source.topics.values() if t.msgtype in POSE_TYPES and t.count]
    tf_topics = [t.name for t in source.topics.values() if t.msgtype == TF and t.name != "/tf_static" and t.count]
    chosen_colour = _choose(
        source,
        options.colour_topic,
        role="colour image",
        flag="--colour-topic",
        types=IMAGE_TYPES,
        candidates=colour,
        preferred=ACIS_COLOUR,
        required=True,
    )
    chosen_depth = _choose(
        source,
        options.depth_topic,
        role="depth image",
        flag="--depth-topic",
        types=IMAGE_TYPES,
        candidates=depth,
        preferred=ACIS_DEPTH,
        required=False,
    )
    chosen_right = _choose(
        source,
        options.right_topic,
        role="right image",
        flag="--right-topic",
        types=IMAGE_TYPES,
        candidates=right,
        preferred=(),
        required=False,
    )
    chosen_pose = _choose(
        source,
        options.pose_topic,
        role="pose",
        flag="--pose-topic",
        types=(*POSE_TYPES, TF),
        candidates=poses or tf_topics,
        preferred=ACIS_POSE,
        required=False,
    )
    return chosen_colour, chosen_depth, chosen_right, chosen_pose


def _camera_info_topic(source: BagSource, colour: str, wanted: str | None) -> str | None:
    """The colour topic's camera_info: the flag's, else the image topic's sibling 'camera_info', else the only one."""
    infos = [t.name for t in source.topics.values() if t.msgtype == CAMERA_INFO and t.count]
    if wanted is not None:
        return _choose(
            source,
            wanted,
            role="camera_info",
            flag="--camera-info-topic",
            types=(CAMERA_INFO,),
            candidates=infos,
            preferred=(),
            required=True,
        )
    parts = colour.rstrip("/").split("/")
    for keep in range(len(parts) - 1, 0, -1):
        sibling = "/".join(parts[:keep]) + "/camera_info"
        if sibling in infos:
            return sibling
    return infos[0] if len(infos) == 1 else None


# ---- poses and tf ------------------------------------------------------------------------------------------


@dataclass
class PoseTrack:
    """Poses in time order. timestamps: (N,) s; poses: (N, 4, 4) body-to-world (or camera-to-world)."""

    timestamps: np.ndarray
    poses: np.ndarray

    def at(self, timestamp: float) -> np.ndarray | None:
        return interpolate_pose(self.timestamps, self.poses, timestamp, tolerance_s=POSE_TOLERANCE_S)


def track_from(index: BagIndex, *, path: Path, topic: str | None) -> tuple[PoseTrack | None, list[str]]:
    """A PoseTrack of the indexed pose samples whose stamps increase (None without a pose topic); warnings for those
    dropped, for clock jumps, and for a missing pose topic."""
    if topic is None:
        return None, ["no pose topic: every frame is placed at the origin (no 3D positions are meaningful)"]
    stamps, poses = index.pose_stamps, index.pose_values
    if not stamps:
        raise RecordingError(path, f"pose topic {topic} holds no usable pose")
    order = np.argsort(np.asarray(stamps), kind="stable")
    sorted_stamps = [stamps[i] for i in order]
    kept, warnings = clock_warnings(sorted_stamps, what=f"pose topic {topic}")
    return PoseTrack(np.array([sorted_stamps[i] for i in kept]), np.stack([poses[order[i]] for i in kept])), warnings


class TransformTree:
    """Static transforms parent -> child, (4, 4) child-to-parent, and chains between frames."""

    def __init__(self) -> None:
        self.edges: dict[str, dict[str, np.ndarray]] = {}

    def add(self, parent: str, child: str, child_to_parent: np.ndarray) -> None:
        # edges[a][b] maps points in frame a into frame b.
        self.edges.setdefault(child.strip("/"), {})[parent.strip("/")] = child_to_parent
        self.edges.setdefault(parent.strip("/"), {})[child.strip("/")] = np.linalg.inv(child_to_parent)

    def lookup(self, source: str, target: str) -> np.ndarray | None:
        """(4, 4) transform taking points in frame `source` into frame `target`, or None if they are not linked."""
        source, target = source.strip("/"), target.strip("/")
        frontier = [(source, np.eye(4))]
        seen = {source}
        while frontier:
            frame, to_frame = frontier.pop()
            if frame == target:
                return to_frame
            for neighbour, neighbour_from_frame in self.edges.get(frame, {}).items():
                if neighbour not in seen:
                    seen.add(neighbour)
                    # neighbour_from_frame maps `frame` points into `neighbour`; chain it after the path so far.
                    frontier.append((neighbour, neighbour_from_frame @ to_frame))
        return None


def _read_tf(
    message, tree: TransformTree | None, *, path: Path, topic: str, number: int
) -> list[tuple[float, str, str, np.ndarray]]:
    """(stamp, parent, child, child-to-parent) of each transform of a TFMessage, added to `tree` if given."""
    out = []
    for transform in message.transforms:
        try:
            matrix = transform_matrix(transform.transform)
        except MessageError as error:
            raise message_error(path, topic, number, error) from None
        out.append(
            (
                stamp_seconds(transform.header.stamp),
                transform.header.frame_id.strip("/"),
                transform.child_frame_id.strip("/"),
                matrix,
            )
        )
        if tree is not None:
            tree.add(transform.header.frame_id, transform.child_frame_id, matrix)
    return out


# ---- the first pass ----------------------------------------------------------------------------------------


@dataclass
class BagIndex:
    """What the first pass found: per image topic the stamps of its messages, first messages, poses, tf."""

    stamps: dict[str, list[float]]
    first: dict[str, object]
    info: dict | None
    pose_stamps: list[float]
    pose_values: list[np.ndarray]
    pose_child: str | None
    tf_tree: TransformTree
    image_frame: str | None
    extra: dict[str, list[tuple[int, object]]]


def index_bag(
    source: BagSource,
    streams: Streams,
    *,
    info_topic: str | None,
    pose_topic: str | None,
    body_frame: str | None,
    extra_topics: tuple[str, ...] = (),
) -> BagIndex:
    """One pass over the chosen topics (plus tf_static and `extra_topics`, whose messages are kept whole)."""
    images = [t for t in (streams.colour, streams.depth, streams.right) if t]
    static = [name for name, t in source.topics.items() if t.msgtype == TF and name.endswith("tf_static")]
    wanted = {*images, *static, *extra_topics, *(t for t in (info_topic, pose_topic) if t)}
    index = BagIndex(
        {t: [] for t in images}, {}, None, [], [], None, TransformTree(), None, {t: [] for t in extra_topics}
    )
    pose_type = source.topics[pose_topic].msgtype if pose_topic else None
    tf_poses: list[tuple[float, str, str, np.ndarray]] = []
    numbers = dict.fromkeys(wanted, 0)
    for topic, log_ns, message in source.messages(wanted):
        number = numbers[topic]
        numbers[topic] += 1
        try:
            if topic in index.stamps:
                index.stamps[topic].append(streams.stamp(topic, log_ns, message))
                if topic not in index.first:
                    index.first[topic] = message
                    if topic == streams.colour and hasattr(message, "header"):
                        index.image_frame = message.header.frame_id.strip("/") or None
            elif topic == info_topic:
                if index.info is None:
                    index.info = camera_info(message)
            elif topic in static:
                _read_tf(message, index.tf_tree, path=source.path, topic=topic, number=number)
            elif topic == pose_topic and pose_type == TF:
                tf_poses.extend(_read_tf(message, None, path=source.path, topic=topic, number=number))
            elif topic == pose_topic and pose_type is not None:
                stamp, pose, _parent, child = pose_of(message, pose_type)
                index.pose_stamps.append(streams.stamp(topic, log_ns, message) if stamp is None else stamp)
                index.pose_values.append(pose)
                index.pose_child = index.pose_child or child
            if topic in index.extra:
                index.extra[topic].append((log_ns, message))
        except MessageError as error:
            raise message_error(source.path, topic, number, error) from None
    if pose_topic and pose_type == TF:
        _tf_track(index, tf_poses, body_frame=body_frame, path=source.path, topic=pose_topic)
    return index


def _tf_track(index: BagIndex, samples, *, body_frame: str | None, path: Path, topic: str) -> None:
    """Poses from dynamic tf: the transforms whose child is the body frame."""
    child = (body_frame or DEFAULT_BODY_FRAME).strip("/")
    mine = [(stamp, matrix) for stamp, _parent, frame, matrix in samples if frame == child]
    if not mine:
        children = sorted({frame for _s, _p, frame, _m in samples}) or ["none"]
        raise RecordingError(
            path,
            f"tf topic {topic} has no transform to body frame {child!r} (children: "
            f"{', '.join(children)}); name it with --body-frame",
        )
    index.pose_stamps = [s for s, _ in mine]
    index.pose_values = [m for _, m in mine]
    index.pose_child = child


def plan_frames(
    index: BagIndex, streams: Streams, *, track: PoseTrack | None, path: Path
) -> tuple[list[PlannedFrame], int, list[str]]:
    """Pair each colour message with depth, right image and pose; (frames, skipped count, warnings)."""
    colour_stamps = index.stamps[streams.colour]
    kept, warnings = clock_warnings(colour_stamps, what=f"colour topic {streams.colour}")
    skipped = len(colour_stamps) - len(kept)
    partners = {t: np.asarray(index.stamps[t]) for t in (streams.depth, streams.right) if t}
    planned, no_pose, no_depth, no_right = [], 0, 0, 0
    for number in kept:
        stamp = colour_stamps[number]
        pose = np.eye(4) if track is None else track.at(stamp)
        if pose is None:
            no_pose += 1
            continue
        found = {t: _nearest(times, stamp) for t, times in partners.items()}
        depth = found.get(streams.depth) if streams.depth else None
        if streams.depth and depth is None:
            no_depth += 1
        right = found.get(streams.right) if streams.right else None
        if streams.right and right is None:
            no_right += 1
            continue
        planned.append(PlannedFrame(number, depth, right, stamp, pose))
    if no_pose:
        skipped += no_pose
        warnings.append(f"skipped {no_pose} colour frame(s) with no pose within {POSE_TOLERANCE_S} s")
    if no_right:
        skipped += no_right
        warnings.append(f"skipped {no_right} colour frame(s) with no right image within {DEPTH_TOLERANCE_S} s")
    if no_depth:
        warnings.append(
            f"{no_depth} frame(s) have no depth image within {DEPTH_TOLERANCE_S} s "
            "(their detections are stored but not located)"
        )
    if not planned:
        raise RecordingError(
            path,
            f"has {len(colour_stamps)} colour image(s) on {streams.colour} but none with a pose"
            f" within {POSE_TOLERANCE_S} s" + (" and a right image" if streams.right else ""),
        )
    return planned, skipped, warnings


def _nearest(times: np.ndarray, stamp: float) -> int | None:
    if times.size == 0:
        return None
    found = int(np.argmin(np.abs(times - stamp)))
    return found if abs(times[found] - stamp) <= DEPTH_TOLERANCE_S else None


# ---- the second pass ---------------------------------------------------------------------------------------


def stream_frames(
    path: Path,
    streams: Streams,
    planned: list[PlannedFrame],
    *,
    camera: CameraModel,
    depth_to_colour: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Iterator[Frame]:
    """Decode the planned frames in order, keeping only messages a later frame still needs."""
    last_use: dict[tuple[str, int], int] = {}
    for position, frame in enumerate(planned):
        for topic, number in (
            (streams.colour, frame.colour),
            (streams.depth, frame.depth),
            (streams.right, frame.right),
        ):
            if topic and number is not None:
                last_use[(topic, number)] = position
    held: dict[tuple[str, int], object] = {}
    numbers: dict[str, int] = {}
    topics = [t for t in (streams.colour, streams.depth, streams.right) if t]
    position = 0
    with open_bag(path) as source:
        for topic, _log_ns, message in source.messages(topics):
            number = numbers.get(topic, 0)
            numbers[topic] = number + 1
            if (topic, number) in last_use:
                held[(topic, number)] = (message, source.topics[topic].msgtype)
            while position < len(planned) and _ready(planned[position], streams, held):
                yield _decode_frame(path, position, planned[position], streams, held, camera, depth_to_colour)
                for key in [k for k, last in last_use.items() if last == position]:
                    held.pop(key, None)
                position += 1
    if position < len(planned):
        raise RecordingError(path, f"changed while it was read: frame {position} of {len(planned)} is missing")


def _ready(frame: PlannedFrame, streams: Streams, held: dict) -> bool:
    parts = [(streams.colour, frame.colour), (streams.depth, frame.depth), (streams.right, frame.right)]
    return all((t, n) in held for t, n in parts if t and n is not None)


def _decode_frame(path, position, frame, streams, held, camera, depth_to_colour) -> Frame:
    def part(topic, number, decode):
        message, msgtype = held[(topic, number)]
        try:
            image = decode(message, msgtype)
        except MessageError as error:
            raise message_error(path, topic, number, error) from None
        expected = (camera.height, camera.width)
        if image.shape[:2] != expected and not (decode is _depth and depth_to_colour is not None):
            raise RecordingError(
                path,
                f"topic {topic} message {number} is {image.shape[1]}x{image.shape[0]} pixels, "
                f"but the camera is {camera.width}x{camera.height}",
            )
        return image

    def _depth(message, msgtype):
        return decode_depth(message, msgtype, metres_per_unit=streams.metres_per_unit)

    colour = part(streams.colour, frame.colour, decode_colour)
    depth = None if frame.depth is None else part(streams.depth, frame.depth, _depth)
    if depth is not None and depth_to_colour is not None:
        depth = depth_to_colour(depth)
    right = None if frame.right is None else part(streams.right, frame.right, decode_colour)
    return Frame(
        index=position,
        timestamp=frame.timestamp,
        colour=colour,
        depth=depth,
        body_to_world=frame.body_to_world.copy(),
        right=right,
    )


def check_encodings(path: Path, streams: Streams, index: BagIndex, types: dict[str, str]) -> None:
    """Refuse, at open, image topics whose encoding IIW cannot decode (rather than failing half-way)."""
    for topic, allowed in (
        (streams.colour, COLOUR_ENCODINGS),
        (streams.depth, DEPTH_ENCODINGS),
        (streams.right, COLOUR_ENCODINGS),
    ):
        if not topic or topic not in index.first:
            continue
        msgtype = types[topic]
        encoding = image_encoding(index.first[topic], msgtype)
        if msgtype == IMAGE and encoding not in allowed:
            raise RecordingError(
                path, f"topic {topic} has image encoding {encoding!r}; IIW reads {', '.join(allowed)} there"
            )
        if (
            msgtype == COMPRESSED
            and topic == streams.depth
            and not ("png" in encoding.lower() or "compresseddepth" in encoding.lower())
        ):
            raise RecordingError(
                path,
                f"topic {topic} is compressed as {encoding!r}; depth must be PNG or compressedDepth (JPEG loses depth)",
            )


# ---- the reader --------------------------------------------------------------------------------------------


def read_rosbag(
    path: Path, *, intrinsics: Intrinsics | None = None, options: RecordingOptions = RecordingOptions()
) -> StreamedRecording:
    """Validate and index a ROS 1 or ROS 2 bag; frames() then decodes it message by message."""
    with open_bag(path) as source:
        colour, depth, right, pose_topic = choose_topics(source, options)
        info_topic = _camera_info_topic(source, colour, options.camera_info_topic)
        metres_per_unit = DEFAULT_METRES_PER_UNIT if options.depth_scale is None else 1.0 / options.depth_scale
        streams = Streams(colour, depth, right, header_stamp, metres_per_unit)
        right_info = _camera_info_topic(source, right, None) if right else None
        right_info = None if right_info == info_topic else right_info
        index = index_bag(
            source,
            streams,
            info_topic=info_topic,
            pose_topic=pose_topic,
            body_frame=options.body_frame,
            extra_topics=(right_info,) if right_info else (),
        )
        types = {name: t.msgtype for name, t in source.topics.items()}
    check_encodings(path, streams, index, types)
    track, warnings = track_from(index, path=path, topic=pose_topic)
    camera = _camera(
        path,
        index,
        intrinsics=intrinsics,
        options=options,
        colour=colour,
        metres_per_unit=metres_per_unit,
        pose_topic=pose_topic,
    )
    if right:
        camera = replace(camera, right=_right_camera(path, right, index.extra.get(right_info or "", [])))
    planned, skipped, plan_warnings = plan_frames(index, streams, track=track, path=path)
    return StreamedRecording(
        path=path,
        format="rosbag",
        name=path.stem if path.is_file() else path.name,
        structure={"kind": "scene", "identifier": path.stem if path.is_file() else path.name},
        camera=camera,
        skipped=skipped,
        ground_truth=None,
        sources=(),
        planned=len(planned),
        warnings=tuple(warnings + plan_warnings),
        topics={"colour": colour, "depth": depth, "right": right, "camera_info": info_topic, "pose": pose_topic},
        reader=lambda: stream_frames(path, streams, planned, camera=camera),
    )


def _camera(
    path: Path,
    index: BagIndex,
    *,
    intrinsics,
    options: RecordingOptions,
    colour: str,
    metres_per_unit: float,
    pose_topic: str | None,
) -> CameraModel:
    first = index.first.get(colour)
    if index.info is None and intrinsics is None:
        raise RecordingError(
            path, f"has no camera_info for {colour}; give --intrinsics fx,fy,cx,cy or --camera-info-topic"
        )
    size = stated_size(first)
    if size is None:
        image = decode_colour(first, COMPRESSED)
        size = (image.shape[1], image.shape[0])
    info = index.info or {}
    if info and (info["width"], info["height"]) != size:
        raise RecordingError(
            path, f"camera_info is for {info['width']}x{info['height']} images but {colour} is {size[0]}x{size[1]}"
        )
    fx, fy, cx, cy = intrinsics or (info["fx"], info["fy"], info["cx"], info["cy"])
    return CameraModel(
        fx=float(fx),
        fy=float(fy),
        cx=float(cx),
        cy=float(cy),
        width=size[0],
        height=size[1],
        depth_scale=1.0 / metres_per_unit,
        distortion=info.get("distortion", ()),
        camera_to_body=_camera_to_body(index, options, pose_topic=pose_topic, info=info),
    )


def _right_camera(path: Path, topic: str, infos: list) -> StereoCalibration:
    """The right camera of a rectified pair from its camera_info: baseline B from P's Tx = -fx B (REP 104)."""
    if not infos:
        raise RecordingError(
            path,
            f"has no camera_info for the right images {topic}; IIW needs its projection "
            "matrix P for the stereo baseline",
        )
    message = infos[0][1]
    p = np.asarray(message.p if hasattr(message, "p") else message.P, dtype=np.float64)
    if p.size != 12 or not np.all(np.isfinite(p)) or p[0] <= 0 or p[5] <= 0 or not -p[3] / p[0] > 0:
        raise RecordingError(path, f"the right camera_info of {topic} has no usable projection matrix P (Tx = -fx B)")
    return StereoCalibration(
        fx=float(p[0]), fy=float(p[5]), cx=float(p[2]), cy=float(p[6]), baseline_m=float(-p[3] / p[0])
    )


def _camera_to_body(index: BagIndex, options: RecordingOptions, *, pose_topic: str | None, info: dict) -> np.ndarray:
    """The rig: the flag's, else tf_static from the camera's frame to the body frame, else the identity."""
    if options.camera_to_body is not None:
        return np.asarray(options.camera_to_body, dtype=np.float64)
    camera_frame = index.image_frame or (info.get("frame_id") or "").strip("/")
    body = (options.body_frame or index.pose_child or DEFAULT_BODY_FRAME).strip("/")
    if pose_topic is None or not camera_frame:
        return np.eye(4)
    found = index.tf_tree.lookup(camera_frame, body)
    return np.eye(4) if found is None else found
