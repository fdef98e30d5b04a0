"""The panel's shape when a Variation gives it lap-joint steps or an edge in view, and how that scene renders.

The skin is piecewise planar: a stepped seam raises the skin on its far side (higher panel u or v) by its step
toward the camera, and steps add up where raised parts overlap. Beyond an edge there is no panel but a textured
hangar wall, background_m behind the panel's plane. Every part is a plane x = const, so each renders exactly
through its own homography, and nearer parts are composited over farther ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from iiw.pipelines.frames import CameraModel
from iiw.pipelines.sample.panel import PANEL_X, TEXTURE_HEIGHT, TEXTURE_WIDTH, panel_to_world, world_to_panel
from iiw.pipelines.sample.render import BACKGROUND_RGB, panel_homography, plane_depth
from iiw.pipelines.sample.variation import Variation

# The depth sensor returns nothing beyond this range (a D455's rated range).
MAX_RANGE_M = 6.0
_WALL_METRES_PER_TEXEL = 0.005
_WALL_Y_MAX, _WALL_Z_MAX = 8.0, 5.0
_WALL_SIZE = (1600, 3200)  # texels (rows, columns): 16 m wide, 8 m high


@dataclass(frozen=True, eq=False)
class PanelSurface:
    """offsets_m: (L,) float64 how far each flat part of the skin stands toward the camera from the plane PANEL_X,
    ascending. masks: L (TEXTURE_HEIGHT, TEXTURE_WIDTH) uint8, 255 on the texels of that part. bounds_mm: the
    panel's extent (u0, v0, u1, v1) in panel millimetres once an edge cuts it. wall: (H, W, 3) uint8 texture of
    the hangar wall at world x = wall_x, None for the default flat background without depth."""

    offsets_m: np.ndarray
    masks: tuple[np.ndarray, ...] = field(repr=False)
    bounds_mm: tuple[float, float, float, float]
    wall: np.ndarray | None = field(repr=False)
    wall_x: float | None

    def on_panel(self, uv_mm: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the (N, 2) panel points lie on the panel (not beyond the edge)."""
        uv = np.asarray(uv_mm, dtype=np.float64).reshape(-1, 2)
        u0, v0, u1, v1 = self.bounds_mm
        return (uv[:, 0] >= u0) & (uv[:, 0] <= u1) & (uv[:, 1] >= v0) & (uv[:, 1] <= v1)

    def world(self, uv_mm: np.ndarray) -> np.ndarray:
        """(N, 3) float64 world points, metres, of (N, 2) panel points on the skin part each lies on."""
        uv = np.asarray(uv_mm, dtype=np.float64).reshape(-1, 2)
        texel = np.clip(np.rint(uv).astype(int), 0, [TEXTURE_WIDTH - 1, TEXTURE_HEIGHT - 1])
        offsets = np.zeros(len(uv))
        for offset, mask in zip(self.offsets_m, self.masks, strict=True):
            offsets[mask[texel[:, 1], texel[:, 0]] > 0] = offset
        points = panel_to_world(uv)
        points[:, 0] -= offsets
        return points

    def outline_mm(self) -> np.ndarray:
        """(5, 2) the panel's closed outline in panel millimetres."""
        u0, v0, u1, v1 = self.bounds_mm
        return np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1], [u0, v0]])


def build_surface(variation: Variation, rng: np.random.Generator) -> PanelSurface | None:
    """The stepped, edged panel of `variation`, its wall textured from `rng`; None when it has neither."""
    if not variation.step_seams and variation.edge is None:
        return None
    bounds = [0.0, 0.0, TEXTURE_WIDTH - 1.0, TEXTURE_HEIGHT - 1.0]
    wall, wall_x = None, None
    if variation.edge is not None:
        edge = variation.edge
        u, v = world_to_panel(edge.at_m, edge.at_m)
        index, value = {"top": (1, v), "bottom": (3, v), "left": (0, u), "right": (2, u)}[edge.side]
        bounds[index] = float(np.ceil(value) if index < 2 else np.floor(value))
        wall, wall_x = hangar_wall(rng), PANEL_X + edge.background_m
    v_grid, u_grid = np.mgrid[:TEXTURE_HEIGHT, :TEXTURE_WIDTH]
    offset = np.zeros((TEXTURE_HEIGHT, TEXTURE_WIDTH))
    for seam in variation.step_seams:
        if seam.axis == "horizontal":
            offset += np.where(v_grid > world_to_panel(0.0, seam.at_m)[1], seam.step_mm / 1000, 0.0)
        else:
            offset += np.where(u_grid > world_to_panel(seam.at_m, 0.0)[0], seam.step_mm / 1000, 0.0)
    u0, v0, u1, v1 = bounds
    inside = (u_grid >= u0) & (u_grid <= u1) & (v_grid >= v0) & (v_grid <= v1)
    offsets = np.unique(offset[inside])
    masks = tuple(np.where(inside & (offset == o), 255, 0).astype(np.uint8) for o in offsets)
    return PanelSurface(offsets, masks, (u0, v0, u1, v1), wall, wall_x)


