"""The inspected structure fused from posed depth frames: a TSDF volume of bounded memory, shown as a coloured
point cloud."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.backproject import pixel_to_camera


def _sum_by(groups: np.ndarray, values: np.ndarray, count: int) -> np.ndarray:
    """(count, 3) sums of the (N, 3) `values` rows grouped by `groups` (N,)."""
    return np.column_stack([np.bincount(groups, weights=values[:, k], minlength=count) for k in range(3)])


# Voxel indices are packed into one int64 (21 bits per axis, offset to be non-negative): +-10 km at 1 cm voxels.
_AXIS_BITS = 21
_AXIS_OFFSET = 1 << (_AXIS_BITS - 1)


def _pack(voxels: np.ndarray) -> np.ndarray:
    shifted = (voxels + _AXIS_OFFSET).astype(np.int64)
    return (shifted[:, 0] << (2 * _AXIS_BITS)) | (shifted[:, 1] << _AXIS_BITS) | shifted[:, 2]


def _unpack(keys: np.ndarray) -> np.ndarray:
    mask = (1 << _AXIS_BITS) - 1
    return np.column_stack([(keys >> (2 * _AXIS_BITS)) & mask, (keys >> _AXIS_BITS) & mask, keys & mask]) - _AXIS_OFFSET


@dataclass(frozen=True)
class FrameVoxels:
    """One frame's contribution to a TsdfVolume: sorted unique packed voxel keys (N,) int64, and per voxel the mean
    signed distance (N,) float32 (in truncation units), mean colour (N, 3) float32, the sum (N, 3) float32 and count
    (N,) float32 of the measured surface points in it."""

    keys: np.ndarray
    distance: np.ndarray
    colour: np.ndarray
    surface_sum: np.ndarray
    surface_count: np.ndarray

    @classmethod
    def empty(cls) -> FrameVoxels:
        return cls(
            keys=np.empty(0, np.int64),
            distance=np.empty(0, np.float32),
            colour=np.empty((0, 3), np.float32),
            surface_sum=np.empty((0, 3), np.float32),
            surface_count=np.empty(0, np.float32),
        )


class TsdfVolume:
    """A sparse truncated signed distance volume fused from posed depth frames, with bounded memory.

    voxel_m: voxel edge, metres. truncation_m: the signed distance is kept within this band around each depth
    sample (at least two voxels). stride: every stride-th pixel in each direction casts its ray. max_voxels: when
    the volume grows beyond this many voxels, those updated longest ago are dropped (of one frame's, those
    furthest from the surface first), so a long flight keeps the structure near the recent path rather than
    growing without bound (each voxel costs 60 bytes).
    max_weight: observations a voxel averages over before it becomes a running average (lets it follow change).

    Each voxel holds the weighted mean signed distance (positive in front of the surface), its weight, the mean
    colour of its samples, the mean of the measured surface points that fell in it, and when it was updated.
    """

    def __init__(
        self,
        voxel_m: float = 0.01,
        truncation_m: float | None = None,
        stride: int = 6,
        max_voxels: int = 2_000_000,
        max_weight: float = 64.0,
    ):
        if not voxel_m > 0:
            raise ParameterError(f"voxel_m must be a positive size in metres, not {voxel_m!r}")
        if not (isinstance(stride, int) and stride >= 1):
            raise ParameterError(f"stride must be a whole number of pixels >= 1, not {stride!r}")
        if not (isinstance(max_voxels, int) and max_voxels >= 1):
            raise ParameterError(f"max_voxels must be a whole number >= 1, not {max_voxels!r}")
        self.voxel_m = float(voxel_m)
        self.truncation_m = max(float(truncation_m or 3 * voxel_m), 2 * self.voxel_m)
        self.stride = stride
        self.max_voxels = max_voxels
        self.max_weight = float(max_weight)
        self._keys = np.empty(0, dtype=np.int64)
        self._distance = np.empty(0, dtype=np.float32)
        self._weight = np.empty(0, dtype=np.float32)
        self._colour = np.empty((0, 3), dtype=np.float32)
        self._updated = np.empty(0, dtype=np.int64)
        self._surface_sum = np.empty((0, 3), dtype=np.float32)
        self._surface_count = np.empty(0, dtype=np.float32)
        self._frames = 0

    def __len__(self) -> int:
        return len(self._keys)

    def add(self, depth: np.ndarray, colour: np.ndarray, *, camera: CameraModel, camera_to_world: np.ndarray) -> None:
        """Fuse one frame: merge(frame_voxels(...)). depth: (H, W) float32 metres, 0 where missing. colour:
        (H, W, 3) uint8 RGB. camera_to_world: (4, 4) pose of the camera in the world."""
        self.merge(self.frame_voxels(depth, colour, camera=camera, camera_to_world=camera_to_world))

    def frame_voxels(
        self, depth: np.ndarray, colour: np.ndarray, *, camera: CameraModel, camera_to_world: np.ndarray
    ) -> FrameVoxels:
        """What one frame adds to a volume of these settings (arguments as `add`), without changing the volume:
        the costly part of `add`, which a worker can compute for the volume's owner to `merge` in frame order."""
        if depth.ndim != 2 or colour.shape != (*depth.shape, 3):
            raise ParameterError(
                f"depth must be (H, W) and colour (H, W, 3) of the same size, not {depth.shape} and {colour.shape}"
            )
        sampled = depth[:: self.stride, :: self.stride]
        rows, cols = np.nonzero(sampled > 0)
        if rows.size == 0:
            return FrameVoxels.empty()
        v, u = rows * self.stride, cols * self.stride
        z = sampled[rows, cols].astype(np.float64)
        # Each ray's surface point in world axes relative to the camera centre; the points along the ray through
        # the band are that vector scaled to depth z + step (one transform per ray, not per sample).
        pose = np.asarray(camera_to_world, dtype=np.float64)
        ray = pixel_to_camera(u, v, z, camera=camera) @ pose[:3, :3].T
        steps = np.arange(-self.truncation_m, self.truncation_m + 1e-9, self.voxel_m)
        steps -= steps[np.argmin(np.abs(steps))]  # one step exactly on the measured surface
        scale = (z[:, None] + steps[None, :]) / z[:, None]
        keep = (scale > 0).reshape(-1)
        world = (ray[:, None, :] * scale[..., None]).reshape(-1, 3)[keep] + pose[:3, 3]
        keys = _pack(np.floor(world / self.voxel_m).astype(np.int64))
        distance = np.broadcast_to(-steps / self.truncation_m, scale.shape).reshape(-1)[keep]
        ray_of_sample = np.repeat(np.arange(len(z)), len(steps))[keep]
        on_surface = (distance == 0.0).astype(np.float64)
        unique, inverse = np.unique(keys, return_inverse=True)
        n = len(unique)
        counts = np.bincount(inverse, minlength=n).astype(np.float32)
        frame_distance = (np.bincount(inverse, weights=distance, minlength=n) / counts).astype(np.float32)
        frame_colour = _sum_by(inverse, colour[v, u].astype(np.float64)[ray_of_sample], n) / counts[:, None]
        surface_sum = _sum_by(inverse, world * on_surface[:, None], n)
        surface_count = np.bincount(inverse, weights=on_surface, minlength=n)
        return FrameVoxels(
            keys=unique,
            distance=frame_distance,
            colour=frame_colour.astype(np.float32),
            surface_sum=surface_sum.astype(np.float32),
            surface_count=surface_count.astype(np.float32),
        )

    def merge(self, voxels: FrameVoxels) -> None:
        """Fuse one frame's FrameVoxels (from frame_voxels of a volume with the same settings)."""
        self._frames += 1
        if len(voxels.keys):
            self._merge(
                voxels.keys,
                voxels.distance,
                np.ones(len(voxels.keys), np.float32),
                voxels.colour,
                voxels.surface_sum,
                voxels.surface_count,
            )

    def _merge(
        self,
        keys: np.ndarray,
        distance: np.ndarray,
        weight: np.ndarray,
        colour: np.ndarray,
        surface_sum: np.ndarray,
        surface_count: np.ndarray,
    ) -> None:
        """Fold one frame's voxels (sorted unique `keys`) into the volume: known voxels averaged in place, new ones
        inserted where they sort (np.insert, linear in the volume, rather than sorting it again)."""
        where = np.searchsorted(self._keys, keys)
        if len(self._keys):
            known = self._keys[np.minimum(where, len(self._keys) - 1)] == keys
        else:
            known = np.zeros(len(keys), dtype=bool)
        at = where[known]
        w_old, w_new = self._weight[at], weight[known]
        total = w_old + w_new
        self._distance[at] = (self._distance[at] * w_old + distance[known] * w_new) / total
        self._colour[at] = (self._colour[at] * w_old[:, None] + colour[known] * w_new[:, None]) / total[:, None]
        self._weight[at] = np.minimum(total, self.max_weight)
        self._updated[at] = self._frames
        self._surface_sum[at] += surface_sum[known]
        self._surface_count[at] += surface_count[known]
        fresh = ~known
        if fresh.any():
            into = where[fresh]
            self._keys = np.insert(self._keys, into, keys[fresh])
            self._distance = np.insert(self._distance, into, distance[fresh])
            self._weight = np.insert(self._weight, into, weight[fresh])
            self._colour = np.insert(self._colour, into, colour[fresh], axis=0)
            self._updated = np.insert(self._updated, into, self._frames)
            self._surface_sum = np.insert(self._surface_sum, into, surface_sum[fresh], axis=0)
            self._surface_count = np.insert(self._surface_count, into, surface_count[fresh])
        if len(self._keys) > self.max_voxels:
            # Keep the most recently updated voxels; of one frame's, those nearest the surface.
            keep = np.lexsort((np.abs(self._distance), -self._updated))[: self.max_voxels]
            keep.sort()
            for name in ("_keys", "_distance", "_weight", "_colour", "_updated", "_surface_sum", "_surface_count"):
                setattr(self, name, getattr(self, name)[keep])

    def _surface(self, min_weight: float) -> np.ndarray:
        return (np.abs(self._distance) * self.truncation_m <= self.voxel_m / 2) & (self._weight >= min_weight)

    def points(self, min_weight: float = 1.0) -> np.ndarray:
        """(N, 3) float32 world metres, one per voxel the surface passes through (|distance| within half a voxel)
        seen at least min_weight times: the mean of the measured points in it, else the voxel's centre."""
        surface = self._surface(min_weight)
        centres = (_unpack(self._keys[surface]) + 0.5) * self.voxel_m
        count = self._surface_count[surface][:, None]
        measured = self._surface_sum[surface] / np.maximum(count, 1.0)
        return np.where(count > 0, measured, centres).astype(np.float32)

    def colours(self, min_weight: float = 1.0) -> np.ndarray:
        """(N, 3) uint8 RGB of points(min_weight), in the same order."""
        return np.clip(np.rint(self._colour[self._surface(min_weight)]), 0, 255).astype(np.uint8)
