"""Rigid transforms and unit quaternions (Hamilton convention, stored x y z w as in TUM files)."""

from __future__ import annotations

import numpy as np


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """(4,) quaternion x y z w -> (3, 3) rotation matrix. The quaternion is normalised first."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix -> (4,) unit quaternion x y z w with w >= 0."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    xyzw = np.array(q)
    xyzw /= np.linalg.norm(xyzw)
    return -xyzw if xyzw[3] < 0 else xyzw


def pose_matrix(translation: np.ndarray, quaternion: np.ndarray) -> np.ndarray:
    """Translation (3,) metres and quaternion (4,) x y z w -> (4, 4) float64 rigid transform."""
    pose = np.eye(4)
    pose[:3, :3] = quaternion_to_matrix(quaternion)
    pose[:3, 3] = translation
    return pose


def rotation_about(axis: str, degrees: float) -> np.ndarray:
    """(3, 3) rotation of `degrees` about the body axis 'x', 'y' or 'z' (right-handed)."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    if axis == "z":
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    raise ValueError(f"axis must be 'x', 'y' or 'z', not {axis!r}")


def transform_points(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) transform to (N, 3) points; returns (N, 3) float64."""
    points = np.asarray(points, dtype=np.float64)
    return points @ transform[:3, :3].T + transform[:3, 3]


def slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """Spherical linear interpolation between unit quaternions (x y z w) q0 (t = 0) and q1 (t = 1).

    Takes the shorter arc (q and -q are the same rotation); returns a (4,) unit quaternion.
    """
    a = np.asarray(q0, dtype=np.float64) / np.linalg.norm(q0)
    b = np.asarray(q1, dtype=np.float64) / np.linalg.norm(q1)
    cosine = float(np.dot(a, b))
    if cosine < 0.0:
        b, cosine = -b, -cosine
    if cosine > 1.0 - 1e-12:
        # Nearly the same rotation: the normalised straight line is exact to rounding and avoids 0 / 0.
        q = a + t * (b - a)
        return q / np.linalg.norm(q)
    angle = np.arccos(min(cosine, 1.0))
    return (np.sin((1.0 - t) * angle) * a + np.sin(t * angle) * b) / np.sin(angle)


def interpolate_pose(
    timestamps: np.ndarray, poses: np.ndarray, timestamp: float, *, tolerance_s: float
) -> np.ndarray | None:
    """The (4, 4) pose at `timestamp`: translation linear and rotation SLERP between the two samples around it.

    timestamps: (N,) seconds, increasing; poses: (N, 4, 4). None when no sample lies within tolerance_s of
    `timestamp` (outside the track's coverage, or in a gap of the tracking); a timestamp just outside the
    first or last sample (within tolerance_s) takes that end pose.
    """
    times = np.asarray(timestamps, dtype=np.float64)
    if times.size == 0 or np.min(np.abs(times - timestamp)) > tolerance_s:
        return None
    after = int(np.searchsorted(times, timestamp, side="left"))
    if after == 0 or after == len(times):
        return np.array(poses[min(after, len(times) - 1)], dtype=np.float64)
    before = after - 1
    span = times[after] - times[before]
    t = 0.0 if span <= 0 else (timestamp - times[before]) / span
    a, b = np.asarray(poses[before], dtype=np.float64), np.asarray(poses[after], dtype=np.float64)
    q = slerp(matrix_to_quaternion(a[:3, :3]), matrix_to_quaternion(b[:3, :3]), t)
    return pose_matrix(a[:3, 3] + t * (b[:3, 3] - a[:3, 3]), q)
