"""Reading recordings from folders: IIW's native flight format and TUM RGB-D (docs/flight-format.md).

This package is the only part of the pipelines that opens files. `open_recording` validates a folder
completely without decoding its images; `Recording.frames()` then decodes them one at a time.
"""

from __future__ import annotations

import json
import numbers
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.recordings.images import load_colour, load_depth

Intrinsics = tuple[float, float, float, float]
DEFECT_KINDS = ("crack", "scratch", "paint-chip")


@dataclass(frozen=True)
class FrameSource:
    """Where one frame's data lives: timestamp in seconds, colour and (optional) depth image paths,
    and the (4, 4) float64 body-to-world pose already matched to the frame; right: the stereo right image."""

    timestamp: float
    colour: Path
    depth: Path | None
    body_to_world: np.ndarray
    right: Path | None = None


@dataclass(frozen=True)
class Recording:
    """A validated recording folder.

    path: the folder. format: 'native' or 'tum'. name: the manifest's name, else the folder name.
    structure: {"kind", "identifier"} of the inspected structure. camera: intrinsics, size, depth scale
    and camera-to-body rig. skipped: index lines dropped because their image file is absent.
    ground_truth: the parsed ground_truth.json when the folder has one.
    """

    path: Path
    format: Literal["native", "tum"]
    name: str
    structure: dict
    camera: CameraModel
    skipped: int
    ground_truth: dict | None
    sources: tuple[FrameSource, ...] = field(repr=False)

    @property
    def frame_count(self) -> int:
        return len(self.sources)

    def frames(self) -> Iterator[Frame]:
        """Decode the frames in order; raises RecordingError naming any image that cannot be decoded."""
        camera = self.camera
        for index, source in enumerate(self.sources):
            colour = load_colour(source.colour, width=camera.width, height=camera.height)
            depth = None
            if source.depth is not None:
                depth = load_depth(
                    source.depth, width=camera.width, height=camera.height, depth_scale=camera.depth_scale
                )
            right = None
            if source.right is not None:
                right = load_colour(source.right, width=camera.width, height=camera.height)
            yield Frame(
                index=index,
                timestamp=source.timestamp,
                colour=colour,
                depth=depth,
                body_to_world=source.body_to_world.copy(),
                right=right,
            )


def detect_format(path: Path) -> Literal["native", "tum"]:
    """'native' for a folder with manifest.json; 'tum' for rgb.txt + depth.txt, or rgb/ + depth/ +
    groundtruth*.txt (the key-frame variant); RecordingError saying what was looked for otherwise."""
    if (path / "manifest.json").is_file():
        return "native"
    if (path / "rgb.txt").is_file() and (path / "depth.txt").is_file():
        return "tum"
    if (path / "rgb").is_dir() and (path / "depth").is_dir() and any(path.glob("groundtruth*.txt")):
        return "tum"
    raise RecordingError(
        path,
        "is not a recognisable recording: expected manifest.json (native flight), rgb.txt and depth.txt "
        "(TUM RGB-D), or rgb/, depth/ and a groundtruth*.txt file (TUM key-frames); pass the format "
        "explicitly if the folder is one of these",
    )


