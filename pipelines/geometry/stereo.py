"""Depth from a calibrated stereo pair: rectification from the calibration, disparity by OpenCV's semi-global
(SGBM) or block matcher (BM), and depth z = f B / d mapped back onto the left (colour) camera's own pixels, so
that a stereo-only recording is located exactly as an RGB-D one (depth registered to colour, 0 where missing).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import CameraModel, StereoCalibration
from iiw.pipelines.params import slider


class StereoParams(BaseModel):
    """Parameters of stereo matching."""

    model_config = ConfigDict(extra="forbid")

    matcher: Literal["sgbm", "bm"] = Field(
        "bm",
        description="'bm': block matching, which leaves textureless areas empty rather than guessing (the default: "
        "painted skins have little texture, and a robust surface fit fills the gaps); 'sgbm': semi-global "
        "matching, dense and smooth where there is texture",
    )
    min_disparity_px: int = slider(0, ge=0, le=256, step=1, unit="px", help="Smallest disparity searched")
    disparities_px: int = slider(
        128,
        ge=16,
        le=512,
        step=16,
        unit="px",
        help="Disparity search range (a multiple of 16); the nearest depth seen is f B / (min + range)",
    )
    block_size_px: int = slider(15, ge=5, le=31, step=2, unit="px", help="Matching window (odd)")
    uniqueness_percent: int = slider(
        10, ge=0, le=50, step=1, unit="%", help="The best match must beat the second best by this margin"
    )
    speckle_window_px: int = slider(
        100, ge=0, le=1000, step=10, unit="px", help="Disparity blobs smaller than this are removed (0: off)"
    )
    speckle_range_px: int = slider(2, ge=0, le=16, step=1, unit="px", help="Disparity spread within one blob")
    left_right_max_diff_px: int = slider(
        1, ge=-1, le=16, step=1, unit="px", help="Left-right consistency tolerance (-1: no check)"
    )

    @field_validator("disparities_px")
    @classmethod
    def _multiple_of_16(cls, value: int) -> int:
        if value % 16:
            raise ValueError(f"must be a multiple of 16, not {value}")
        return value

    @field_validator("block_size_px")
    @classmethod
    def _odd(cls, value: int) -> int:
        if value % 2 == 0:
            raise ValueError(f"must be odd, not {value}")
        return value


@dataclass(frozen=True)
class Rectification:
    """The rectified pair of a calibration. left_maps, right_maps: cv2.remap maps from rectified to original
    pixels. rectified_from_left: (3, 3) rotation R1 of the left camera. focal_px, cx, cy: the rectified left
    camera's intrinsics; baseline_m. left_to_rectified: (H, W, 2) float32 rectified coordinates of every original
    left pixel, to bring results back."""

    left_maps: tuple[np.ndarray, np.ndarray]
    right_maps: tuple[np.ndarray, np.ndarray]
    rectified_from_left: np.ndarray
    focal_px: float
    cx: float
    cy: float
    baseline_m: float
    left_to_rectified: np.ndarray


_RECTIFICATIONS: dict[tuple, Rectification] = {}


def rectify(camera: CameraModel) -> Rectification:
    """Rectification of the camera's stereo pair (camera.right), computed once per calibration."""
    right = camera.right
    if right is None:
        raise ParameterError("the camera has no stereo calibration (camera.right is None)")
    key = _calibration_key(camera, right)
    if key not in _RECTIFICATIONS:
        _RECTIFICATIONS.clear()  # one calibration per flight: keep the cache to the latest
        _RECTIFICATIONS[key] = _rectify(camera, right)
    return _RECTIFICATIONS[key]


def _calibration_key(camera: CameraModel, right: StereoCalibration) -> tuple:
    return (
        camera.fx,
        camera.fy,
        camera.cx,
        camera.cy,
        camera.width,
        camera.height,
        tuple(camera.distortion),
        right.fx,
        right.fy,
        right.cx,
        right.cy,
        tuple(right.distortion),
        tuple(right.extrinsics().ravel()),
    )


def _rectify(camera: CameraModel, right: StereoCalibration) -> Rectification:
    size = (camera.width, camera.height)
    extrinsics = right.extrinsics()
    left_k, left_d = camera.matrix, _coefficients(camera.distortion)
    right_k, right_d = right.matrix, _coefficients(right.distortion)
    r1, r2, p1, p2, _, _, _ = cv2.stereoRectify(
        left_k,
        left_d,
        right_k,
        right_d,
        size,
        np.ascontiguousarray(extrinsics[:3, :3]),
        extrinsics[:3, 3].reshape(3, 1).copy(),
        flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=0,
    )
    left_maps = cv2.initUndistortRectifyMap(left_k, left_d, r1, p1, size, cv2.CV_32FC1)
    right_maps = cv2.initUndistortRectifyMap(right_k, right_d, r2, p2, size, cv2.CV_32FC1)
    v, u = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
    pixels = np.stack([u.ravel(), v.ravel()], axis=-1).reshape(-1, 1, 2)
    rectified = cv2.undistortPoints(pixels, left_k, left_d, R=r1, P=p1).reshape(camera.height, camera.width, 2)
    return Rectification(
        left_maps=left_maps,
        right_maps=right_maps,
        rectified_from_left=r1,
        focal_px=float(p1[0, 0]),
        cx=float(p1[0, 2]),
        cy=float(p1[1, 2]),
        baseline_m=float(-p2[0, 3] / p2[0, 0]),
        left_to_rectified=rectified.astype(np.float32),
    )


