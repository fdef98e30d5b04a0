"""TUM RGB-D recordings, and the TUM pose-line format that native flights share.

Standard layout: rgb.txt and depth.txt index files (`timestamp filename`) and groundtruth.txt
(`timestamp tx ty tz qx qy qz qw`, camera-to-world). Key-frame variant: rgb/NNNN_*, depth/NNNN_* and one
groundtruth*.txt of `index timestamp tx ty tz qx qy qz qw` lines. TUM poses are the camera's, so the
camera-to-body transform is the identity and body_to_world is the camera pose.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iiw.pipelines.errors import ParameterError, RecordingError
from iiw.pipelines.frames import CameraModel, check_position
from iiw.pipelines.geometry.poses import interpolate_pose, pose_matrix
from iiw.pipelines.recordings.images import image_size
from iiw.pipelines.recordings.metadata import is_number, read_ground_truth, read_json_object
from iiw.pipelines.recordings.paths import listed_path, within
from iiw.pipelines.recordings.types import FrameSource, Intrinsics, Recording

DEPTH_TOLERANCE_S = 0.02
POSE_TOLERANCE_S = 0.05
TUM_DEPTH_SCALE = 5000.0
_KEYFRAME_NAME = re.compile(r"^(\d+)_.*\.(png|jpe?g)$", re.IGNORECASE)


@dataclass(frozen=True)
class PoseTrack:
    """The poses of one pose file. timestamps: (N,) seconds. poses: (N, 4, 4) float64.
    indices: (N,) int key-frame indices for indexed files, else None."""

    path: Path
    timestamps: np.ndarray
    poses: np.ndarray
    indices: np.ndarray | None

    def nearest(self, timestamp: float, *, tolerance_s: float) -> np.ndarray | None:
        """(4, 4) pose whose timestamp is nearest to `timestamp`, or None if none is within tolerance_s."""
        found = nearest_within(self.timestamps, timestamp, tolerance_s=tolerance_s)
        return None if found is None else self.poses[found]

    def at(self, timestamp: float, *, tolerance_s: float) -> np.ndarray | None:
        """(4, 4) pose interpolated to `timestamp` (linear position, SLERP rotation) between the samples around
        it, or None when no sample is within tolerance_s (outside the track's coverage, or a tracking gap)."""
        order = np.argsort(self.timestamps, kind="stable")
        return interpolate_pose(self.timestamps[order], self.poses[order], timestamp, tolerance_s=tolerance_s)


def nearest_within(times: np.ndarray, timestamp: float, *, tolerance_s: float) -> int | None:
    """Index into `times` (any order) of the value nearest `timestamp`, or None if it is further than tolerance_s."""
    if times.size == 0:
        return None
    found = int(np.argmin(np.abs(times - timestamp)))
    return found if abs(times[found] - timestamp) <= tolerance_s else None


def _data_lines(path: Path) -> list[tuple[int, list[str]]]:
    """(1-based line number, whitespace-split fields) of each line that is not blank or a # comment."""
    if not path.is_file():
        raise RecordingError(path, "is missing")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise RecordingError(path, f"cannot be read as text ({error})") from error
    lines = []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            lines.append((number, stripped.split()))
    return lines


def _number(path: Path, line: int, text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise RecordingError(path, f"line {line}: {what} {text!r} is not a number") from None
    if not np.isfinite(value):
        raise RecordingError(path, f"line {line}: {what} is {text}, not a finite number")
    return value


def read_pose_file(path: Path, *, indexed: bool = False) -> PoseTrack:
    """Parse TUM pose lines `timestamp tx ty tz qx qy qz qw` (metres, Hamilton quaternion x y z w),
    or with `indexed`, `index timestamp tx ty tz qx qy qz qw`. RecordingError names the line at fault."""
    names = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"]
    if indexed:
        names = ["index", *names]
    timestamps, poses, indices = [], [], []
    for line, fields in _data_lines(path):
        if len(fields) != len(names):
            raise RecordingError(
                path, f"line {line}: expected {len(names)} fields '{' '.join(names)}', found {len(fields)}"
            )
        if indexed:
            index_text, *fields = fields
            if not index_text.isdigit():
                raise RecordingError(path, f"line {line}: index {index_text!r} is not a whole number")
            if int(index_text) in indices:
                raise RecordingError(path, f"line {line}: index {int(index_text)} appears twice")
            indices.append(int(index_text))
        values = [_number(path, line, text, name) for text, name in zip(fields, names[-8:], strict=False)]
        quaternion = np.array(values[4:8])
        if np.linalg.norm(quaternion) < 1e-9:
            raise RecordingError(path, f"line {line}: quaternion qx qy qz qw is zero, not a rotation")
        try:
            check_position("position tx ty tz", np.array(values[1:4]))
        except ParameterError as error:
            raise RecordingError(path, f"line {line}: {error}") from None
        timestamps.append(values[0])
        poses.append(pose_matrix(np.array(values[1:4]), quaternion))
    if not poses:
        raise RecordingError(path, "has no pose lines")
    return PoseTrack(
        path=path,
        timestamps=np.array(timestamps),
        poses=np.stack(poses),
        indices=np.array(indices) if indexed else None,
    )


def _read_index_file(path: Path) -> list[tuple[float, str]]:
    """(timestamp, relative filename) of each `timestamp filename` line of rgb.txt or depth.txt."""
    entries = []
    for line, fields in _data_lines(path):
        if len(fields) != 2:
            raise RecordingError(path, f"line {line}: expected 'timestamp filename', found {len(fields)} fields")
        entries.append((_number(path, line, fields[0], "timestamp"), fields[1]))
    return entries


def read_distortion(path: Path, value: object, where: str) -> tuple[float, ...]:
    """OpenCV distortion coefficients from a JSON value: null or a list of 4, 5, 8, 12 or 14 numbers
    (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tx ty]]]]); () for null or all zeros."""
    if value is None:
        return ()
    if not (isinstance(value, list) and len(value) in (4, 5, 8, 12, 14) and all(is_number(v) for v in value)):
        raise RecordingError(
            path,
            f"{where} must be null or a list of 4, 5, 8, 12 or 14 OpenCV coefficients "
            f"(k1 k2 p1 p2 [k3 ...]), not {value!r}",
        )
    return tuple(float(v) for v in value) if any(value) else ()


def _read_intrinsics_file(path: Path) -> dict:
    """intrinsics.json: fx, fy, cx, cy required; width, height, depth_scale, distortion optional (other keys
    ignored)."""
    data = read_json_object(path)
    missing = [key for key in ("fx", "fy", "cx", "cy") if key not in data]
    if missing:
        raise RecordingError(path, f"is missing {', '.join(repr(k) for k in missing)}")
    for key in ("fx", "fy", "cx", "cy", "width", "height", "depth_scale"):
        if key not in data:
            continue
        value = data[key]
        if not is_number(value):
            raise RecordingError(path, f"{key!r} must be a number, not {value!r}")
        if key in ("fx", "fy", "width", "height", "depth_scale") and value <= 0:
            raise RecordingError(path, f"{key!r} must be positive, not {value!r}")
        if key in ("width", "height") and value != int(value):
            raise RecordingError(path, f"{key!r} must be a whole number of pixels, not {value!r}")
    return data


def _camera(folder: Path, intrinsics: Intrinsics | None, first_colour: Path) -> CameraModel:
    """Intrinsics from the argument, else intrinsics.json; size from intrinsics.json, else the first colour image."""
    json_path = folder / "intrinsics.json"
    stored = _read_intrinsics_file(json_path) if json_path.is_file() else {}
    if intrinsics is None:
        if not stored:
            raise RecordingError(
                folder, "has no intrinsics.json; pass the camera intrinsics with --intrinsics fx,fy,cx,cy"
            )
        intrinsics = (stored["fx"], stored["fy"], stored["cx"], stored["cy"])
    if "width" in stored and "height" in stored:
        width, height = int(stored["width"]), int(stored["height"])
    else:
        width, height = image_size(first_colour)
    fx, fy, cx, cy = (float(v) for v in intrinsics)
    return CameraModel(
        fx=fx,
        fy=fy,
        cx=cx,
        cy=cy,
        width=width,
        height=height,
        depth_scale=float(stored.get("depth_scale", TUM_DEPTH_SCALE)),
        camera_to_body=np.eye(4),
        distortion=read_distortion(json_path, stored.get("distortion"), "'distortion'"),
    )


def _standard_sources(folder: Path, *, pose_time_offset_s: float = 0.0) -> tuple[list[FrameSource], int]:
    """Frames of the rgb.txt/depth.txt/groundtruth.txt layout, and the count of listed frames left out.

    A frame is left out when its colour file is absent or, as the TUM association tools do, when no pose lies
    within the tolerance (the motion capture covers less time than the camera); a recording left with no frame
    at all is an error. Poses are interpolated to the frame's time plus pose_time_offset_s (the pose clock's lead).
    """
    rgb_index, depth_index = folder / "rgb.txt", folder / "depth.txt"
    listed = [
        (t, listed_path(folder, name, listed_in=rgb_index, what=f"colour image at t = {t}"))
        for t, name in _read_index_file(rgb_index)
    ]
    depth_entries = [
        (t, path)
        for t, name in _read_index_file(depth_index)
        if (path := listed_path(folder, name, listed_in=depth_index, what=f"depth image at t = {t}")).is_file()
    ]
    depth_times = np.array([t for t, _ in depth_entries])
    track = read_pose_file(folder / "groundtruth.txt")
    sources, skipped = [], 0
    for timestamp, colour in listed:
        if not colour.is_file():
            skipped += 1
            continue
        depth_at = nearest_within(depth_times, timestamp, tolerance_s=DEPTH_TOLERANCE_S)
        pose = track.at(timestamp + pose_time_offset_s, tolerance_s=POSE_TOLERANCE_S)
        if pose is None:
            skipped += 1
            continue
        depth = None if depth_at is None else depth_entries[depth_at][1]
        sources.append(FrameSource(timestamp=timestamp, colour=colour, depth=depth, body_to_world=pose))
    if not sources:
        raise RecordingError(
            rgb_index,
            f"lists {len(listed)} colour frames but none has both its image file and a pose within "
            f"{POSE_TOLERANCE_S} s in {track.path.name}",
        )
    return sources, skipped


def _files_by_index(folder: Path) -> dict[int, Path]:
    files: dict[int, Path] = {}
    for path in sorted(folder.iterdir()) if folder.is_dir() else []:
        match = _KEYFRAME_NAME.match(path.name)
        if match is None or not within(folder.parent, path, listed_in=path, what="the file").is_file():
            continue
        index = int(match.group(1))
        if index in files:
            raise RecordingError(path, f"has the same key-frame index {index} as {files[index].name}")
        files[index] = path
    return files


def _keyframe_sources(folder: Path) -> tuple[list[FrameSource], int]:
    """Frames of the key-frame layout, paired by index, and the count of poses whose colour file is absent."""
    pose_files = sorted(folder.glob("groundtruth*.txt"))
    if len(pose_files) != 1:
        found = ", ".join(p.name for p in pose_files) or "none"
        raise RecordingError(folder, f"needs exactly one groundtruth*.txt for its key-frames, found {found}")
    track = read_pose_file(pose_files[0], indexed=True)
    assert track.indices is not None  # an indexed pose file always carries its key-frame indices
    colours = _files_by_index(folder / "rgb")
    depths = _files_by_index(folder / "depth")
    if not colours:
        raise RecordingError(folder / "rgb", "holds no key-frame colour images named NNNN_*.png or NNNN_*.jpg")
    row_of = {int(index): row for row, index in enumerate(track.indices)}
    sources = []
    for index, colour in sorted(colours.items()):
        if index not in row_of:
            raise RecordingError(track.path, f"has no pose for key-frame {index} ({colour.name})")
        row = row_of[index]
        sources.append(
            FrameSource(
                timestamp=float(track.timestamps[row]),
                colour=colour,
                depth=depths.get(index),
                body_to_world=track.poses[row],
            )
        )
    return sources, len(row_of) - len(sources)


def read_tum(folder: Path, *, intrinsics: Intrinsics | None = None, pose_time_offset_s: float = 0.0) -> Recording:
    """Validate a TUM RGB-D folder (standard or key-frame layout) and index its frames.

    pose_time_offset_s: seconds added to each image timestamp before its pose is looked up (standard layout;
    key-frames are paired by index)."""
    if (folder / "rgb.txt").is_file():
        sources, skipped = _standard_sources(folder, pose_time_offset_s=pose_time_offset_s)
    else:
        sources, skipped = _keyframe_sources(folder)
    return Recording(
        path=folder,
        format="tum",
        name=folder.name,
        structure={"kind": "scene", "identifier": folder.name},
        camera=_camera(folder, intrinsics, sources[0].colour),
        skipped=skipped,
        ground_truth=read_ground_truth(folder),
        sources=tuple(sources),
    )
