"""Which frames of a flight could have seen a finding.

A frame could have seen a finding's crack line when the line lies in front of the camera and projects into the
image (at least half of it, margin_px inside the border), the frame's depth agrees with the line there (it is not
hidden behind something nearer, and the surface is where the line is), and the crack is resolved: its width at
that range spans at least min_width_px pixels, the finest crack the detector finds. Of those frames, the ones
with a detection fused into the finding saw it; the rest could have and did not. Numpy only.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from iiw.pipelines.frames import CameraModel, Frame

# Depth is kept for every DEPTH_STEP-th pixel in each direction (25 kB a frame at 848 x 480): the visibility test
# looks at the surface under a crack line, smooth over a few pixels, and a long flight's full depth images would
# not fit in memory.
DEPTH_STEP = 8
# Points closer to the camera than this (metres) count as behind it.
_MIN_DEPTH_M = 0.05
# A line is in view when at least this share of its points projects inside the image, and its depth agrees
# with the frame's when at least this share of its points with depth does.
_MIN_SHARE = 0.5
# The depth may differ from the line's by this many sigmas of the depth noise (k z^2) and still agree...
_DEPTH_SIGMAS = 3.0
# ...and by at least this much (metres): the fused position itself is uncertain by a few millimetres.
_DEPTH_FLOOR_M = 0.01


@dataclass(frozen=True)
class FrameView:
    """What the visibility test needs of one frame: everything, so that a flight's frame results carry it to
    fusion wherever they were processed.

    index: the frame's index in its recording. camera: its camera. camera_to_world: (4, 4) float64 camera pose.
    depth: (h, w) float32 metres, every depth_step-th row and column of the frame's depth registered to colour (0
    where missing), or None for a frame without depth (its lines are taken as unoccluded).
    """

    index: int
    camera: CameraModel
    camera_to_world: np.ndarray
    depth: np.ndarray | None
    depth_step: int = DEPTH_STEP


def frame_view(
    frame: Frame, *, camera: CameraModel, depth: np.ndarray | None = None, depth_step: int = DEPTH_STEP
) -> FrameView:
    """The FrameView of `frame`. depth: (H, W) float32 metres to use instead of the frame's own (depth computed
    from its stereo pair)."""
    depth = frame.depth if depth is None else depth
    kept = None if depth is None else np.ascontiguousarray(depth[::depth_step, ::depth_step], dtype=np.float32)
    return FrameView(
        index=frame.index,
        camera=camera,
        camera_to_world=frame.camera_to_world(camera),
        depth=kept,
        depth_step=depth_step,
    )


@dataclass(frozen=True)
class Evidence:
    """A finding's frames, each a sorted tuple of frame indices.

    detected: frames with a detection fused into the finding. missed: frames that could have seen it (in view,
    depth agreeing, resolved) and have no detection of it. occluded: in view, but the frame's depth disagrees with
    the line. unresolved: in view and unoccluded, but the crack is narrower there than the detector resolves.
    """

    detected: tuple[int, ...]
    missed: tuple[int, ...]
    occluded: tuple[int, ...] = ()
    unresolved: tuple[int, ...] = ()

    @property
    def frames_detected(self) -> int:
        return len(self.detected)

    @property
    def frames_in_view(self) -> int:
        """Frames that could have seen the finding: those that did, and those that could have and did not."""
        return len(self.detected) + len(self.missed)

    def record(self) -> dict:
        """The stored and served form: counts and frame lists."""
        return {
            "frames_in_view": self.frames_in_view,
            "frames_detected": self.frames_detected,
            "detected": list(self.detected),
            "missed": list(self.missed),
            "occluded": list(self.occluded),
            "unresolved": list(self.unresolved),
        }


def project_points(points: np.ndarray, *, camera: CameraModel, camera_to_world: np.ndarray) -> np.ndarray:
    """(N, 3) world points (metres) -> (N, 3) float64 columns u, v (pixels, with the camera's OpenCV distortion
    applied) and z (metres along the optical axis; u and v are meaningless where z <= 0)."""
    world_to_camera = np.linalg.inv(np.asarray(camera_to_world, dtype=np.float64))
    p = np.asarray(points, dtype=np.float64) @ world_to_camera[:3, :3].T + world_to_camera[:3, 3]
    z = p[:, 2]
    safe = np.where(np.abs(z) > 1e-12, z, 1e-12)
    x, y = _distorted(p[:, 0] / safe, p[:, 1] / safe, camera.distortion)
    return np.column_stack([camera.fx * x + camera.cx, camera.fy * y + camera.cy, z])


def _distorted(x: np.ndarray, y: np.ndarray, coefficients: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's distortion model (k1 k2 p1 p2 [k3 [k4 k5 k6]]) on normalised coordinates."""
    if not len(coefficients):
        return x, y
    k1, k2, p1, p2, k3, k4, k5, k6 = (list(coefficients) + [0.0] * 8)[:8]
    r2 = x * x + y * y
    radial = (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / (1 + k4 * r2 + k5 * r2**2 + k6 * r2**3)
    return (
        x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
        y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
    )


def frame_verdict(
    line: np.ndarray,
    *,
    view: FrameView,
    width_m: float | None,
    margin_px: float,
    min_width_px: float,
    depth_noise_per_m2: float,
) -> str:
    """Whether one frame could have seen the crack `line` ((N, 3) world metres; one row for a point finding):
    'in_view', 'outside' (behind the camera or out of the image), 'occluded' (the frame's depth disagrees with
    the line) or 'unresolved' (narrower than min_width_px at that range; width_m None skips the test)."""
    camera = view.camera
    projected = project_points(line, camera=camera, camera_to_world=view.camera_to_world)
    u, v, z = projected.T
    if np.any(z <= _MIN_DEPTH_M):
        return "outside"
    inside = (u >= margin_px) & (u <= camera.width - 1 - margin_px) & (v >= margin_px)
    inside &= v <= camera.height - 1 - margin_px
    if inside.mean() < _MIN_SHARE:
        return "outside"
    if view.depth is not None and not _depth_agrees(
        view.depth, view.depth_step, u[inside], v[inside], z[inside], depth_noise_per_m2
    ):
        return "occluded"
    focal = float(np.sqrt(camera.fx * camera.fy))
    if width_m is not None and width_m * focal / float(np.median(z)) < min_width_px:
        return "unresolved"
    return "in_view"


def _depth_agrees(
    depth: np.ndarray, depth_step: int, u: np.ndarray, v: np.ndarray, z: np.ndarray, noise_per_m2: float
) -> bool:
    """Whether the kept depth (FrameView.depth, every depth_step-th pixel) agrees with the depths z at u, v."""
    rows = np.clip(np.rint(v / depth_step).astype(int), 0, depth.shape[0] - 1)
    cols = np.clip(np.rint(u / depth_step).astype(int), 0, depth.shape[1] - 1)
    measured = depth[rows, cols].astype(np.float64)
    valid = measured > 0
    if not valid.any():
        return True  # nothing says otherwise
    tolerance = np.maximum(_DEPTH_SIGMAS * noise_per_m2 * z[valid] ** 2, _DEPTH_FLOOR_M)
    return float(np.mean(np.abs(measured[valid] - z[valid]) <= tolerance)) >= _MIN_SHARE


def finding_evidence(
    line: np.ndarray,
    *,
    detected: Iterable[int],
    views: Sequence[FrameView],
    width_m: float | None,
    margin_px: float,
    min_width_px: float,
    depth_noise_per_m2: float,
) -> Evidence:
    """The Evidence of a finding with crack `line` ((N, 3) world metres) detected in the frames `detected`
    (frame indices), over the frames `views`. A frame that detected it counts as having seen it whatever the
    test says of it (a detection is proof); the other frames are sorted by frame_verdict."""
    seen = set(detected)
    sorted_frames: dict[str, list[int]] = {"in_view": [], "outside": [], "occluded": [], "unresolved": []}
    for view in views:
        if view.index in seen:
            continue
        verdict = frame_verdict(
            line,
            view=view,
            width_m=width_m,
            margin_px=margin_px,
            min_width_px=min_width_px,
            depth_noise_per_m2=depth_noise_per_m2,
        )
        sorted_frames[verdict].append(view.index)
    return Evidence(
        detected=tuple(sorted(seen)),
        missed=tuple(sorted(sorted_frames["in_view"])),
        occluded=tuple(sorted(sorted_frames["occluded"])),
        unresolved=tuple(sorted(sorted_frames["unresolved"])),
    )
