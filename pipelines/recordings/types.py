"""The types every recording reader returns: a Recording (a validated folder or file) and what it is made of.

A folder recording (native, TUM) lists one FrameSource per frame and decodes its image files on demand; a
StreamedRecording (bags, RealSense, stereo, video) decodes its frames from one file as they are read.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.recordings.images import load_colour, load_depth, read_depth_png

Intrinsics = tuple[float, float, float, float]


@dataclass(frozen=True)
class FrameSource:
    """Where one frame's data lives: timestamp in seconds, colour and (optional) depth image paths,
    and the (4, 4) float64 body-to-world pose already matched to the frame; right: the stereo right image.

    A frame is decoded from its source alone (with the recording's camera), so the workers of a parallel ingest
    are each handed the sources of the frames they decode, not the whole recording."""

    timestamp: float
    colour: Path
    depth: Path | None
    body_to_world: np.ndarray
    right: Path | None = None

    def decode(self, index: int, *, camera: CameraModel, with_depth: bool = True) -> Frame:
        """The recording's frame `index`, decoded; RecordingError names any image that cannot be. with_depth:
        False leaves its depth None (for a caller that has it as millimetre_depth)."""
        colour = load_colour(self.colour, width=camera.width, height=camera.height)
        depth = None
        if self.depth is not None and with_depth:
            depth = load_depth(self.depth, width=camera.width, height=camera.height, depth_scale=camera.depth_scale)
        right = None
        if self.right is not None:
            right = load_colour(self.right, width=camera.width, height=camera.height)
        return Frame(
            index=index,
            timestamp=self.timestamp,
            colour=colour,
            depth=depth,
            body_to_world=self.body_to_world.copy(),
            right=right,
        )

    def millimetre_depth(self, *, camera: CameraModel) -> MillimetreDepth | None:
        """The frame's depth when its file is a 16-bit PNG in millimetres (depth_scale 1000), which is how a
        flight stores depth: such a file can be stored as it is. None otherwise."""
        if self.depth is None or camera.depth_scale != 1000.0 or self.depth.suffix.lower() != ".png":
            return None
        png, millimetres = read_depth_png(self.depth, width=camera.width, height=camera.height)
        return MillimetreDepth(png=png, millimetres=millimetres)


@dataclass(frozen=True)
class MillimetreDepth:
    """A frame's depth in the form a flight stores it: a 16-bit PNG's bytes and the (H, W) uint16 millimetres it
    holds (0 where missing), so that it can be stored as it is, neither encoded nor decoded again."""

    png: bytes
    millimetres: np.ndarray


@dataclass(frozen=True)
class Recording:
    """A validated recording folder.

    path: the folder. format: the name of its entry in pipelines.recordings.formats.FORMATS. name: the manifest's
    name, else the folder name. structure: {"kind", "identifier"} of the inspected structure. camera: intrinsics,
    size, depth scale and camera-to-body rig. skipped: index lines dropped because their image file is absent.
    ground_truth: the parsed ground_truth.json when the folder has one.
    """

    path: Path
    format: str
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
        for index in range(len(self.sources)):
            yield self.frame(index)

    def frame(self, index: int) -> Frame:
        """Decode frame `index` alone (FrameSource.decode)."""
        return self.sources[index].decode(index, camera=self.camera)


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

    A first pass over the file indexes it (timestamps, poses, calibration, never the image payloads kept) and
    frames() decodes in a second pass, one frame at a time, so memory stays flat however long the recording is.
    planned: the number of frames frames() yields. warnings: one line per problem that dropped or degraded
    frames (their count is in `skipped`), e.g. a clock jump or frames without a pose. topics: the topic (or
    stream) read for each role ('colour', 'depth', 'right', 'camera_info', 'pose'; None where there is none).
    """

    planned: int = 0
    warnings: tuple[str, ...] = ()
    topics: dict[str, str | None] = field(default_factory=dict)
    reader: Callable[[], Iterator[Frame]] = field(kw_only=True, repr=False)

    @property
    def frame_count(self) -> int:
        return self.planned

    def frames(self) -> Iterator[Frame]:
        """Decode the frames in order; RecordingError names any message that cannot be decoded."""
        return self.reader()
