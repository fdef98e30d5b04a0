"""Locating a detection in the world from depth, intrinsics and pose.

Two methods. `locate_detection` is ACIS's (Eqs. 1-4): the pixel at the centre of the detection's box is
back-projected with the median depth under the defect (camera frame, Eq. 1 inverted), moved into the body
frame by the camera rig (Eq. 3) and into the world by the body pose (Eq. 4).

`locate_crack` is IIW's: the crack's own centre line (pipelines.geometry.sizing) is back-projected point by
point, at the depth of a robust plane fitted to the surface around the crack (which fills holes and ignores
the depth step into the crack and outliers) or, where no plane fits, at the robust depth of the crack's own
pixels. The position is the point halfway along the crack in 3D, as ground truth and inspectors define it;
the length runs along the line; every observation carries a covariance from the depth noise model, the
pixel uncertainty and the pose uncertainty. Pixels are undistorted with the camera's OpenCV model first.
Given the image, the line's ends are found again in it (pipelines.geometry.line_ends): cut at the rim of the
rivet a crack starts from, and moved to the crack's own visible tip, instead of wherever the detector's mask
happened to stop.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from iiw.pipelines.detect.types import Detection
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.line_ends import RivetEnd, refine_ends, search_margin_px
from iiw.pipelines.geometry.params import LocalizationParams
from iiw.pipelines.geometry.poses import transform_points
from iiw.pipelines.geometry.sizing import (
    centre_line_px,
    crack_length_m,
    end_correction_px,
    point_at_half_length,
    polyline_length,
    trim_end_hooks,
    widths_px,
)
from iiw.pipelines.geometry.surface import PlaneFit, fit_inverse_depth_plane
from iiw.pipelines.statistics import median

# Depth noise of real sensors is correlated between neighbouring pixels (matching windows, speckle), so
# averaging many pixels stops helping at about this fraction of one pixel's noise.
_CORRELATED_NOISE_FLOOR = 0.1
# At most this many depth pixels go into a surface fit (evenly subsampled beyond).
_MAX_FIT_PIXELS = 4000
# Paint either side of a crack is sampled this many pixels beyond the edge of its mask.
_PAINT_GAP_PX = 1.0
# A stored crack line keeps at most this many points.
_MAX_LINE_POINTS = 64


@dataclass(frozen=True)
class Observation:
    """One located detection.

    position: (3,) float64 world metres. camera_position: (3,) float64 world position of the camera
    centre when it was seen. depth_m: the depth used, metres. kind, confidence: from the detection.
    length_m: estimated length in metres. truncated: the box touches the image border, so the defect may
    continue out of view and its position is biased.
    IIW's method also gives: covariance (3, 3) world m^2; polyline (N, 3) world metres along the crack;
    width_max_m, width_mean_m; depth_source 'plane' or 'mask'; rivet_ends, how many of the line's ends were
    cut at a rivet's rim (0 when the ends were not looked for in the image). The ACIS method leaves them None.
    """

    position: np.ndarray
    camera_position: np.ndarray
    depth_m: float
    kind: str
    confidence: float
    length_m: float
    truncated: bool
    covariance: np.ndarray | None = None
    polyline: np.ndarray | None = None
    width_max_m: float | None = None
    width_mean_m: float | None = None
    depth_source: str | None = None
    rivet_ends: int | None = None


def pixel_rays(u, v, *, camera: CameraModel) -> np.ndarray:
    """(..., 2) float64 normalised rays x/z, y/z of pixels (u, v) (equal-shaped arrays or scalars), undistorted
    with the camera's OpenCV coefficients when it has any."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if not len(camera.distortion):
        return np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy], axis=-1)
    pixels = np.stack([u, v], axis=-1).reshape(-1, 1, 2)
    # More iterations than undistortPoints' default five: exact to 1e-9 even near the corners of a wide lens.
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    rays = cv2.undistortPoints(pixels, camera.matrix, camera.distortion_array, None, None, None, criteria)
    return rays.reshape(*u.shape, 2)


def pixel_to_camera(u, v, depth_m, *, camera: CameraModel) -> np.ndarray:
    """Camera-frame point (x right, y down, z forward, metres) of pixel (u, v) seen at depth depth_m metres.

    Scalars give a (3,) float64 point; equal-shaped arrays give (..., 3).
    """
    z = np.asarray(depth_m, dtype=np.float64)
    rays = pixel_rays(u, v, camera=camera)
    return np.stack([rays[..., 0] * z, rays[..., 1] * z, z * np.ones_like(rays[..., 0])], axis=-1)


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


def _is_truncated(bbox, shape) -> bool:
    x0, y0, x1, y1 = bbox
    height, width = shape
    return x0 <= 0 or y0 <= 0 or x1 >= width or y1 >= height


