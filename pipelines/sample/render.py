"""Noise-free views of the sample panel from a camera pose: colour by homography, depth by ray-plane intersection.

Beyond the panel's edges lies a far, featureless background: one flat colour and no depth return (0), so that
a wide view (long standoffs) shows no texture that is not on the panel. (Replicating the texture's border
pixels instead smeared every crack and rivet cut by the edge into long streaks that detectors rightly read
as cracks.)"""

from __future__ import annotations

import cv2
import numpy as np

from iiw.pipelines.frames import CameraModel
from iiw.pipelines.sample.panel import PANEL_X, Y_MAX, Y_MIN, Z_MAX, Z_MIN, texel_to_world_matrix

# RGB of the background beyond the panel.
BACKGROUND_RGB = (118, 122, 128)


def panel_homography(camera: CameraModel, camera_to_world: np.ndarray, plane_x: float = PANEL_X) -> np.ndarray:
    """(3, 3) float64 homography from panel texels (u, v, 1) to image pixels of the camera at `camera_to_world`,
    the texture on the plane world x = plane_x (the panel's by default)."""
    world_to_camera = np.linalg.inv(camera_to_world)
    return camera.matrix @ world_to_camera[:3] @ texel_to_world_matrix(plane_x)


def render_colour(texture: np.ndarray, camera: CameraModel, camera_to_world: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB image of the (TEXTURE_HEIGHT, TEXTURE_WIDTH, 3) uint8 panel texture."""
    return cv2.warpPerspective(
        texture,
        panel_homography(camera, camera_to_world),
        (camera.width, camera.height),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=BACKGROUND_RGB,
    )


def render_depth(camera: CameraModel, camera_to_world: np.ndarray) -> np.ndarray:
    """(H, W) float32 exact depth in metres (camera z) of the panel at every pixel, 0 where the ray misses it."""
    x_over_z = (np.arange(camera.width) - camera.cx) / camera.fx
    y_over_z = (np.arange(camera.height) - camera.cy) / camera.fy
    depth = plane_depth(camera, camera_to_world, PANEL_X)
    to_world_yz = camera_to_world[1:3, :3] @ np.stack(
        [
            np.broadcast_to(x_over_z[None, :], depth.shape),
            np.broadcast_to(y_over_z[:, None], depth.shape),
            np.ones_like(depth),
        ]
    ).reshape(3, -1)
    y, z = (camera_to_world[1:3, 3:4] + to_world_yz * depth.reshape(1, -1)).reshape(2, *depth.shape)
    on_panel = (y >= Y_MIN) & (y <= Y_MAX) & (z >= Z_MIN) & (z <= Z_MAX) & (depth > 0)
    return np.where(on_panel, depth, 0.0).astype(np.float32)


def plane_depth(camera: CameraModel, camera_to_world: np.ndarray, plane_x: float) -> np.ndarray:
    """(H, W) float64 camera depth, metres, at which each pixel's ray meets the plane world x = plane_x
    (negative or infinite where it never does)."""
    x_over_z = (np.arange(camera.width) - camera.cx) / camera.fx
    y_over_z = (np.arange(camera.height) - camera.cy) / camera.fy
    to_world_x = camera_to_world[0, :3]
    # World x advance per metre of camera depth along each pixel's ray.
    advance = to_world_x[0] * x_over_z[None, :] + to_world_x[1] * y_over_z[:, None] + to_world_x[2]
    with np.errstate(divide="ignore"):
        return (plane_x - camera_to_world[0, 3]) / advance
