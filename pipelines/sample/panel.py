"""Where the synthetic aircraft skin panel lies in the world, and how its texture maps onto it.

The panel is the plane x = PANEL_X (world z up), seen from x < PANEL_X. Its texture is an image with one
texel per millimetre: column u grows toward -y and row v toward -z, so a camera looking along +x with its
x axis along -y (the ACIS rig on a level body) sees the texture the right way round. Panel coordinates
(u, v) are millimetres in that texture, texel centres at integers.
"""

from __future__ import annotations

import numpy as np

PANEL_X = 1.0
Y_MIN, Y_MAX = -1.5, 1.5
Z_MIN, Z_MAX = 0.35, 1.65
METRES_PER_TEXEL = 0.001

TEXTURE_WIDTH = round((Y_MAX - Y_MIN) / METRES_PER_TEXEL) + 1
TEXTURE_HEIGHT = round((Z_MAX - Z_MIN) / METRES_PER_TEXEL) + 1


def panel_to_world(uv_mm: np.ndarray) -> np.ndarray:
    """(N, 2) panel coordinates u, v in millimetres -> (N, 3) float64 world points in metres on the panel."""
    uv = np.asarray(uv_mm, dtype=np.float64).reshape(-1, 2)
    return np.column_stack(
        [
            np.full(len(uv), PANEL_X),
            Y_MAX - uv[:, 0] * METRES_PER_TEXEL,
            Z_MAX - uv[:, 1] * METRES_PER_TEXEL,
        ]
    )


def world_to_panel(y: float, z: float) -> tuple[float, float]:
    """World y, z (metres) of a point on the panel -> its panel coordinates u, v in millimetres."""
    return (Y_MAX - y) / METRES_PER_TEXEL, (Z_MAX - z) / METRES_PER_TEXEL


def texel_to_world_matrix(plane_x: float = PANEL_X) -> np.ndarray:
    """(4, 3) float64 matrix taking homogeneous texel coordinates (u, v, 1) to homogeneous world points, the
    texture laid on the plane world x = plane_x (the panel's own by default)."""
    s = METRES_PER_TEXEL
    return np.array([[0.0, 0.0, plane_x], [-s, 0.0, Y_MAX], [0.0, -s, Z_MAX], [0.0, 0.0, 1.0]])