def locate_detection(
    detection: Detection, *, depth: np.ndarray, camera: CameraModel, body_to_world: np.ndarray
) -> Observation | None:
    """ACIS: the detection's box centre in world coordinates, or None when it has no valid depth.

    depth: (H, W) float32 metres registered to the colour image. body_to_world: (4, 4) body pose.
    """
    depth_m = detection_depth(depth, detection=detection)
    if depth_m is None:
        return None
    x0, y0, x1, y1 = detection.bbox
    in_camera = pixel_to_camera((x0 + x1 - 1) / 2, (y0 + y1 - 1) / 2, depth_m, camera=camera)
    camera_to_world = body_to_world @ camera.camera_to_body
    return Observation(
        position=transform_points(camera_to_world, in_camera[None])[0],
        camera_position=camera_to_world[:3, 3].copy(),
        depth_m=depth_m,
        kind=detection.kind,
        confidence=float(detection.confidence),
        length_m=crack_length_m(detection.mask, depth_m=depth_m, camera=camera),
        truncated=_is_truncated(detection.bbox, depth.shape),
    )


@dataclass(frozen=True)
class _DepthModel:
    """Depth along any ray, from a plane, with the standard deviation of the depth it gives."""

    plane: PlaneFit
    source: str

    def depth(self, rays: np.ndarray) -> np.ndarray:
        return self.plane.depth(rays)

    def sigma(self, rays: np.ndarray, *, noise_per_m2: float) -> np.ndarray:
        z = self.depth(rays)
        floor = noise_per_m2 * z * z * _CORRELATED_NOISE_FLOOR
        return np.hypot(self.plane.depth_sigma(rays), floor)


