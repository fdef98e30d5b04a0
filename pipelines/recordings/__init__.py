"""Reading and writing recordings: folders (IIW's native flight format, TUM RGB-D) and files (ROS and RealSense
bags, stereo folders, video), listed once in `formats.FORMATS` (docs/flight-format.md).

This package is the only part of the pipelines that opens files. `open_recording` validates a recording
completely without decoding its images; `Recording.frames()` then decodes them one at a time.
"""

from iiw.pipelines.recordings.formats import FORMATS, RecordingFormat, detect_format, open_recording, write_recording
from iiw.pipelines.recordings.types import FrameSource, Intrinsics, Recording, RecordingOptions, StreamedRecording

__all__ = [
    "FORMATS",
    "FrameSource",
    "Intrinsics",
    "Recording",
    "RecordingFormat",
    "RecordingOptions",
    "StreamedRecording",
    "detect_format",
    "open_recording",
    "write_recording",
]
