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


def stereo_camera(baseline_m: float) -> CameraModel:
    """SAMPLE_CAMERA with an ideal right camera (same intrinsics, no distortion) baseline_m along its +x."""
    c = SAMPLE_CAMERA
    return replace(c, right=StereoCalibration(fx=c.fx, fy=c.fy, cx=c.cx, cy=c.cy, baseline_m=baseline_m))
