"""The one conversion between a stored camera row and the pipelines' CameraModel, losing nothing either way."""

from __future__ import annotations

import numpy as np

from iiw.pipelines.frames import CameraModel, StereoCalibration
from iiw.server.models import Camera


def camera_row(camera: CameraModel) -> Camera:
    """An unsaved row holding the whole of `camera`: intrinsics, distortion, rig and the stereo right camera."""
    right = camera.right
    return Camera(
        fx=camera.fx,
        fy=camera.fy,
        cx=camera.cx,
        cy=camera.cy,
        width=camera.width,
        height=camera.height,
        depth_scale=camera.depth_scale,
        camera_to_body=np.asarray(camera.camera_to_body, dtype=np.float64).tolist(),
        distortion=[float(v) for v in camera.distortion],
        right_fx=None if right is None else right.fx,
        right_fy=None if right is None else right.fy,
        right_cx=None if right is None else right.cx,
        right_cy=None if right is None else right.cy,
        right_baseline_m=None if right is None else right.baseline_m,
        right_distortion=None if right is None else [float(v) for v in right.distortion],
        right_from_left=None
        if right is None or right.right_from_left is None
        else np.asarray(right.right_from_left, dtype=np.float64).tolist(),
    )


def camera_model(row: Camera) -> CameraModel:
    """The pipelines' camera model of a stored camera row."""
    right = None
    if row.right_baseline_m is not None:
        # camera_row writes the right camera's columns together: all set for a stereo rig, all NULL otherwise.
        assert row.right_fx is not None and row.right_fy is not None
        assert row.right_cx is not None and row.right_cy is not None
        right = StereoCalibration(
            fx=row.right_fx,
            fy=row.right_fy,
            cx=row.right_cx,
            cy=row.right_cy,
            baseline_m=row.right_baseline_m,
            distortion=tuple(row.right_distortion or ()),
            right_from_left=None if row.right_from_left is None else np.asarray(row.right_from_left, dtype=np.float64),
        )
    return CameraModel(
        fx=row.fx,
        fy=row.fy,
        cx=row.cx,
        cy=row.cy,
        width=row.width,
        height=row.height,
        depth_scale=row.depth_scale,
        camera_to_body=np.asarray(row.camera_to_body, dtype=np.float64),
        distortion=tuple(row.distortion or ()),
        right=right,
    )