def render_surface_colour(
    surface: PanelSurface, texture: np.ndarray, camera: CameraModel, camera_to_world: np.ndarray
) -> np.ndarray:
    """(H, W, 3) uint8 RGB view of the panel texture on `surface`, the wall (or flat background) behind it."""
    size = (camera.width, camera.height)
    if surface.wall is None or surface.wall_x is None:
        image = np.empty((camera.height, camera.width, 3), np.float32)
        image[:] = BACKGROUND_RGB
    else:
        image = cv2.warpPerspective(
            surface.wall, _wall_homography(camera, camera_to_world, surface.wall_x), size, borderMode=cv2.BORDER_REFLECT
        ).astype(np.float32)
    for offset, mask in zip(surface.offsets_m, surface.masks, strict=True):
        homography = panel_homography(camera, camera_to_world, PANEL_X - offset)
        colour = cv2.warpPerspective(texture, homography, size, flags=cv2.INTER_LINEAR).astype(np.float32)
        alpha = cv2.warpPerspective(mask, homography, size, flags=cv2.INTER_LINEAR).astype(np.float32) / 255.0
        image += (colour - image) * alpha[..., None]
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def render_surface_depth(surface: PanelSurface, camera: CameraModel, camera_to_world: np.ndarray) -> np.ndarray:
    """(H, W) float32 exact camera depth, metres, of the nearest part at each pixel; 0 for no return."""
    size = (camera.width, camera.height)
    depth = np.zeros((camera.height, camera.width))
    if surface.wall_x is not None:
        wall = plane_depth(camera, camera_to_world, surface.wall_x)
        depth = np.where((wall > 0) & (wall < MAX_RANGE_M), wall, 0.0)
    for offset, mask in zip(surface.offsets_m, surface.masks, strict=True):
        homography = panel_homography(camera, camera_to_world, PANEL_X - offset)
        inside = cv2.warpPerspective(mask, homography, size, flags=cv2.INTER_LINEAR) >= 128
        part = plane_depth(camera, camera_to_world, PANEL_X - offset)
        depth = np.where(inside & (part > 0), part, depth)
    return depth.astype(np.float32)


def hangar_wall(rng: np.random.Generator) -> np.ndarray:
    """(1600, 3200, 3) uint8 RGB hangar wall, 5 mm a texel: cladding panels with long straight joints, beams,
    lamps and grime."""
    rows, columns = _WALL_SIZE
    base = np.array([rng.uniform(90, 190)] * 3) + rng.normal(0.0, 12.0, 3)
    coarse = rng.standard_normal((rows // 40 + 2, columns // 40 + 2)).astype(np.float32)
    wall = np.empty((rows, columns, 3), np.float32)
    wall[:] = base
    wall += 14.0 * cv2.resize(coarse, (columns, rows), interpolation=cv2.INTER_CUBIC)[..., None]
    wall += rng.normal(0.0, 4.0, (rows, columns, 1)).astype(np.float32)
    pitch = int(rng.integers(60, 200))  # cladding panel width: 0.3-1 m
    for x in range(int(rng.integers(0, pitch)), columns, pitch):
        cv2.line(wall, (x, 0), (x, rows - 1), tuple(float(c) for c in base * 0.55), int(rng.integers(1, 4)))
    for _ in range(int(rng.integers(1, 4))):
        y = int(rng.integers(0, rows))
        cv2.rectangle(
            wall, (0, y), (columns - 1, y + int(rng.integers(20, 80))), tuple(float(c) for c in base * 0.4), -1
        )
    for _ in range(int(rng.integers(2, 8))):
        centre = (int(rng.integers(0, columns)), int(rng.integers(0, rows)))
        cv2.ellipse(wall, centre, (int(rng.integers(20, 90)), int(rng.integers(6, 20))), 0, 0, 360, (250, 250, 245), -1)
    return np.clip(np.rint(cv2.GaussianBlur(wall, (0, 0), 0.8)), 0, 255).astype(np.uint8)


def _wall_homography(camera: CameraModel, camera_to_world: np.ndarray, wall_x: float) -> np.ndarray:
    s = _WALL_METRES_PER_TEXEL
    texel_to_world = np.array([[0.0, 0.0, wall_x], [-s, 0.0, _WALL_Y_MAX], [0.0, -s, _WALL_Z_MAX], [0.0, 0.0, 1.0]])
    return camera.matrix @ np.linalg.inv(camera_to_world)[:3] @ texel_to_world