def _coefficients(distortion: tuple[float, ...]) -> np.ndarray:
    """OpenCV's distortion vector; five zeros for an ideal pinhole (some calls reject an empty one)."""
    return np.asarray(distortion, dtype=np.float64) if len(distortion) else np.zeros(5)


def _grey(image: np.ndarray) -> np.ndarray:
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if image.dtype != np.uint8:
        raise ParameterError(f"stereo images must be uint8, not {image.dtype}")
    return image


def disparity(left: np.ndarray, right: np.ndarray, *, params: StereoParams | None = None) -> np.ndarray:
    """(H, W) float32 disparity in pixels (x_right = x_left - d) of a rectified pair, NaN where there is no match.

    left, right: (H, W, 3) uint8 RGB or (H, W) uint8 grey, the same size. params: StereoParams (defaults).
    """
    params = params or StereoParams()
    if left.shape[:2] != right.shape[:2]:
        raise ParameterError(f"stereo images differ in size: {left.shape[:2]} and {right.shape[:2]}")
    left_grey, right_grey = _grey(left), _grey(right)
    block = params.block_size_px
    matcher: cv2.StereoMatcher
    if params.matcher == "sgbm":
        matcher = cv2.StereoSGBM.create(
            minDisparity=params.min_disparity_px,
            numDisparities=params.disparities_px,
            blockSize=block,
            P1=8 * block * block,
            P2=32 * block * block,
            disp12MaxDiff=params.left_right_max_diff_px,
            uniquenessRatio=params.uniqueness_percent,
            speckleWindowSize=params.speckle_window_px,
            speckleRange=params.speckle_range_px,
            mode=cv2.StereoSGBM_MODE_SGBM_3WAY,
        )
    else:
        matcher = cv2.StereoBM.create(numDisparities=params.disparities_px, blockSize=block)
        matcher.setMinDisparity(params.min_disparity_px)
        matcher.setUniquenessRatio(params.uniqueness_percent)
        matcher.setSpeckleWindowSize(params.speckle_window_px)
        matcher.setSpeckleRange(params.speckle_range_px)
        matcher.setDisp12MaxDiff(params.left_right_max_diff_px)
    fixed_point = matcher.compute(left_grey, right_grey)
    result = fixed_point.astype(np.float32) / 16.0
    result[fixed_point < (params.min_disparity_px * 16)] = np.nan
    return result


def depth_from_disparity(disparity_px: np.ndarray, *, focal_px: float, baseline_m: float) -> np.ndarray:
    """(H, W) float32 depth in metres z = f B / d of a rectified disparity map; 0 where d is NaN or <= 0."""
    d = np.asarray(disparity_px, dtype=np.float32)
    valid = np.isfinite(d) & (d > 0)
    depth = np.zeros(d.shape, dtype=np.float32)
    depth[valid] = np.float32(focal_px * baseline_m) / d[valid]
    return depth


def stereo_depth(
    left: np.ndarray, *, right: np.ndarray, camera: CameraModel, params: StereoParams | None = None
) -> np.ndarray:
    """(H, W) float32 depth in metres registered to the left image's own pixels, 0 where there is no match.

    left, right: (H, W, 3) uint8 RGB images of camera (the left) and camera.right, as recorded (not rectified).
    """
    if left.shape[:2] != (camera.height, camera.width) or right.shape[:2] != left.shape[:2]:
        raise ParameterError(
            f"stereo images must both be {camera.height}x{camera.width}, not {left.shape[:2]} and {right.shape[:2]}"
        )
    rect = rectify(camera)
    left_rect = cv2.remap(left, *rect.left_maps, cv2.INTER_LINEAR)
    right_rect = cv2.remap(right, *rect.right_maps, cv2.INTER_LINEAR)
    d = disparity(left_rect, right_rect, params=params)
    # Back to the original left pixels; nearest, so that no depth is blended across an edge.
    d_left = cv2.remap(
        d,
        rect.left_to_rectified[..., 0],
        rect.left_to_rectified[..., 1],
        cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=np.nan,
    )
    z_rect = depth_from_disparity(d_left, focal_px=rect.focal_px, baseline_m=rect.baseline_m)
    # A rectified point (x, y, z) in the left camera's own frame is R1^T (x, y, z); its depth is the last row.
    x = (rect.left_to_rectified[..., 0] - rect.cx) / rect.focal_px
    y = (rect.left_to_rectified[..., 1] - rect.cy) / rect.focal_px
    back = rect.rectified_from_left.T[2]
    depth = z_rect * (back[0] * x + back[1] * y + back[2])
    depth[~(depth > 0)] = 0.0
    return depth.astype(np.float32)
