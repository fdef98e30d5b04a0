"""The types that flow through the pipelines: a camera model and the frames of a recording."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from iiw.pipelines.errors import ParameterError

# What a camera model may hold, wherever its numbers come from (a recording's files, a request, a live vehicle):
# far past any real camera, and small enough that no projection through it overflows a float or an int.
MAX_FOCAL_PX = 1e6
MAX_PRINCIPAL_POINT_PX = 1e6
MAX_IMAGE_SIDE_PX = 65_535
MAX_DISTORTION_COEFFICIENT = 1e4
MAX_RIG_OFFSET_M = 100.0  # camera to body, and right camera to left
DEPTH_SCALE_RANGE = (1e-3, 1e6)  # raw depth units per metre
# A pose's position: 10,000 km from the world origin holds an Earth-centred frame; further is not a place.
MAX_POSITION_M = 1e7


def _check_intrinsics(what: str, fx: float, fy: float, cx: float, cy: float, distortion: tuple[float, ...]) -> None:
    for name, value in (("fx", fx), ("fy", fy)):
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and 0 < value <= MAX_FOCAL_PX):
            raise ParameterError(f"{what} {name} must be a focal length in (0, {MAX_FOCAL_PX:g}] pixels, not {value!r}")
    for name, value in (("cx", cx), ("cy", cy)):
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and abs(value) <= MAX_PRINCIPAL_POINT_PX):
            raise ParameterError(f"{what} {name} must be within {MAX_PRINCIPAL_POINT_PX:g} pixels, not {value!r}")
    if not all(math.isfinite(k) and abs(k) <= MAX_DISTORTION_COEFFICIENT for k in distortion):
        raise ParameterError(
            f"{what} distortion coefficients must be finite and within {MAX_DISTORTION_COEFFICIENT:g}, "
            f"not {list(distortion)!r}"
        )


def _check_rigid_offset(what: str, transform: np.ndarray) -> None:
    """ParameterError unless the (4, 4) `transform` is finite and moves points at most MAX_RIG_OFFSET_M along
    each axis."""
    transform = np.asarray(transform, dtype=np.float64)
    if transform.shape != (4, 4) or not np.all(np.isfinite(transform)):
        raise ParameterError(f"{what} must be a 4x4 matrix of finite numbers")
    if np.any(np.abs(transform[:3, 3]) > MAX_RIG_OFFSET_M):
        raise ParameterError(
            f"{what}'s translation {transform[:3, 3].tolist()!r} is more than {MAX_RIG_OFFSET_M:g} m along an axis"
        )


def check_position(what: str, position: np.ndarray) -> None:
    """ParameterError unless the (3,) `position` (metres) is finite and within MAX_POSITION_M of the origin."""
    if not (np.all(np.isfinite(position)) and np.all(np.abs(position) <= MAX_POSITION_M)):
        raise ParameterError(
            f"{what} {np.asarray(position).tolist()!r} is not a place: each coordinate must be within "
            f"{MAX_POSITION_M:g} m of the world origin"
        )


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

    def __post_init__(self) -> None:
        _check_intrinsics("right camera", self.fx, self.fy, self.cx, self.cy, self.distortion)
        if not (math.isfinite(self.baseline_m) and 0 < self.baseline_m <= MAX_RIG_OFFSET_M):
            raise ParameterError(
                f"right camera baseline_m must be in (0, {MAX_RIG_OFFSET_M:g}] metres, not {self.baseline_m!r}"
            )
        if self.right_from_left is not None:
            _check_rigid_offset("right camera right_from_left", self.right_from_left)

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

    def __post_init__(self) -> None:
        _check_intrinsics("camera", self.fx, self.fy, self.cx, self.cy, self.distortion)
        for name, value in (("width", self.width), ("height", self.height)):
            if not 0 < value <= MAX_IMAGE_SIDE_PX:
                raise ParameterError(f"camera {name} must be 1-{MAX_IMAGE_SIDE_PX} pixels, not {value!r}")
        low, high = DEPTH_SCALE_RANGE
        if not (math.isfinite(self.depth_scale) and low <= self.depth_scale <= high):
            raise ParameterError(
                f"camera depth_scale must be {low:g}-{high:g} raw units per metre, not {self.depth_scale!r}"
            )
        _check_rigid_offset("camera camera_to_body", self.camera_to_body)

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