def _sampled(rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    step = max(1, int(np.ceil(len(rows) / _MAX_FIT_PIXELS)))
    return rows[::step], cols[::step]


def _surface_depth(
    detection: Detection, depth: np.ndarray, *, camera: CameraModel, params: LocalizationParams
) -> _DepthModel | None:
    """The depth model of the detection: the surrounding plane, or the crack's own pixels, per params."""
    x0, y0, x1, y1 = detection.bbox
    height, width = depth.shape
    plane: _DepthModel | None = None
    if params.depth_method in ("auto", "plane"):
        m = params.surround_px
        wx0, wy0, wx1, wy1 = max(x0 - m, 0), max(y0 - m, 0), min(x1 + m, width), min(y1 + m, height)
        near_crack = np.zeros((wy1 - wy0, wx1 - wx0), dtype=np.uint8)
        near_crack[y0 - wy0 : y1 - wy0, x0 - wx0 : x1 - wx0] = detection.mask
        if params.crack_clearance_px:
            size = 2 * params.crack_clearance_px + 1
            near_crack = cv2.dilate(near_crack, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
        window = depth[wy0:wy1, wx0:wx1]
        rows, cols = _sampled(*np.nonzero((window > 0) & (near_crack == 0)))
        fit = fit_inverse_depth_plane(
            pixel_rays(cols + wx0, rows + wy0, camera=camera),
            window[rows, cols].astype(np.float64),
            noise_per_m2=params.depth_noise_per_m2,
        )
        if fit is not None and (
            params.depth_method == "plane" or fit.inlier_fraction >= params.min_plane_inlier_fraction
        ):
            plane = _DepthModel(fit, "plane")
    if plane is None and params.depth_method in ("auto", "mask"):
        box = depth[y0:y1, x0:x1]
        rows, cols = _sampled(*np.nonzero(detection.mask & (box > 0)))
        values = box[rows, cols].astype(np.float64)
        if values.size == 0:
            return None
        rays = pixel_rays(cols + x0, rows + y0, camera=camera)
        fit = fit_inverse_depth_plane(rays, values, noise_per_m2=params.depth_noise_per_m2)
        if fit is None:
            fit = _level_plane(values, noise_per_m2=params.depth_noise_per_m2)
        plane = _DepthModel(fit, "mask")
    return plane


def _level_plane(depth_m: np.ndarray, *, noise_per_m2: float) -> PlaneFit:
    """A plane at the robust (median, outliers beyond 3 MADs dropped) depth of too few or too clustered pixels
    for a tilted fit: 1 / z constant."""
    middle = median(depth_m)
    mad = 1.4826 * median(np.abs(depth_m - middle))
    kept = depth_m[np.abs(depth_m - middle) <= max(3 * mad, noise_per_m2 * middle**2)]
    z = float(np.mean(kept))
    inverse_var = noise_per_m2**2 / len(kept)
    covariance = np.zeros((3, 3))
    covariance[2, 2] = inverse_var
    return PlaneFit(np.array([0.0, 0.0, 1.0 / z]), covariance, len(kept), len(kept) / len(depth_m), noise_per_m2)


def _refined_ends(
    local_line: np.ndarray,
    detection: Detection,
    image: np.ndarray,
    *,
    params: LocalizationParams,
    radius_px: np.ndarray,
) -> tuple[np.ndarray, list[RivetEnd]]:
    """The detection's centre line (in its box's pixels) with its ends found in `image` (line_ends), and the
    rivets it was cut at (their centres in the box's pixels too)."""
    x0, y0 = detection.bbox[:2]
    side_px = float(np.mean(widths_px(detection.mask, local_line))) / 2 + _PAINT_GAP_PX
    margin = search_margin_px(radius_px=float(radius_px.max()), side_px=side_px)
    grey, (gx, gy) = _grey_window(image, detection.bbox, margin_px=int(np.ceil(margin)))
    shift = np.array([x0 - gx, y0 - gy], dtype=np.float64)
    line, rivets = refine_ends(
        local_line + shift, grey, radius_px=radius_px, min_contrast=params.rivet_min_contrast, side_px=side_px
    )
    return line - shift, [replace(r, x=r.x - shift[0], y=r.y - shift[1]) for r in rivets]


def _grey_window(image: np.ndarray, bbox, *, margin_px: int) -> tuple[np.ndarray, tuple[int, int]]:
    """(h, w) float32 grey crop of `image` ((H, W, 3) RGB or (H, W)) around bbox with margin_px, and its
    top-left corner (x, y) in the image."""
    x0, y0, x1, y1 = bbox
    height, width = image.shape[:2]
    wx0, wy0 = max(x0 - margin_px, 0), max(y0 - margin_px, 0)
    window = image[wy0 : min(y1 + margin_px, height), wx0 : min(x1 + margin_px, width)]
    if window.ndim == 3:
        window = cv2.cvtColor(np.ascontiguousarray(window), cv2.COLOR_RGB2GRAY)
    return window.astype(np.float32), (wx0, wy0)


# The frame's typical depth is the median over every this-many-th pixel each way: the same figure to a few mm
# at a thousandth of the cost of the full median, which every detection of a frame asks for.
_SCENE_DEPTH_STRIDE = 8


def _scene_depth_m(depth: np.ndarray) -> float:
    """Median valid (> 0) depth of the frame ((H, W) float32 metres) on a sparse grid; inf when none is valid."""
    sampled = depth[::_SCENE_DEPTH_STRIDE, ::_SCENE_DEPTH_STRIDE]
    valid = sampled[sampled > 0]
    return float(median(valid)) if valid.size else float("inf")


def _depth_step_m(depth: np.ndarray, line_px: np.ndarray, *, offset_px: float) -> float:
    """How much the depth on one side of a line (N, 2) x, y in image pixels differs from the other, metres: the
    difference of the medians of the valid depths (> 0; (H, W) float32 metres) offset_px either side of it,
    across the line; 0.0 when a side has no valid depth (nothing to compare)."""
    if len(line_px) < 2:
        return 0.0
    tangents = np.gradient(line_px, axis=0)
    tangents /= np.maximum(np.linalg.norm(tangents, axis=1, keepdims=True), 1e-12)
    normals = np.column_stack([-tangents[:, 1], tangents[:, 0]])
    height, width = depth.shape
    sides = []
    for sign in (1.0, -1.0):
        x, y = np.round((line_px + sign * offset_px * normals).T).astype(int)
        inside = (x >= 0) & (x < width) & (y >= 0) & (y < height)
        values = depth[y[inside], x[inside]]
        values = values[values > 0]
        if not values.size:
            return 0.0
        sides.append(float(median(values)))
    return abs(sides[0] - sides[1])


def _skew(vector: np.ndarray) -> np.ndarray:
    x, y, z = vector
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def point_covariance(
    in_camera: np.ndarray,
    *,
    depth_sigma_m: float,
    camera: CameraModel,
    camera_to_world: np.ndarray,
    body_to_world: np.ndarray,
    params: LocalizationParams,
) -> np.ndarray:
    """(3, 3) world covariance, m^2, of a back-projected camera-frame point (3,): depth along its ray,
    pixel position across it, then the body pose's position and attitude (through the lever arm from the
    body origin)."""
    z = in_camera[2]
    ray = in_camera / z
    pixel = params.pixel_sigma_px * z
    in_cam = depth_sigma_m**2 * np.outer(ray, ray) + np.diag([(pixel / camera.fx) ** 2, (pixel / camera.fy) ** 2, 0.0])
    rotation = camera_to_world[:3, :3]
    world = transform_points(camera_to_world, in_camera[None])[0]
    lever = _skew(world - body_to_world[:3, 3])
    attitude = np.radians(params.pose_rotation_sigma_deg) ** 2
    return rotation @ in_cam @ rotation.T + params.pose_position_sigma_m**2 * np.eye(3) + attitude * lever @ lever.T


def locate_crack(
    detection: Detection,
    *,
    depth: np.ndarray,
    camera: CameraModel,
    body_to_world: np.ndarray,
    params: LocalizationParams | None = None,
    image: np.ndarray | None = None,
) -> Observation | None:
    """IIW: the detection's crack line in world coordinates, its midpoint, size and covariance; None when
    neither the surroundings nor the crack's own pixels have usable depth.

    depth: (H, W) float32 metres registered to the colour image, 0 where missing. body_to_world: (4, 4).
    A line with depth either side of it that differs by more than params.max_depth_step_m is an edge against
    something at another depth, not a crack; one further away than the frame's median depth by more than
    params.max_beyond_scene_fraction of it lies on something seen past the structure: None for both.
    params: LocalizationParams (defaults when None). image: the (H, W, 3) RGB or (H, W) grey image the detection
    was made in; with it the line's ends are found in the image (cut at a rivet's rim, moved to the crack's
    tip), without it they are the mask's, corrected for its width.
    """
    params = params or LocalizationParams()
    model = _surface_depth(detection, depth, camera=camera, params=params)
    if model is None:
        return None
    x0, y0, _, _ = detection.bbox
    local_line = trim_end_hooks(centre_line_px(detection.mask))
    if len(local_line) == 0:
        return None
    focal = float(np.sqrt(camera.fx * camera.fy))
    mask = detection.mask
    refined = False
    rivets: list[RivetEnd] = []
    if image is not None and len(local_line) >= 3:
        end_rays = pixel_rays(local_line[[0, -1], 0] + x0, local_line[[0, -1], 1] + y0, camera=camera)
        end_z = model.depth(end_rays)
        if np.all(np.isfinite(end_z) & (end_z > 0)):
            local_line, rivets = _refined_ends(
                local_line, detection, image, params=params, radius_px=params.rivet_radius_mm / 1000 * focal / end_z
            )
            # The mask's pixels on a rivet are the rivet's: they would widen the crack at its end.
            rows, cols = np.ogrid[: mask.shape[0], : mask.shape[1]]
            for rivet in rivets:
                mask = mask & (np.hypot(cols - rivet.x, rows - rivet.y) > rivet.radius_px)
            refined = True
    line_px = local_line + [x0, y0]
    if (
        params.max_depth_step_m
        and _depth_step_m(depth, line_px, offset_px=params.surround_px / 2) > params.max_depth_step_m
    ):
        return None
    rays = pixel_rays(line_px[:, 0], line_px[:, 1], camera=camera)
    z = model.depth(rays)
    if not np.all(np.isfinite(z) & (z > 0)):
        return None
    in_camera = np.column_stack([rays * z[:, None], z])
    midpoint = point_at_half_length(in_camera)
    if params.max_beyond_scene_fraction and midpoint[2] > (1 + params.max_beyond_scene_fraction) * _scene_depth_m(
        depth
    ):
        return None
    mid_ray = (midpoint[:2] / midpoint[2])[None]
    depth_sigma = float(model.sigma(mid_ray, noise_per_m2=params.depth_noise_per_m2)[0])
    camera_to_world = body_to_world @ camera.camera_to_body
    across_px = widths_px(mask, local_line)
    widths_m = across_px * z / focal
    # Ends found in the image are the crack's own; only a mask's ends need the correction.
    correction_m = 0.0 if refined else end_correction_px(float(np.mean(across_px))) * float(np.mean(z)) / focal
    step = max(1, int(np.ceil(len(in_camera) / _MAX_LINE_POINTS)))
    kept = np.unique(np.r_[np.arange(0, len(in_camera), step), len(in_camera) - 1])
    return Observation(
        position=transform_points(camera_to_world, midpoint[None])[0],
        camera_position=camera_to_world[:3, 3].copy(),
        depth_m=float(midpoint[2]),
        kind=detection.kind,
        confidence=float(detection.confidence),
        length_m=max(polyline_length(in_camera) + correction_m, 0.0),
        truncated=_is_truncated(detection.bbox, depth.shape),
        covariance=point_covariance(
            midpoint,
            depth_sigma_m=depth_sigma,
            camera=camera,
            camera_to_world=camera_to_world,
            body_to_world=body_to_world,
            params=params,
        ),
        polyline=transform_points(camera_to_world, in_camera[kept]),
        width_max_m=float(np.max(widths_m)),
        width_mean_m=float(np.mean(widths_m)),
        depth_source=model.source,
        rivet_ends=len(rivets),
    )