def open_recording(
    path: str | Path,
    *,
    format: Literal["auto", "native", "tum", "rosbag", "realsense", "stereo", "video"] = "auto",
    intrinsics: Intrinsics | None = None,
    options=None,
    pose_time_offset_s: float = 0.0,
) -> Recording:
    """Open and validate the recording at `path` (a folder, or a bag or video file).

    format: 'auto' (guess from the path), 'native', 'tum', 'rosbag', 'realsense', 'stereo' or 'video'.
    intrinsics: (fx, fy, cx, cy) in pixels; overrides the recording's own intrinsics. A TUM folder
    without intrinsics.json needs it.
    options: a pipelines.recordings.streamed.RecordingOptions (topics, rig, calibration) for the file formats.
    pose_time_offset_s: native and TUM folders: seconds the pose clock runs ahead of the image clock; each frame
    takes the pose interpolated at its timestamp plus this.
    """
    # The readers build Recording and FrameSource, so they import this package; importing them here,
    # once it is initialised, avoids a cycle.
    from iiw.pipelines.recordings.dispatch import STREAMED_FORMATS, detect_streamed_format, open_streamed
    from iiw.pipelines.recordings.native import read_native
    from iiw.pipelines.recordings.tum import read_tum

    folder = Path(path)
    if not folder.exists():
        raise RecordingError(folder, "does not exist")
    if format in STREAMED_FORMATS or (format == "auto" and detect_streamed_format(folder)):
        if intrinsics is not None:
            intrinsics = _checked_intrinsics(folder, intrinsics)
        return open_streamed(folder, format=format, intrinsics=intrinsics, options=options)
    if not folder.is_dir():
        raise RecordingError(folder, "is not a folder, a ROS or RealSense bag, or a video file (.mp4, .avi, ...)")
    if not any(folder.iterdir()):
        raise RecordingError(folder, "is empty")
    if intrinsics is not None:
        intrinsics = _checked_intrinsics(folder, intrinsics)
    if format == "auto":
        format = detect_format(folder)
    if format == "native":
        return read_native(folder, intrinsics=intrinsics, pose_time_offset_s=pose_time_offset_s)
    if format == "tum":
        return read_tum(folder, intrinsics=intrinsics, pose_time_offset_s=pose_time_offset_s)
    raise RecordingError(
        folder, f"unknown format {format!r}; expected 'auto', 'native', 'tum', {', '.join(map(repr, STREAMED_FORMATS))}"
    )


def is_number(value: object) -> bool:
    """True for a finite int or float that is not a bool (JSON true/false are not numbers here)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and bool(np.isfinite(value))


def read_json_object(path: Path) -> dict:
    """The JSON object stored at `path`; RecordingError if it is unreadable, not JSON or not an object."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as error:
        raise RecordingError(path, f"cannot be read as text ({error})") from error
    except json.JSONDecodeError as error:
        raise RecordingError(path, f"is not valid JSON: {error.msg} at line {error.lineno}") from None
    if not isinstance(data, dict):
        raise RecordingError(path, f"must hold a JSON object, not {type(data).__name__}")
    return data


def read_ground_truth(folder: Path) -> dict | None:
    """The folder's ground_truth.json (docs/flight-format.md), checked for a defect list, or None if absent."""
    path = folder / "ground_truth.json"
    if not path.is_file():
        return None
    data = read_json_object(path)
    defects = data.get("defects")
    if not isinstance(defects, list):
        raise RecordingError(path, "must have a 'defects' list")
    for number, defect in enumerate(defects):
        if not isinstance(defect, dict):
            raise RecordingError(path, f"defect {number} is not an object")
        if defect.get("kind") not in DEFECT_KINDS:
            raise RecordingError(path, f"defect {number} has kind {defect.get('kind')!r}, not one of {DEFECT_KINDS}")
        position = defect.get("position")
        if not (isinstance(position, list) and len(position) == 3 and all(is_number(v) for v in position)):
            raise RecordingError(path, f"defect {number} 'position' must be [x, y, z] in metres, not {position!r}")
    return data


def _checked_intrinsics(folder: Path, intrinsics: Intrinsics) -> Intrinsics:
    values = tuple(intrinsics)
    if len(values) != 4 or not all(is_number(v) for v in values):
        raise RecordingError(folder, f"intrinsics must be four numbers fx,fy,cx,cy, not {intrinsics!r}")
    if values[0] <= 0 or values[1] <= 0:
        raise RecordingError(folder, f"intrinsics fx and fy must be positive, not {values[0]} and {values[1]}")
    return tuple(float(v) for v in values)


__all__ = [
    "FrameSource",
    "Intrinsics",
    "Recording",
    "detect_format",
    "is_number",
    "open_recording",
    "read_ground_truth",
    "read_json_object",
]
