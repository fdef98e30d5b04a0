"""Video files (mp4, avi, mkv, ... whatever OpenCV's FFmpeg decodes) for monoscopic review.

A video has colour only: frames get no depth and the identity pose, so detections are stored and reviewed on the
frames but not placed in 3D (no findings are fused). Intrinsics, if not given, are a nominal 60 degree lens, only
used to draw the frames.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.recordings.types import Intrinsics, StreamedRecording

DEFAULT_FPS = 30.0
NOMINAL_FIELD_OF_VIEW_DEG = 60.0


def _capture(path: Path) -> cv2.VideoCapture:
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        capture.release()
        raise RecordingError(path, "cannot be opened as a video (not a video, an unknown codec, or truncated)")
    return capture


def read_video(path: Path, *, intrinsics: Intrinsics | None = None) -> StreamedRecording:
    """Validate a video file by reading its frame headers; frames() then decodes one frame at a time."""
    capture = _capture(path)
    try:
        fps = capture.get(cv2.CAP_PROP_FPS)
        ok, first = capture.read()
        if not ok or first is None:
            raise RecordingError(path, "holds no decodable video frame")
        count = 1
        while capture.grab():
            count += 1
    finally:
        capture.release()
    if not (math.isfinite(fps) and fps > 0):
        fps = DEFAULT_FPS
    height, width = first.shape[:2]
    focal = width / (2.0 * math.tan(math.radians(NOMINAL_FIELD_OF_VIEW_DEG) / 2.0))
    fx, fy, cx, cy = intrinsics or (focal, focal, (width - 1) / 2.0, (height - 1) / 2.0)
    camera = CameraModel(fx=float(fx), fy=float(fy), cx=float(cx), cy=float(cy), width=width, height=height)
    return StreamedRecording(
        path=path,
        format="video",
        name=path.stem,
        structure={"kind": "scene", "identifier": path.stem},
        camera=camera,
        skipped=0,
        ground_truth=None,
        sources=(),
        planned=count,
        warnings=("video: no depth and no pose, so detections are not placed in 3D",),
        reader=lambda: _frames(path, count=count, fps=fps, size=(width, height)),
    )


def _frames(path: Path, *, count: int, fps: float, size: tuple[int, int]) -> Iterator[Frame]:
    capture = _capture(path)
    try:
        for index in range(count):
            ok, image = capture.read()
            if not ok or image is None:
                raise RecordingError(path, f"frame {index} of {count} cannot be decoded (changed or corrupt file)")
            if (image.shape[1], image.shape[0]) != size:
                found = f"{image.shape[1]}x{image.shape[0]}"
                raise RecordingError(path, f"frame {index} is {found}, not {size[0]}x{size[1]}")
            yield Frame(
                index=index,
                timestamp=round(index / fps, 6),
                colour=cv2.cvtColor(image, cv2.COLOR_BGR2RGB),
                depth=None,
                body_to_world=np.eye(4),
            )
    finally:
        capture.release()
