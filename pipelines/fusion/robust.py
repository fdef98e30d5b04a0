"""The robust, covariance-weighted mean that multi-view fusion places a finding with."""

from __future__ import annotations

import numpy as np

from iiw.pipelines.statistics import median

# Members within _FULL_WEIGHT_SIGMAS (Mahalanobis, scaled by the members' robust spread) count fully; beyond,
# their weight falls smoothly (a biweight taper) to zero at _ZERO_WEIGHT_SIGMAS.
_FULL_WEIGHT_SIGMAS = 3.0
_ZERO_WEIGHT_SIGMAS = 6.0
# The median of a chi distribution with 3 degrees of freedom: what the median Mahalanobis distance of honest
# covariances is.
_CHI3_MEDIAN = 1.538
_FUSION_ITERATIONS = 10
# A nanometre: far below any position's uncertainty, so further iterations change nothing that matters.
_CONVERGED_M = 1e-9


def robust_mean(positions: np.ndarray, covariances: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robust information-form mean of (N, 3) positions with (N, 3, 3) covariances.

    Starts at the coordinate-wise median; a member's weight is 1 up to 3 sigmas (Mahalanobis distance, in units
    of the members' own spread when that is wider than the covariances say) and tapers to 0 at 6, so an
    observation placed at a wrong depth is dropped without over-confident covariances dropping good ones.
    Returns the (3,) mean and its (3, 3) covariance, the latter multiplied by the reduced chi-square of the
    weighted residuals when that exceeds 1.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if len(positions) == 1:
        # What the iteration below converges to at once; fusion asks it of every new observation, live included.
        return positions[0].copy(), np.array(covariances[0], dtype=np.float64)
    information = np.linalg.inv(np.asarray(covariances, dtype=np.float64))
    weights = np.ones(len(positions))
    mean = median(positions)
    for _ in range(_FUSION_ITERATIONS):
        previous = mean
        offsets = positions - mean
        mahalanobis = np.sqrt(np.einsum("ni,nij,nj->n", offsets, information, offsets))
        spread = max(1.0, float(median(mahalanobis)) / _CHI3_MEDIAN)
        u = np.clip((mahalanobis / spread - _FULL_WEIGHT_SIGMAS) / (_ZERO_WEIGHT_SIGMAS - _FULL_WEIGHT_SIGMAS), 0, 1)
        weights = (1.0 - u * u) ** 2
        if not weights.any():
            weights = np.ones(len(positions))
        total = np.einsum("n,nij->ij", weights, information)
        mean = np.linalg.solve(total, np.einsum("n,nij,nj->i", weights, information, positions))
        if np.max(np.abs(mean - previous)) < _CONVERGED_M:
            break
    total = np.einsum("n,nij->ij", weights, information)
    covariance = np.linalg.inv(total)
    if len(positions) > 1:
        offsets = positions - mean
        chi_square = float(np.einsum("n,ni,nij,nj->", weights, offsets, information, offsets))
        covariance *= max(1.0, chi_square / (3 * (len(positions) - 1)))
    return mean, covariance
