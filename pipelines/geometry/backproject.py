"""Locating a detection in the world from depth, intrinsics and pose, as ACIS does it (Eqs. 1-4).

The pixel at the centre of the detection's box is back-projected with the median depth under the defect
(camera frame, Eq. 1 inverted), moved into the body frame by the camera rig (Eq. 3) and into the world by
the body pose (Eq. 4).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipelines.detect.types import Detection
from pipelines.frames import CameraModel
from pipelines.geometry.poses import transform_points
from pipelines.geometry.sizing import crack_length_m


@dataclass(frozen=True)
class Observation:
    """One located detection.

    position: (3,) float64 world metres. camera_position: (3,) float64 world position of the camera
    centre when it was seen. depth_m: the depth used, metres. kind, confidence: from the detection.
    length_m: estimated length in metres (pipelines.geometry.sizing). truncated: the box touches the
    image border, so the defect may continue out of view and its box centre is biased.
    """

    position: np.ndarray
    camera_position: np.ndarray
    depth_m: float
    kind: str
    confidence: float
    length_m: float
    truncated: bool


def pixel_to_camera(u, v, depth_m, *, camera: CameraModel) -> np.ndarray:
    """Camera-frame point (x right, y down, z forward, metres) of pixel (u, v) seen at depth depth_m metres.

    Scalars give a (3,) float64 point; equal-shaped arrays give (..., 3).
    """
    z = np.asarray(depth_m, dtype=np.float64)
    x = (np.asarray(u) - camera.cx) * z / camera.fx
    y = (np.asarray(v) - camera.cy) * z / camera.fy
    return np.stack([x, y, z], axis=-1)


def detection_depth(depth: np.ndarray, *, detection: Detection) -> float | None:
    """Median valid (> 0) depth in metres under the detection's mask, else over its whole box; None if
    neither has a valid pixel. depth: (H, W) float32 metres, 0 where missing."""
    x0, y0, x1, y1 = detection.bbox
    box = depth[y0:y1, x0:x1]
    on_defect = box[detection.mask & (box > 0)]
    if on_defect.size:
        return float(np.median(on_defect))
    in_box = box[box > 0]
    return float(np.median(in_box)) if in_box.size else None


def locate_detection(
    detection: Detection, *, depth: np.ndarray, camera: CameraModel, body_to_world: np.ndarray
) -> Observation | None:
    """The detection in world coordinates, or None when it has no valid depth.

    depth: (H, W) float32 metres registered to the colour image. body_to_world: (4, 4) body pose.
    """
    depth_m = detection_depth(depth, detection=detection)
    if depth_m is None:
        return None
    x0, y0, x1, y1 = detection.bbox
    in_camera = pixel_to_camera((x0 + x1 - 1) / 2, (y0 + y1 - 1) / 2, depth_m, camera=camera)
    camera_to_world = body_to_world @ camera.camera_to_body
    height, width = depth.shape
    return Observation(
        position=transform_points(camera_to_world, in_camera[None])[0],
        camera_position=camera_to_world[:3, 3].copy(),
        depth_m=depth_m,
        kind=detection.kind,
        confidence=float(detection.confidence),
        length_m=crack_length_m(detection.mask, depth_m=depth_m, camera=camera),
        truncated=x0 <= 0 or y0 <= 0 or x1 >= width or y1 >= height,
    )
