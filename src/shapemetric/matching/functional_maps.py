"""Conversions between functional maps and vertex maps (Ovsjanikov et al. 2012).

A functional map ``C`` (k_t, k_s) takes a function's coefficients in the source embedding to its
coefficients in the target's; a vertex map ``p2p`` (n_target,) gives the source vertex of each
target vertex. A leaf of ``matching``: the matcher and the joint refinement both build on it.
"""

from __future__ import annotations

from contextlib import nullcontext

import numpy as np
import scipy.linalg

from shapemetric import cores
from shapemetric.matching.embedding import Embedding
from shapemetric.matching.quadrature import quadrature_subset

#: query x point pairs above which ``nearest`` searches in two levels (about 0.1 s of BLAS
#: work each way on 2 cores)
EXACT_PAIRS = 10**8
#: distance entries per block of the brute-force search (32 MB of float64)
BLOCK = 4 * 10**6
#: nearest coarse centres whose members a query of the two-level search compares against
NEIGHBOUR_CENTRES = 4
#: multiply-adds (points x queries x dimension) above which a search uses the caller's BLAS
#: threads (``cores.large_product``): the matcher's searches over every vertex at its final
#: size. Smaller ones, between single-threaded steps, were slower on two threads
LARGE_SEARCH = 5 * 10**8
#: weight of the Laplacian commutativity term (dimensionless, see ``functional_map``)
DEFAULT_COMMUTATIVITY = 1e-1
#: weight of the orientation term (dimensionless, see ``functional_map``)
DEFAULT_ORIENTATION = 1.0
#: descriptors per block of ``multiplication_operators`` (n x 10 k floats at a time)
PRODUCT_BLOCK = 10
#: weight of the descriptors' commutativity term (dimensionless, see ``functional_map``)
DEFAULT_PRESERVATION = 1.0


