"""The recording formats, in one table: each name with how it is recognised, read and written.

Everything that lists formats (open_recording, the `iiw` command's --format choices and help, the docs-facing
descriptions) reads FORMATS; adding a format is one reader, one writer and one entry here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from iiw.pipelines.errors import ParameterError, RecordingError
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.recordings import bagfile, file_writers, native, realsense, rosbag, stereo, tum, video, writers
from iiw.pipelines.recordings.metadata import is_number
from iiw.pipelines.recordings.types import Intrinsics, Recording, RecordingOptions
from iiw.pipelines.recordings.writers import Progress

AUTO = "auto"
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mpg", ".mpeg")

# open(path, intrinsics=, options=, pose_time_offset_s=) -> Recording; intrinsics already checked.
Opener = Callable[..., Recording]
# write(out, name=, structure=, camera=, frames=, ground_truth=, progress=) -> the path written. name, structure
# and ground_truth are the flight's; only the folder formats have a place for them, the others leave them out.
Writer = Callable[..., Path]


@dataclass(frozen=True)
class RecordingFormat:
    """One recording format.

    name: what --format and Recording.format call it. description: a few words for help text and errors.
    sniff(path) -> bool: True when `path` looks like this format (FORMATS is tried in order, first match wins).
    open: reads and validates the recording at a path. layouts: the ways to write one (name -> writer).
    """

    name: str
    description: str
    sniff: Callable[[Path], bool]
    open: Opener
    layouts: dict[str, Writer] = field(default_factory=dict)


def _is_video(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES


def _is_stereo(path: Path) -> bool:
    return path.is_dir() and stereo.is_stereo_folder(path)


def _is_realsense(path: Path) -> bool:
    kind = bagfile.bag_kind(path)
    if kind is None:
        return False
    if kind == "db3" or path.name.endswith(".db3"):
        return True
    with bagfile.open_bag(path) as source:
        return realsense.is_realsense(source.topics)


def _is_bag(path: Path) -> bool:
    return bagfile.bag_kind(path) is not None


def _is_native(path: Path) -> bool:
    return (path / "manifest.json").is_file()


def _is_tum(path: Path) -> bool:
    if (path / "rgb.txt").is_file() and (path / "depth.txt").is_file():
        return True
    return (path / "rgb").is_dir() and (path / "depth").is_dir() and any(path.glob("groundtruth*.txt"))


def _folder(path: Path) -> Path:
    """`path` if it is a non-empty folder; RecordingError otherwise."""
    if not path.is_dir():
        raise RecordingError(
            path, f"is not a folder, a ROS or RealSense bag, or a video file ({', '.join(VIDEO_SUFFIXES[:2])}, ...)"
        )
    if not any(path.iterdir()):
        raise RecordingError(path, "is empty")
    return path


def _open_native(path: Path, *, intrinsics, options, pose_time_offset_s) -> Recording:
    return native.read_native(_folder(path), intrinsics=intrinsics, pose_time_offset_s=pose_time_offset_s)


def _open_tum(path: Path, *, intrinsics, options, pose_time_offset_s) -> Recording:
    return tum.read_tum(_folder(path), intrinsics=intrinsics, pose_time_offset_s=pose_time_offset_s)


def _open_rosbag(path: Path, *, intrinsics, options, pose_time_offset_s) -> Recording:
    return rosbag.read_rosbag(path, intrinsics=intrinsics, options=options)


def _open_realsense(path: Path, *, intrinsics, options, pose_time_offset_s) -> Recording:
    return realsense.read_realsense(path, intrinsics=intrinsics, options=options)


def _open_stereo(path: Path, *, intrinsics, options, pose_time_offset_s) -> Recording:
    return stereo.read_stereo(path, intrinsics=intrinsics, options=options)


def _open_video(path: Path, *, intrinsics, options, pose_time_offset_s) -> Recording:
    return video.read_video(path, intrinsics=intrinsics)


def _write_native(out: Path, *, name, structure, camera, frames, ground_truth, progress) -> Path:
    return writers.write_native(
        out,
        name=name,
        structure=structure,
        camera=camera,
        frames=frames,
        ground_truth=ground_truth,
        progress=progress,
    )


def _write_tum(out: Path, *, name, structure, camera, frames, ground_truth, progress) -> Path:
    return writers.write_tum(out, camera=camera, frames=frames, ground_truth=ground_truth, progress=progress)


def _ros_bag_writer(version: int, storage: str = "sqlite3") -> Writer:
    def write(out: Path, *, name, structure, camera, frames, ground_truth, progress) -> Path:
        return file_writers.write_ros_bag(
            out, camera=camera, frames=frames, version=version, storage=storage, progress=progress
        )

    return write


def _realsense_writer(layout: str) -> Writer:
    def write(out: Path, *, name, structure, camera, frames, ground_truth, progress) -> Path:
        return file_writers.write_realsense(out, camera=camera, frames=frames, layout=layout, progress=progress)

    return write


def _write_stereo(out: Path, *, name, structure, camera, frames, ground_truth, progress) -> Path:
    return file_writers.write_stereo(out, camera=camera, frames=frames, progress=progress)


def _write_video(out: Path, *, name, structure, camera, frames, ground_truth, progress) -> Path:
    return file_writers.write_video(out, frames=frames, progress=progress)


# In sniffing order, first match wins: RealSense before the ROS bags it is one of.
FORMATS: dict[str, RecordingFormat] = {
    entry.name: entry
    for entry in (
        RecordingFormat("native", "native flight folder", _is_native, _open_native, {"native": _write_native}),
        RecordingFormat("tum", "TUM RGB-D folder", _is_tum, _open_tum, {"tum": _write_tum}),
        RecordingFormat(
            "realsense",
            "RealSense bag",
            _is_realsense,
            _open_realsense,
            {"realsense-bag": _realsense_writer("bag"), "realsense-db3": _realsense_writer("db3")},
        ),
        RecordingFormat(
            "rosbag",
            "ROS bag",
            _is_bag,
            _open_rosbag,
            {"ros1": _ros_bag_writer(1), "ros2": _ros_bag_writer(2), "ros2-mcap": _ros_bag_writer(2, "mcap")},
        ),
        RecordingFormat("stereo", "stereo folder", _is_stereo, _open_stereo, {"stereo": _write_stereo}),
        RecordingFormat("video", "video file", _is_video, _open_video, {"video": _write_video}),
    )
}
FORMAT_CHOICES = (AUTO, *FORMATS)  # what --format takes when reading
LAYOUTS: dict[str, Writer] = {layout: writer for entry in FORMATS.values() for layout, writer in entry.layouts.items()}


def describe_formats() -> str:
    """The formats in words, for help text: 'native flight folder, TUM RGB-D folder, ...'."""
    return ", ".join(entry.description for entry in FORMATS.values())


def detect_format(path: Path) -> str:
    """The name of the first format whose sniff accepts `path`; RecordingError saying what was looked for."""
    for entry in FORMATS.values():
        if entry.sniff(path):
            return entry.name
    _folder(path)
    raise RecordingError(
        path,
        "is not a recognisable recording: expected manifest.json (native flight), rgb.txt and depth.txt "
        "(TUM RGB-D), or rgb/, depth/ and a groundtruth*.txt file (TUM key-frames); pass the format "
        "explicitly if the folder is one of these",
    )


def open_recording(
    path: str | Path,
    *,
    format: str = AUTO,
    intrinsics: Intrinsics | None = None,
    options: RecordingOptions | None = None,
    pose_time_offset_s: float = 0.0,
) -> Recording:
    """Open and validate the recording at `path` (a folder, or a bag or video file).

    format: 'auto' (guess from the path) or a name in FORMATS.
    intrinsics: (fx, fy, cx, cy) in pixels; overrides the recording's own intrinsics. A TUM folder
    without intrinsics.json needs it.
    options: RecordingOptions (topics, rig, calibration) for the file formats.
    pose_time_offset_s: native and TUM folders: seconds the pose clock runs ahead of the image clock; each frame
    takes the pose interpolated at its timestamp plus this.
    """
    path = Path(path)
    if not path.exists():
        raise RecordingError(path, "does not exist")
    if format != AUTO and format not in FORMATS:
        raise RecordingError(path, f"unknown format {format!r}; expected {', '.join(map(repr, FORMAT_CHOICES))}")
    entry = FORMATS[detect_format(path) if format == AUTO else format]
    if intrinsics is not None:
        intrinsics = _checked_intrinsics(path, intrinsics)
    try:
        return entry.open(
            path, intrinsics=intrinsics, options=options or RecordingOptions(), pose_time_offset_s=pose_time_offset_s
        )
    except ParameterError as error:
        # A camera model out of pipelines.frames' bounds, from the recording's own calibration: name the recording.
        raise RecordingError(path, str(error)) from None


def write_recording(
    out: Path,
    *,
    layout: str,
    camera: CameraModel,
    frames: Iterable[Frame],
    name: str | None = None,
    structure: dict | None = None,
    ground_truth: dict | None = None,
    progress: Progress | None = None,
) -> Path:
    """Write `frames` at `out` in one of LAYOUTS; returns the file or folder made.

    name, structure: the flight's (the native layout needs them); ground_truth: kept by the native and TUM
    layouts. progress, if given, is called after each frame with the number written so far.
    """
    writer = LAYOUTS.get(layout)
    if writer is None:
        raise RecordingError(out, f"unknown layout {layout!r}; expected one of {', '.join(LAYOUTS)}")
    return writer(
        Path(out),
        name=name,
        structure=structure,
        camera=camera,
        frames=frames,
        ground_truth=ground_truth,
        progress=progress,
    )


def _checked_intrinsics(path: Path, intrinsics: Intrinsics) -> Intrinsics:
    values = tuple(intrinsics)
    if len(values) != 4 or not all(is_number(v) for v in values):
        raise RecordingError(path, f"intrinsics must be four numbers fx,fy,cx,cy, not {intrinsics!r}")
    if values[0] <= 0 or values[1] <= 0:
        raise RecordingError(path, f"intrinsics fx and fy must be positive, not {values[0]} and {values[1]}")
    fx, fy, cx, cy = (float(v) for v in values)
    return fx, fy, cx, cy
