"""Recordings read message by message from one file (ROS bags, RealSense, video, stereo), and the options they take.

A folder recording lists image files; a streamed one is indexed by a first pass over the file (timestamps, poses,
calibration, never the image payloads kept) and decoded in a second pass, one frame at a time, so memory stays
flat however long the recording is.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from iiw.pipelines.frames import Frame
from iiw.pipelines.recordings import Recording

# Frames further apart than this in a recording's own clock are reported as a clock jump (warning, not an error).
CLOCK_JUMP_S = 2.0


@dataclass(frozen=True)
class RecordingOptions:
    """What a file recording cannot say about itself.

    colour_topic, depth_topic, right_topic, camera_info_topic, pose_topic: ROS topic names; None picks the only
    candidate (or the ACIS / RealSense convention) and names the candidates when there is more than one.
    body_frame: tf frame of the vehicle body, the child of the pose (default: the pose message's own child frame,
    else 'base_link'). camera_to_body: (4, 4) rigid transform overriding the rig found in tf; with neither the pose
    is taken as the camera's own. calibration: stereo calibration file (OpenCV YAML/JSON or KITTI calib.txt).
    depth_scale: raw depth units per metre for 16-bit depth whose recording does not state it.
    """

    colour_topic: str | None = None
    depth_topic: str | None = None
    right_topic: str | None = None
    camera_info_topic: str | None = None
    pose_topic: str | None = None
    body_frame: str | None = None
    camera_to_body: np.ndarray | None = None
    calibration: str | None = None
    depth_scale: float | None = None


@dataclass(frozen=True)
class StreamedRecording(Recording):
    """A Recording whose frames are decoded from one file as they are read.

    planned: the number of frames frames() yields. warnings: one line per problem that dropped or degraded
    frames (their count is in `skipped`), e.g. a clock jump or frames without a pose. topics: the topic (or
    stream) read for each role ('colour', 'depth', 'right', 'camera_info', 'pose'; None where there is none).
    """

    planned: int = 0
    warnings: tuple[str, ...] = ()
    topics: dict[str, str | None] = field(default_factory=dict)
    reader: Callable[[], Iterator[Frame]] | None = field(default=None, repr=False)

    @property
    def frame_count(self) -> int:
        return self.planned

    def frames(self) -> Iterator[Frame]:
        """Decode the frames in order; RecordingError names any message that cannot be decoded."""
        return self.reader()


def clock_warnings(timestamps: list[float], *, what: str) -> tuple[list[int], list[str]]:
    """Indices of `timestamps` (seconds, in recording order) to keep, and warnings for the clock's faults.

    A stamp not later than the last kept one (the clock stepped back, or a duplicate) is dropped; a forward step
    longer than CLOCK_JUMP_S is kept but reported.
    """
    kept: list[int] = []
    backwards = 0
    jumps: list[str] = []
    for index, stamp in enumerate(timestamps):
        if kept and stamp <= timestamps[kept[-1]]:
            backwards += 1
            continue
        if kept and stamp - timestamps[kept[-1]] > CLOCK_JUMP_S:
            jumps.append(f"{what}: clock jumps forward {stamp - timestamps[kept[-1]]:.2f} s at message {index}")
        kept.append(index)
    warnings = list(jumps)
    if backwards:
        warnings.append(f"{what}: skipped {backwards} message(s) whose timestamp steps back or repeats")
    return kept, warnings
