"""A coloured point cloud of the inspected structure, built from posed depth frames and voxel-downsampled."""
from __future__ import annotations

import numpy as np

from pipelines.errors import ParameterError
from pipelines.frames import CameraModel
from pipelines.geometry.backproject import pixel_to_camera
from pipelines.geometry.poses import transform_points


class StructureAccumulator:
    """Accumulates depth frames into one point per occupied voxel.

    voxel_m: voxel edge in metres. stride: every stride-th pixel in each direction is back-projected.
    Each voxel keeps the mean position and mean colour of every point that fell into it, over all frames.
    """

    def __init__(self, voxel_m: float = 0.01, stride: int = 4):
        if not voxel_m > 0:
            raise ParameterError(f"voxel_m must be a positive size in metres, not {voxel_m!r}")
        if not (isinstance(stride, int) and stride >= 1):
            raise ParameterError(f"stride must be a whole number of pixels >= 1, not {stride!r}")
        self.voxel_m = float(voxel_m)
        self.stride = stride
        self._voxels = np.empty((0, 3), dtype=np.int64)
        self._position_sums = np.empty((0, 3), dtype=np.float64)
        self._colour_sums = np.empty((0, 3), dtype=np.float64)
        self._counts = np.empty(0, dtype=np.int64)

    def add(self, depth: np.ndarray, colour: np.ndarray, *, camera: CameraModel, camera_to_world: np.ndarray) -> None:
        """Add one frame. depth: (H, W) float32 metres, 0 where missing. colour: (H, W, 3) uint8 RGB.
        camera_to_world: (4, 4) pose of the camera in the world."""
        if depth.ndim != 2 or colour.shape != (*depth.shape, 3):
            raise ParameterError(
                f"depth must be (H, W) and colour (H, W, 3) of the same size, not {depth.shape} and {colour.shape}"
            )
        sampled = depth[:: self.stride, :: self.stride]
        rows, cols = np.nonzero(sampled > 0)
        v, u = rows * self.stride, cols * self.stride
        in_camera = pixel_to_camera(u, v, sampled[rows, cols].astype(np.float64), camera=camera)
        in_world = transform_points(camera_to_world, in_camera)
        voxels = np.floor(in_world / self.voxel_m).astype(np.int64)
        self._merge(voxels, in_world, colour[v, u].astype(np.float64), np.ones(len(u), dtype=np.int64))

    def _merge(
        self, voxels: np.ndarray, position_sums: np.ndarray, colour_sums: np.ndarray, counts: np.ndarray
    ) -> None:
        # Re-reducing the union each frame keeps memory at one row per voxel rather than per point.
        voxels = np.concatenate([self._voxels, voxels])
        unique, inverse = np.unique(voxels, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        self._voxels = unique
        self._position_sums = _sum_by(inverse, np.concatenate([self._position_sums, position_sums]), len(unique))
        self._colour_sums = _sum_by(inverse, np.concatenate([self._colour_sums, colour_sums]), len(unique))
        merged_counts = np.bincount(inverse, weights=np.concatenate([self._counts, counts]), minlength=len(unique))
        self._counts = merged_counts.astype(np.int64)

    def points(self) -> np.ndarray:
        """(N, 3) float32 world metres, the mean position in each occupied voxel."""
        return (self._position_sums / self._counts[:, None]).astype(np.float32)

    def colours(self) -> np.ndarray:
        """(N, 3) uint8 RGB, the mean colour in each occupied voxel, in the order of points()."""
        return np.rint(self._colour_sums / self._counts[:, None]).astype(np.uint8)


def _sum_by(groups: np.ndarray, values: np.ndarray, count: int) -> np.ndarray:
    """(count, 3) sums of the (N, 3) `values` rows grouped by `groups` (N,)."""
    return np.column_stack([np.bincount(groups, weights=values[:, k], minlength=count) for k in range(3)])
