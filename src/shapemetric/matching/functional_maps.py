"""Conversions between functional maps and vertex maps (Ovsjanikov et al. 2012).

A functional map ``C`` (k_t, k_s) takes a function's coefficients in the source embedding to its
coefficients in the target's; a vertex map ``p2p`` (n_target,) gives the source vertex of each
target vertex. A leaf of ``matching``: the matcher and the joint refinement both build on it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from shapemetric.matching.embedding import Embedding

#: nearest-neighbour queries above which cKDTree uses all cores
PARALLEL_QUERIES = 2000
#: weight of the Laplacian commutativity term (dimensionless, see ``functional_map``)
DEFAULT_COMMUTATIVITY = 1e-1


def functional_map(
    source: Embedding,
    target: Embedding,
    source_descriptors: np.ndarray,
    target_descriptors: np.ndarray,
    k: int,
    commutativity: float = DEFAULT_COMMUTATIVITY,
) -> np.ndarray:
    """(k, k) map of source coefficients to target coefficients from paired descriptors.

    Minimises ``||C A - B||^2 + w sum_ij C_ij^2 (lt_i - ls_j)^2``, ``A``, ``B`` the
    descriptors' coefficients, ``lt``, ``ls`` the eigenvalues over each shape's k-th, and
    ``w = commutativity * trace(A A^T) / k`` (so ``commutativity`` is dimensionless); solved
    exactly row by row. Without eigenvalues (plain arrays) the second term is left out.
    """
    a = source.truncated(k).project(source_descriptors)  # (k, p)
    b = target.truncated(k).project(target_descriptors)
    ls = source.eigenvalues[:k] / np.abs(source.eigenvalues[:k]).max(initial=1e-300)
    lt = target.eigenvalues[:k] / np.abs(target.eigenvalues[:k]).max(initial=1e-300)
    penalty = (lt[:, None] - ls[None, :]) ** 2
    if not np.all(np.isfinite(penalty)):
        penalty = np.zeros((k, k))
    gram = a @ a.T
    weight = commutativity * np.trace(gram) / k
    rhs = b @ a.T  # row i: A b_i
    C = np.empty((k, k))
    for i in range(k):
        C[i] = np.linalg.lstsq(gram + weight * np.diag(penalty[i]), rhs[i], rcond=None)[0]
    return C


def nearest_rows(source: Embedding, C: np.ndarray, target_rows: np.ndarray, columns=None):
    """(distances, source ids) of ``target_rows`` (p, k_t) among the rows of ``Phi_s C^T``
    (only source vertices ``columns`` when given)."""
    basis = (
        source.basis[:, : C.shape[1]] if columns is None else source.basis[columns, : C.shape[1]]
    )
    workers = -1 if len(target_rows) > PARALLEL_QUERIES else 1  # threads cost ~1 ms to start
    distances, ids = cKDTree(basis @ C.T).query(target_rows, workers=workers)
    ids = ids.astype(np.int64)
    return distances, (ids if columns is None else columns[ids])


def map_from_functional(source: Embedding, target: Embedding, C: np.ndarray) -> np.ndarray:
    """(n_target,) source vertex per target vertex: nearest neighbour of ``Phi_s C^T`` rows."""
    return nearest_rows(source, C, target.basis[:, : C.shape[0]])[1]


def functional_from_map(source: Embedding, target: Embedding, p2p: np.ndarray, k: int):
    """(k, k) functional map ``Phi_t^T B_t Phi_s[p2p]`` of a target-to-source vertex map."""
    return target.truncated(k).project(source.basis[p2p, :k])
