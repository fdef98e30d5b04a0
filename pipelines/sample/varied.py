"""The per-frame draws of a Variation and what they do to a rendered view: exposure, glare, motion blur, depth
bias, correlated depth noise, depth dropouts and the recorded pose's error.

Each knob draws from a random stream of its own, so setting one knob never changes what another draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.poses import rotation_about
from iiw.pipelines.sample.noise import glare, motion_blur, patch_dropout, sense_depth, smooth_field
from iiw.pipelines.sample.variation import Variation

_KNOB_STREAM, _GLARE_STREAM, _POSE_ERROR_STREAM, _DEPTH_FIELD_STREAM, _DROPOUT_STREAM = range(14, 19)
# Correlated depth noise: the D455's error field is blotchy on the scale of its matching windows and beyond.
_DEPTH_FIELD_SCALE_PX = 40.0


@dataclass(frozen=True)
class FrameKnobs:
    """One frame's draws. exposure_gain: gain on the frame (the flight's exposure times its flicker). blur_px,
    blur_angle_rad: motion blur length and direction in the image (x right, y down). depth_bias_per_m2: the
    frame's depth bias b, depth += b z^2."""

    exposure_gain: float
    blur_px: float
    blur_angle_rad: float
    depth_bias_per_m2: float


def draw_frame_knobs(
    variation: Variation, *, seed: int, poses: list[np.ndarray], camera: CameraModel
) -> tuple[FrameKnobs, ...]:
    """One FrameKnobs per (4, 4) body-to-world pose; blur runs along the camera's motion to the next frame."""
    rng = np.random.default_rng([seed, _KNOB_STREAM])
    count = len(poses)
    exposure = variation.exposure if variation.exposure is not None else 1.0
    flicker = rng.standard_normal(count) * (variation.exposure_flicker or 0.0)
    blur = rng.uniform(0.0, variation.motion_blur_px or 0.0, count)
    bias = rng.standard_normal(count) * (variation.depth_bias_per_m2 or 0.0)
    cameras = [pose @ camera.camera_to_body for pose in poses]
    knobs = []
    for i in range(count):
        j, k = (i, i + 1) if i + 1 < count else (max(i - 1, 0), i)
        motion = cameras[i][:3, :3].T @ (cameras[k][:3, 3] - cameras[j][:3, 3])
        angle = float(np.arctan2(motion[1], motion[0])) if np.hypot(motion[0], motion[1]) > 0 else 0.0
        gain = float(np.clip(exposure * (1.0 + flicker[i]), 0.2, 3.0))
        knobs.append(FrameKnobs(gain, float(blur[i]), angle, float(bias[i])))
    return tuple(knobs)


def draw_glare(variation: Variation, *, seed: int, camera: CameraModel) -> np.ndarray | None:
    """(H, W) float32 radiance of the lamp's specular spots, fixed in the image; None without glare."""
    if not variation.glare:
        return None
    rng = np.random.default_rng([seed, _GLARE_STREAM])
    count = variation.glare
    spots = np.column_stack(
        [
            rng.uniform(0.1, 0.9, count) * camera.width,
            rng.uniform(0.1, 0.9, count) * camera.height,
            rng.uniform(15.0, 80.0, count),
            rng.uniform(40.0, 160.0, count),
        ]
    )
    return glare((camera.height, camera.width), spots)


def recorded_poses(variation: Variation, *, seed: int, poses: list[np.ndarray]) -> list[np.ndarray]:
    """The poses the navigation records: the true (4, 4) poses with variation.pose_error's error on each."""
    if variation.pose_error is None:
        return poses
    position_std, angle_std = variation.pose_error
    rng = np.random.default_rng([seed, _POSE_ERROR_STREAM])
    recorded = []
    for pose in poses:
        yaw, pitch, roll = rng.normal(0.0, angle_std, 3)
        error = np.eye(4)
        error[:3, :3] = rotation_about("z", yaw) @ rotation_about("y", pitch) @ rotation_about("x", roll)
        error[:3, 3] = rng.normal(0.0, position_std, 3)
        recorded.append(pose @ error)
    return recorded


def varied_radiance(radiance: np.ndarray, *, glare: np.ndarray | None, knobs: FrameKnobs) -> np.ndarray:
    """(H, W, 3) float32: the uint8 view with the glare added and smeared by the frame's motion blur."""
    image = radiance.astype(np.float32)
    if glare is not None:
        image += glare[..., None]
    return motion_blur(image, length_px=knobs.blur_px, angle_rad=knobs.blur_angle_rad)


def sense_varied_depth(
    exact: np.ndarray,
    *,
    rng: np.random.Generator,
    noise_per_m2: float,
    variation: Variation,
    knobs: FrameKnobs,
    seed: int,
    index: int,
) -> np.ndarray:
    """(H, W) float32 sensor depth of frame `index`: the default sensor's noise and holes, plus the frame's bias,
    the correlated noise field and the patch dropouts."""
    error: np.ndarray | np.float32 | None = None
    if variation.depth_bias_per_m2 is not None:
        error = np.float32(knobs.depth_bias_per_m2)
    if variation.correlated_depth_noise_per_m2:
        field_rng = np.random.default_rng([seed, _DEPTH_FIELD_STREAM, index])
        field = smooth_field(exact.shape, field_rng, scale_px=_DEPTH_FIELD_SCALE_PX)
        error = (0.0 if error is None else error) + np.float32(variation.correlated_depth_noise_per_m2) * field
    depth = sense_depth(exact, rng=rng, noise_per_m2=noise_per_m2, error_per_m2=error)
    if variation.dropout:
        lost = patch_dropout(
            exact.shape, np.random.default_rng([seed, _DROPOUT_STREAM, index]), fraction=variation.dropout
        )
        depth[lost] = 0.0
    return depth
