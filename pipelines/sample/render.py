"""Noise-free views of the sample panel from a camera pose: colour by homography, depth by ray-plane intersection."""
from __future__ import annotations

import cv2
import numpy as np

from pipelines.frames import CameraModel
from pipelines.sample.panel import PANEL_X, texel_to_world_matrix


def panel_homography(camera: CameraModel, camera_to_world: np.ndarray) -> np.ndarray:
    """(3, 3) float64 homography from panel texels (u, v, 1) to image pixels of the camera at `camera_to_world`."""
    world_to_camera = np.linalg.inv(camera_to_world)
    return camera.matrix @ world_to_camera[:3] @ texel_to_world_matrix()


def render_colour(texture: np.ndarray, camera: CameraModel, camera_to_world: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB image of the (TEXTURE_HEIGHT, TEXTURE_WIDTH, 3) uint8 panel texture."""
    return cv2.warpPerspective(
        texture,
        panel_homography(camera, camera_to_world),
        (camera.width, camera.height),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )


def render_depth(camera: CameraModel, camera_to_world: np.ndarray) -> np.ndarray:
    """(H, W) float32 exact depth in metres (camera z) of the panel plane at every pixel."""
    x_over_z = (np.arange(camera.width) - camera.cx) / camera.fx
    y_over_z = (np.arange(camera.height) - camera.cy) / camera.fy
    to_world_x = camera_to_world[0, :3]
    # World x advance per metre of camera depth along each pixel's ray.
    advance = to_world_x[0] * x_over_z[None, :] + to_world_x[1] * y_over_z[:, None] + to_world_x[2]
    return ((PANEL_X - camera_to_world[0, 3]) / advance).astype(np.float32)
