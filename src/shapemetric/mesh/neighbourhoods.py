"""Gaussian-weighted neighbourhood averages and local maxima over all close pairs, in O(n k).

One KD-tree self-join lists every pair of points closer than a radius once; compiled loops
over that list accumulate several Gaussians at once and find local maxima. Points are
reordered along the tree's leaves first, so neighbours get nearby indices and the loops stay
in cache. Used by the ``mc`` and ``ms`` saliency baselines.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
from scipy.spatial import cKDTree

#: Gaussians are cut off at this many standard deviations unless told otherwise
CUTOFF = 2.0


@numba.njit(cache=True)
def _accumulate(pairs, points, values, radius2, inverse2var, numerator, denominator):
    """Add both directions of every pair to the Gaussian sums of every scale that reaches it.

    ``radius2`` is ascending; scale k takes the pairs with squared distance <= radius2[k].
    """
    scales = radius2.shape[0]
    for p in range(pairs.shape[0]):
        i = pairs[p, 0]
        j = pairs[p, 1]
        dx = points[i, 0] - points[j, 0]
        dy = points[i, 1] - points[j, 1]
        dz = points[i, 2] - points[j, 2]
        d2 = dx * dx + dy * dy + dz * dz
        k = scales - 1
        while k >= 0 and d2 <= radius2[k]:
            w = np.exp(-d2 * inverse2var[k])
            denominator[k, i] += w
            denominator[k, j] += w
            numerator[k, i] += w * values[j]
            numerator[k, j] += w * values[i]
            k -= 1


@numba.njit(cache=True)
def _clear_non_maxima(pairs, points, maps, radius2, is_max):
    """is_max[k, i] becomes False when a vertex within sqrt(radius2[k]) has a larger maps[k]."""
    scales = radius2.shape[0]
    for p in range(pairs.shape[0]):
        i = pairs[p, 0]
        j = pairs[p, 1]
        dx = points[i, 0] - points[j, 0]
        dy = points[i, 1] - points[j, 1]
        dz = points[i, 2] - points[j, 2]
        d2 = dx * dx + dy * dy + dz * dz
        for k in range(scales):
            if d2 <= radius2[k]:
                if maps[k, i] < maps[k, j]:
                    is_max[k, i] = False
                elif maps[k, j] < maps[k, i]:
                    is_max[k, j] = False


class Neighbourhoods:
    """All pairs of points closer than a radius, points reordered along the KD-tree's leaves
    (neighbours get nearby indices, so the compiled loops stay in cache)."""

    def __init__(self, points: np.ndarray, radius: float):
        self.order = cKDTree(points).indices
        self.points = np.ascontiguousarray(points[self.order], dtype=np.float64)
        self.pairs = cKDTree(self.points).query_pairs(radius, output_type="ndarray")

    def averages(self, values: np.ndarray, sigmas: np.ndarray, cutoff: float) -> np.ndarray:
        """(K, n) Gaussian averages of ``values`` (tree order), ``sigmas`` ascending."""
        n = len(self.points)
        numerator = np.tile(values, (len(sigmas), 1))
        denominator = np.ones((len(sigmas), n))
        _accumulate(
            self.pairs,
            self.points,
            values,
            (cutoff * sigmas) ** 2,
            0.5 / sigmas**2,
            numerator,
            denominator,
        )
        return numerator / denominator

    def local_maxima(self, maps: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(K, n) bool: maps[k] is at least as large as within radii[k] (tree order)."""
        is_max = np.ones(maps.shape, dtype=np.bool_)
        _clear_non_maxima(self.pairs, self.points, maps, radii**2, is_max)
        return is_max


def gaussian_neighbourhood_averages(
    points: np.ndarray, values: np.ndarray, sigmas: Sequence[float], cutoff: float = CUTOFF
) -> np.ndarray:
    """Lee et al.'s G(C, sigma) at every point, for several sigma, in O(n k).

    Parameters
    ----------
    points : (n, 3) float
    values : (n,) float
    sigmas : (K,) positive floats, in the units of ``points``.
    cutoff : float
        Only points within ``cutoff * sigma`` (inclusive) count; the point itself always does.

    Returns
    -------
    (K, n) float64
        ``sum_j values[j] w_ij / sum_j w_ij`` with ``w_ij = exp(-|p_i - p_j|^2 / (2 sigma^2))``
        over ``|p_i - p_j| <= cutoff sigma``, in the order of ``sigmas``.
    """
    points = np.asarray(points, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    sigmas = np.asarray(sigmas, dtype=np.float64)
    if sigmas.ndim != 1 or not np.all(sigmas > 0):
        raise ValueError("sigmas should be a sequence of positive numbers")
    ascending = np.argsort(sigmas)
    near = Neighbourhoods(points, cutoff * sigmas.max())
    result = np.empty((len(sigmas), len(points)))
    result[np.ix_(ascending, near.order)] = near.averages(
        values[near.order], sigmas[ascending], cutoff
    )
    return result
