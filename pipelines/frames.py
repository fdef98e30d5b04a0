"""The types that flow through the pipelines: a camera model and the frames of a recording."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class StereoCalibration:
    """The right camera of a stereo pair, relative to the left (colour) camera that CameraModel describes.

    fx, fy, cx, cy: right intrinsics in pixels; distortion: its OpenCV coefficients (k1 k2 p1 p2 [k3 ...]),
    () for none. baseline_m: distance between the two optical centres, metres. right_from_left: (4, 4)
    rigid transform taking left-camera points into the right camera frame; None means the ideal rig, the
    right camera baseline_m along the left camera's +x with the same orientation.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float
    distortion: tuple[float, ...] = ()
    right_from_left: np.ndarray | None = None

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix of the right camera."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def extrinsics(self) -> np.ndarray:
        """(4, 4) float64 right_from_left, the ideal rig's when none was given."""
        if self.right_from_left is not None:
            return np.asarray(self.right_from_left, dtype=np.float64)
        transform = np.eye(4)
        transform[0, 3] = -self.baseline_m
        return transform


@dataclass(frozen=True)
class CameraModel:
    """A pinhole RGB-D camera rigidly mounted on the vehicle body.

    fx, fy, cx, cy: intrinsics in pixels. width, height: image size in pixels.
    depth_scale: raw depth units per metre (1000 for millimetre PNGs, 5000 for TUM).
    camera_to_body: (4, 4) float64 rigid transform taking camera-frame points (x right, y down,
    z forward, metres) into the vehicle body frame.
    distortion: OpenCV distortion coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6]]) of the colour image, () for an
    ideal pinhole. Depth images are registered to the colour image, so the same model applies to them.
    right: the right camera of a stereo rig, None for a single camera.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    depth_scale: float = 1000.0
    camera_to_body: np.ndarray = field(default_factory=lambda: np.eye(4))
    distortion: tuple[float, ...] = ()
    right: StereoCalibration | None = None

    @property
    def distortion_array(self) -> np.ndarray:
        """(N,) float64 OpenCV distortion coefficients; (0,) for an ideal pinhole."""
        return np.asarray(self.distortion, dtype=np.float64)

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
    right: (H, W, 3) uint8 RGB right image of a rectified stereo pair whose left image is `colour`, or None
    for a mono recording (stereo filters need it).
    """

    index: int
    timestamp: float
    colour: np.ndarray
    depth: np.ndarray | None
    body_to_world: np.ndarray
    right: np.ndarray | None = None

    def camera_to_world(self, camera: CameraModel) -> np.ndarray:
        """(4, 4) float64 pose of the camera in the world: body_to_world @ camera_to_body."""
        return self.body_to_world @ camera.camera_to_body
