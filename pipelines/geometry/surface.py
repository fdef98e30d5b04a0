"""A robust local plane fitted to depth, in inverse depth, where a depth sensor's noise is even.

A plane n . P = d seen along the ray r = (x/z, y/z, 1) of a pixel lies at depth z = d / (n . r), so
1 / z = a * r_x + b * r_y + c is linear in the ray. A structured-light or stereo sensor's depth noise grows as
sigma_z = k z^2, which makes the noise of 1 / z the constant k: an ordinary least-squares fit in inverse
depth is the right weighting, and an iteratively re-weighted one (Tukey's biweight) shrugs off outliers
and the pixels that see into a crack or past an edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iiw.pipelines.statistics import median

_TUKEY_C = 4.685
_ITERATIONS = 8
# Normal equations square the condition number: 1e-12 here is about 1e-6 on the points themselves.
_SINGULAR_NORMAL = 1e-12


@dataclass(frozen=True)
class PlaneFit:
    """coefficients: (3,) a, b, c of 1 / z = a r_x + b r_y + c. covariance: (3, 3) of the coefficients.
    inliers: pixels with non-zero final weight; inlier_fraction: of the pixels given. residual_sigma: robust
    standard deviation of the inverse-depth residuals, 1 / m."""

    coefficients: np.ndarray
    covariance: np.ndarray
    inliers: int
    inlier_fraction: float
    residual_sigma: float

    def depth(self, rays: np.ndarray) -> np.ndarray:
        """(N,) depth in metres of the plane along (N, 2) rays r_x, r_y; NaN where the ray misses it."""
        inverse = rays @ self.coefficients[:2] + self.coefficients[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(inverse > 0, 1.0 / inverse, np.nan)

    def depth_sigma(self, rays: np.ndarray) -> np.ndarray:
        """(N,) standard deviation in metres of depth() from the coefficients' covariance."""
        design = np.column_stack([rays, np.ones(len(rays))])
        inverse_var = np.einsum("ni,ij,nj->n", design, self.covariance, design)
        return np.sqrt(np.maximum(inverse_var, 0.0)) * self.depth(rays) ** 2


def fit_inverse_depth_plane(rays: np.ndarray, depth_m: np.ndarray, *, noise_per_m2: float) -> PlaneFit | None:
    """Robust plane through (N, 2) rays with (N,) depths in metres (> 0). None with fewer than 6 points or a
    degenerate spread. noise_per_m2: the sensor's k in sigma_z = k z^2; it floors the residual scale so a
    near-perfect fit does not reject honest noise."""
    if len(depth_m) < 6:
        return None
    design = np.column_stack([rays, np.ones(len(rays))])
    target = 1.0 / depth_m
    weights = np.ones(len(target))
    scale = noise_per_m2
    for _ in range(_ITERATIONS):
        coefficients = _weighted_solve(design, target, weights)
        if coefficients is None:
            return None
        residuals = target - design @ coefficients
        kept = weights > 0
        mad = median(np.abs(residuals[kept] - median(residuals[kept])))
        scale = max(1.4826 * float(mad), noise_per_m2)
        u = residuals / (_TUKEY_C * scale)
        weights = np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
        if np.count_nonzero(weights) < 6:
            return None
    coefficients = _weighted_solve(design, target, weights)
    if coefficients is None:
        return None
    information = (design * weights[:, None]).T @ design
    covariance = np.linalg.pinv(information) * scale**2
    inliers = int(np.count_nonzero(weights))
    return PlaneFit(coefficients, covariance, inliers, inliers / len(target), float(scale))


def _weighted_solve(design: np.ndarray, target: np.ndarray, weights: np.ndarray) -> np.ndarray | None:
    """Weighted least squares through the 3x3 normal equations (a fit solves nine times for every crack of every
    frame, live included, and an (N, 3) decomposition each time would be felt); None when the weighted points
    do not span a plane (normal matrix numerically singular)."""
    weighted = design * weights[:, None]
    normal = weighted.T @ design
    singular = np.linalg.svd(normal, compute_uv=False)
    if singular[-1] <= singular[0] * _SINGULAR_NORMAL:
        return None
    return np.linalg.solve(normal, weighted.T @ target)
