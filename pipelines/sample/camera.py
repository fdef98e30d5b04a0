"""The RGB-D camera of the sample flights and its mounting on the vehicle."""

from __future__ import annotations

from dataclasses import replace

from iiw.pipelines.frames import CameraModel, StereoCalibration
from iiw.pipelines.geometry.rigs import ACIS_CAMERA_TO_BODY

SAMPLE_CAMERA = CameraModel(
    fx=600.0,
    fy=600.0,
    cx=424.0,
    cy=240.0,
    width=848,
    height=480,
    depth_scale=1000.0,
    camera_to_body=ACIS_CAMERA_TO_BODY,
)


def stereo_camera(baseline_m: float, camera: CameraModel = SAMPLE_CAMERA) -> CameraModel:
    """`camera` with an ideal right camera (same intrinsics, no distortion) baseline_m along its +x."""
    c = camera
    return replace(c, right=StereoCalibration(fx=c.fx, fy=c.fy, cx=c.cx, cy=c.cy, baseline_m=baseline_m))


def sample_camera(width: int, height: int) -> CameraModel:
    """SAMPLE_CAMERA's lens on a width x height sensor, the principal point at its centre."""
    if (width, height) == (SAMPLE_CAMERA.width, SAMPLE_CAMERA.height):
        return SAMPLE_CAMERA
    return replace(SAMPLE_CAMERA, width=width, height=height, cx=width / 2, cy=height / 2)
