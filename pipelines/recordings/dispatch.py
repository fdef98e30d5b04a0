"""Which reader opens a recording that is not a native or TUM folder: ROS bags, RealSense, stereo, video."""

from __future__ import annotations

from pathlib import Path

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.recordings import Intrinsics
from iiw.pipelines.recordings.streamed import RecordingOptions, StreamedRecording

STREAMED_FORMATS = ("rosbag", "realsense", "stereo", "video")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mpg", ".mpeg")


def detect_streamed_format(path: Path) -> str | None:
    """The streamed format `path` looks like, or None (then it may be a native or TUM folder)."""
    from iiw.pipelines.recordings.bagfile import bag_kind
    from iiw.pipelines.recordings.stereo import is_stereo_folder

    if path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES:
        return "video"
    if path.is_dir() and is_stereo_folder(path):
        return "stereo"
    kind = bag_kind(path)
    if kind is None:
        return None
    if kind == "db3" or path.name.endswith(".db3") or _has_realsense_topics(path):
        return "realsense"
    return "rosbag"


def _has_realsense_topics(path: Path) -> bool:
    from iiw.pipelines.recordings.bagfile import open_bag
    from iiw.pipelines.recordings.realsense import is_realsense

    with open_bag(path) as source:
        return is_realsense(source.topics)


def open_streamed(
    path: Path, *, format: str, intrinsics: Intrinsics | None, options: RecordingOptions | None
) -> StreamedRecording:
    """Open `path` with the reader for `format` ('auto' guesses it); RecordingError if it is none of them."""
    options = options or RecordingOptions()
    if format == "auto":
        format = detect_streamed_format(path)
        if format is None:
            raise RecordingError(path, "is not a recognisable recording")
    if format == "rosbag":
        from iiw.pipelines.recordings.rosbag import read_rosbag

        return read_rosbag(path, intrinsics=intrinsics, options=options)
    if format == "realsense":
        from iiw.pipelines.recordings.realsense import read_realsense

        return read_realsense(path, intrinsics=intrinsics, options=options)
    if format == "video":
        from iiw.pipelines.recordings.video import read_video

        return read_video(path, intrinsics=intrinsics)
    if format == "stereo":
        from iiw.pipelines.recordings.stereo import read_stereo

        return read_stereo(path, intrinsics=intrinsics, options=options)
    raise RecordingError(path, f"unknown format {format!r}")
