"""The types that flow through the pipelines: a camera model and the frames of a recording."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class CameraModel:
    """A pinhole RGB-D camera rigidly mounted on the vehicle body.

    fx, fy, cx, cy: intrinsics in pixels. width, height: image size in pixels.
    depth_scale: raw depth units per metre (1000 for millimetre PNGs, 5000 for TUM).
    camera_to_body: (4, 4) float64 rigid transform taking camera-frame points (x right, y down,
    z forward, metres) into the vehicle body frame.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    depth_scale: float = 1000.0
    camera_to_body: np.ndarray = field(default_factory=lambda: np.eye(4))

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Frame:
    """One synchronised sample of a recording.

    index: position in the recording, from 0. timestamp: seconds.
    colour: (H, W, 3) uint8 RGB. depth: (H, W) float32 metres registered to colour, 0 where missing,
    or None for a recording without depth. body_to_world: (4, 4) float64 pose of the body in the world.
    """

    index: int
    timestamp: float
    colour: np.ndarray
    depth: np.ndarray | None
    body_to_world: np.ndarray

    def camera_to_world(self, camera: CameraModel) -> np.ndarray:
        """(4, 4) float64 pose of the camera in the world: body_to_world @ camera_to_body."""
        return self.body_to_world @ camera.camera_to_body
