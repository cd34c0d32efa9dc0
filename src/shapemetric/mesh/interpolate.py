"""Carry values from scattered samples to other points by Gaussian filtering (eq. 3.2)."""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from shapemetric.mesh.neighbour_count import mean_neighbour_count

#: kernel evaluations per block of targets (bounds the memory to about 100 MB)
PAIRS_PER_BLOCK = 4_000_000


def gaussian_interpolate(
    sample_points: np.ndarray,
    sample_values: np.ndarray,
    targets: np.ndarray,
    sigma: float,
    cutoff: float = 3.0,
    sample_weights: np.ndarray | None = None,
) -> np.ndarray:
    """Gaussian-weighted average of the samples closer than ``cutoff * sigma`` to each target.

    xi_v = sum_i w_i exp(-|p_v - p_i|^2 / 2 sigma^2) phi_i / sum_i w_i exp(...), the sum over
    the open ball of radius cutoff sigma (eq. 3.2 of the thesis has w_i = 1). A target with no
    sample that close takes the value of its nearest sample. The pairs are listed by
    ``cKDTree.sparse_distance_matrix`` in blocks of targets, so memory stays bounded however
    many samples fall within reach.

    Parameters
    ----------
    sample_points : (N, 3) float
    sample_values : (N,) or (N, k) float, one value (or k maps) per sample.
    targets : (V, 3) float, same units as the samples.
    sigma : float > 0, same units.
    cutoff : float, in units of sigma.
    sample_weights : (N,) float >= 0, optional; a weight per sample (1 by default).

    Returns
    -------
    (V,) or (V, k) float64
    """
    sample_values = np.asarray(sample_values, dtype=np.float64)
    targets = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
    if len(targets) == 0:
        return np.empty((0,) + sample_values.shape[1:])
    tree = cKDTree(sample_points)
    radius = cutoff * sigma
    reach = max(mean_neighbour_count(tree, targets, radius), 1.0)
    block = int(np.clip(PAIRS_PER_BLOCK / reach, 64, max(len(targets), 64)))
    result = np.empty((len(targets),) + sample_values.shape[1:])
    for start in range(0, len(targets), block):
        chunk = targets[start : start + block]
        pairs = cKDTree(chunk).sparse_distance_matrix(tree, radius, output_type="ndarray")
        inside = pairs["v"] < radius
        rows, cols = pairs["i"][inside], pairs["j"][inside]
        weights = np.exp(-0.5 * (pairs["v"][inside] / sigma) ** 2)
        if sample_weights is not None:
            weights = weights * np.asarray(sample_weights, dtype=np.float64)[cols]
        total = np.bincount(rows, weights, minlength=len(chunk))
        matrix = sparse.csr_matrix((weights, (rows, cols)), shape=(len(chunk), len(tree.data)))
        denominator = total if sample_values.ndim == 1 else total[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            result[start : start + len(chunk)] = (matrix @ sample_values) / denominator
        empty = np.flatnonzero(total == 0.0)
        if empty.size:
            _, nearest = tree.query(chunk[empty], k=1)
            result[start + empty] = sample_values[nearest]
    return result
