"""Body poses of the sample flights: a level vehicle sweeping across the panel with a little pose jitter."""

from __future__ import annotations

from typing import Literal

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.geometry.poses import rotation_about
from iiw.pipelines.sample.panel import PANEL_X

Trajectory = Literal["line", "zigzag"]

FRAME_INTERVAL_S = 0.1
# Camera (y, z) waypoints in metres, visited in order; the camera looks along +x, so -y is to its right.
_WAYPOINTS: dict[str, np.ndarray] = {
    "line": np.array([[0.6, 1.0], [-0.6, 1.0]]),
    "zigzag": np.array([[0.45, 1.14], [-0.45, 1.14], [-0.45, 1.0], [0.45, 1.0], [0.45, 0.86], [-0.45, 0.86]]),
}
_STANDOFF_M = 1.0
_STANDOFF_SWING_M = 0.07
_STANDOFF_PERIOD_M = 1.3
_POSITION_JITTER_M = 0.002
_ANGLE_JITTER_DEG = 0.25


def body_poses(
    trajectory: Trajectory,
    *,
    frames: int,
    camera_to_body: np.ndarray,
    rng: np.random.Generator,
    standoff_m: float = _STANDOFF_M,
) -> list[np.ndarray]:
    """`frames` (4, 4) float64 body-to-world poses, evenly spaced along the trajectory's path.

    The body is level (x toward the panel, z up) apart from the jitter; the camera, placed by
    camera_to_body, keeps standoff_m +- 7 % (0.93-1.07 m by default) from the panel, the distance swinging
    slowly along the path.
    """
    if trajectory not in _WAYPOINTS:
        raise ParameterError(f"trajectory must be one of {sorted(_WAYPOINTS)}, not {trajectory!r}")
    if frames < 1:
        raise ParameterError(f"frames must be at least 1, not {frames}")
    waypoints = _WAYPOINTS[trajectory]
    ends = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])
    travelled = np.linspace(0.0, ends[-1], frames)
    y = np.interp(travelled, ends, waypoints[:, 0])
    z = np.interp(travelled, ends, waypoints[:, 1])
    phase = rng.uniform(0.0, 2 * np.pi)
    swing = np.sin(2 * np.pi * travelled / _STANDOFF_PERIOD_M + phase)
    standoff = standoff_m * (1.0 + _STANDOFF_SWING_M / _STANDOFF_M * swing)
    poses = []
    for i in range(frames):
        camera_position = np.array([PANEL_X - standoff[i], y[i], z[i]])
        yaw, pitch, roll = rng.normal(0.0, _ANGLE_JITTER_DEG, 3)
        pose = np.eye(4)
        pose[:3, :3] = rotation_about("z", yaw) @ rotation_about("y", pitch) @ rotation_about("x", roll)
        pose[:3, 3] = camera_position - camera_to_body[:3, 3] + rng.normal(0.0, _POSITION_JITTER_M, 3)
        poses.append(pose)
    return poses