def functional_map(
    source: Embedding,
    target: Embedding,
    source_descriptors: np.ndarray,
    target_descriptors: np.ndarray,
    k: int,
    commutativity: float = DEFAULT_COMMUTATIVITY,
    operators: tuple[np.ndarray, np.ndarray] | None = None,
    orientation: float = DEFAULT_ORIENTATION,
    products: tuple[np.ndarray, np.ndarray] | None = None,
    preservation: float = DEFAULT_PRESERVATION,
) -> np.ndarray:
    """(k, k) map of source coefficients to target coefficients from paired descriptors.

    Minimises ``||C A - B||^2 + w sum_ij C_ij^2 (lt_i - ls_j)^2``, ``A``, ``B`` the
    descriptors' coefficients, ``lt``, ``ls`` the eigenvalues over each shape's k-th, and
    ``w = commutativity * trace(A A^T) / k`` (so ``commutativity`` is dimensionless); solved
    exactly row by row. Without eigenvalues (plain arrays) the second term is left out.

    With ``operators`` (the source's and the target's ``(p, k, k)``
    ``orientation.orientation_operators``), the term ``v sum_f ||C O_s,f - O_t,f C||^2`` is
    added, which only a map that keeps the orientation makes small (Ren et al. 2018), with
    ``v = orientation * trace(A A^T) / sum_f ||O_s,f||^2``. With ``products`` (the shapes'
    ``multiplication_operators``), the same term for them with weight ``preservation``: a
    map that carries each descriptor to its pair commutes with multiplying by it (Nogneng and
    Ovsjanikov 2017). With either, the k^2 unknowns are solved together.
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
    pairs = ((operators, orientation), (products, preservation))
    terms = [(o, w) for o, w in pairs if o is not None]
    if not terms:
        C = np.empty((k, k))
        for i in range(k):
            C[i] = np.linalg.lstsq(gram + weight * np.diag(penalty[i]), rhs[i], rcond=None)[0]
        return C
    normal = np.kron(np.eye(k), gram) + weight * np.diag(penalty.ravel())
    for pair, strength in terms:
        normal += _commutator_normal(pair, k, strength * np.trace(gram))
    try:  # symmetric positive definite but for degenerate descriptors: Cholesky, 20x lstsq
        factor = scipy.linalg.cho_factor(normal)
        return scipy.linalg.cho_solve(factor, rhs.ravel()).reshape(k, k)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(normal, rhs.ravel(), rcond=None)[0].reshape(k, k)


def _commutator_normal(pair, k: int, scale: float) -> np.ndarray:
    """(k^2, k^2) normal matrix of ``v sum_f ||C O_s,f - O_t,f C||^2`` over vec(C) (row
    major), ``v = scale / sum_f ||O_s,f||^2``; ``pair``: the (p, >=k, >=k) operators."""
    # vec(C) row-major, x[i * k + j] = C_ij: vec(C A) = (I kron A^T) x, and the commutator
    # x -> vec(C O_s - O_t C) is M = I kron S - T kron I (S = O_s^T, T = O_t), so that
    # M^T M = I kron S^T S + T^T T kron I - (K + K^T), K = T kron S^T
    source_ops, target_ops = (np.asarray(o, dtype=np.float64)[:, :k, :k] for o in pair)
    total = float(np.sum(source_ops**2))
    if total <= 0:
        return np.zeros((k * k, k * k))
    eye = np.eye(k)
    s_ops = source_ops.transpose(0, 2, 1)
    p = len(source_ops)
    # sum over descriptors of T kron S^T: [(i, j), (m, l)] = sum_f T[i, m] S[l, j]
    cross = (target_ops.reshape(p, k * k).T @ s_ops.reshape(p, k * k)).reshape(k, k, k, k)
    cross = cross.transpose(0, 3, 1, 2).reshape(k * k, k * k)
    return (scale / total) * (
        np.kron(eye, np.einsum("fml,fmj->lj", s_ops, s_ops))
        + np.kron(np.einsum("fmi,fml->il", target_ops, target_ops), eye)
        - cross
        - cross.T
    )


def multiplication_operators(embedding: Embedding, descriptors: np.ndarray, k: int):
    """(p, k, k) each descriptor's multiplication operator in the first ``k`` functions:
    entry ``[f, i, j] = sum_v mass_v phi_i(v) f(v) phi_j(v)`` (Nogneng and Ovsjanikov 2017).
    A map that carries descriptor ``f`` to its pair commutes with the two operators. On a
    mesh of more than ``QUADRATURE_LIMIT`` vertices the sum runs over a seeded subset of them
    (``quadrature_subset``)."""
    chosen, mass = quadrature_subset(embedding.mass)
    basis = embedding.basis[chosen, :k]
    weighted = basis * mass[:, None]
    descriptors = np.asarray(descriptors, dtype=np.float64)[chosen]
    out = np.empty((descriptors.shape[1], k, k))
    for start in range(0, descriptors.shape[1], PRODUCT_BLOCK):  # one product a block
        f = descriptors[:, start : start + PRODUCT_BLOCK]
        scaled = (weighted[:, None, :] * f[:, :, None]).reshape(len(basis), -1)  # (n, q k)
        out[start : start + f.shape[1]] = (scaled.T @ basis).reshape(f.shape[1], k, k)
    return out


def _brute(points: np.ndarray, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(squared distances, ids) of each query's nearest point: one single-precision matrix
    product per block (ids from float32 dot products; distances recomputed in float64).

    A block's ``|p|^2 - 2 q.p`` is written into one reused buffer, the factor -2 taken into
    the queries (exact: a power of two), so that a block costs the product, one addition and
    the argmin."""
    p32 = points.astype(np.float32)
    squares = np.einsum("ij,ij->i", p32, p32)
    ids = np.empty(len(queries), dtype=np.int64)
    block = max(1, BLOCK // max(len(points), 1))
    buffer = np.empty((min(block, len(queries)), len(points)), dtype=np.float32)
    large = points.size * len(queries) > LARGE_SEARCH
    with cores.large_product() if large else nullcontext():
        for start in range(0, len(queries), block):
            q = queries[start : start + block].astype(np.float32)
            q *= -2.0
            d = buffer[: len(q)]
            np.matmul(q, p32.T, out=d)
            d += squares
            ids[start : start + block] = np.argmin(d, axis=1)
    step = points[ids] - queries
    return np.einsum("ij,ij->i", step, step), ids


def _two_level(points: np.ndarray, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest points through about ``4 sqrt(P)`` evenly spaced centres: every point joins
    its nearest centre; a query compares against the members of its nearest centre and of
    that centre's ``NEIGHBOUR_CENTRES`` nearest centres. Exact unless a query's nearest point
    lies beyond all of them (rare for the smooth embeddings matched here)."""
    n = len(points)
    centres = np.unique(np.linspace(0, n - 1, min(n, int(4 * np.sqrt(n)))).astype(np.int64))
    home = _brute(points[centres], points)[1]
    members = np.split(
        np.argsort(home, kind="stable"), np.cumsum(np.bincount(home, minlength=len(centres)))[:-1]
    )
    around = np.argsort(_pairwise(points[centres], points[centres]), axis=1)[
        :, : NEIGHBOUR_CENTRES + 1
    ]
    nearest_centre = _brute(points[centres], queries)[1]
    d2 = np.empty(len(queries))
    ids = np.empty(len(queries), dtype=np.int64)
    for c in np.unique(nearest_centre):
        asking = np.flatnonzero(nearest_centre == c)
        candidates = np.concatenate([members[a] for a in around[c]])
        d2[asking], j = _brute(points[candidates], queries[asking])
        ids[asking] = candidates[j]
    return d2, ids


def _pairwise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) squared distances."""
    return np.einsum("ij,ij->i", a, a)[:, None] - 2.0 * (a @ b.T) + np.einsum("ij,ij->i", b, b)


def nearest(points: np.ndarray, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distances, ids): each query's nearest point, Euclidean.

    Parameters
    ----------
    points : (P, d) float
    queries : (Q, d) float

    Returns
    -------
    distances : (Q,) float, in the points' units
    ids : (Q,) int64 rows of ``points``

    Notes
    -----
    Brute force by matrix products (BLAS; in the 12 to 100 dimensions of spectral embeddings a
    k-d tree visits most of its leaves anyway); above ``EXACT_PAIRS`` query-point pairs, a
    two-level search (``_two_level``) that keeps large meshes near linear time.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    queries = np.ascontiguousarray(queries, dtype=np.float64)
    if len(points) * len(queries) > EXACT_PAIRS and len(points) > 16 * NEIGHBOUR_CENTRES**2:
        d2, ids = _two_level(points, queries)
    else:
        d2, ids = _brute(points, queries)
    return np.sqrt(d2), ids


def nearest_rows(source: Embedding, C: np.ndarray, target_rows: np.ndarray, columns=None):
    """(distances, source ids) of ``target_rows`` (p, k_t) among the rows of ``Phi_s C^T``
    (only source vertices ``columns`` when given)."""
    basis = (
        source.basis[:, : C.shape[1]] if columns is None else source.basis[columns, : C.shape[1]]
    )
    distances, ids = nearest(basis @ C.T, target_rows)
    return distances, (ids if columns is None else np.asarray(columns)[ids])


def map_from_functional(source: Embedding, target: Embedding, C: np.ndarray) -> np.ndarray:
    """(n_target,) source vertex per target vertex: nearest neighbour of ``Phi_s C^T`` rows."""
    return nearest_rows(source, C, target.basis[:, : C.shape[0]])[1]


def functional_from_map(source: Embedding, target: Embedding, p2p: np.ndarray, k: int):
    """(k, k) functional map ``Phi_t^T B_t Phi_s[p2p]`` of a target-to-source vertex map."""
    return target.truncated(k).project(source.basis[p2p, :k])
