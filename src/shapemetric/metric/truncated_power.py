"""Principal and sparse principal eigenvectors of a symmetric non-negative metric.

The sparse one solves problem (3.1) of the thesis,

    max_x  x' M x   s.t.  x >= 0,  ||x|| = 1,  ||x||_0 <= k,

with the truncated power method of Yuan and Zhang (2013).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.linalg import LinearOperator, aslinearoperator, eigsh


@dataclass(frozen=True)
class PrincipalEigenpair:
    """Largest eigenvalue of a symmetric operator and its unit eigenvector.

    Attributes
    ----------
    value : float
    vector : (N,) float, unit norm, sign chosen so that its entries sum to >= 0.
    """

    value: float
    vector: np.ndarray


@dataclass(frozen=True)
class SparseEigenvector:
    """Result of the truncated power method.

    Attributes
    ----------
    vector : (N,) float
        Non-negative, unit norm, at most k non-zeros.
    support : (s,) int
        Sorted indices of the non-zeros, s <= k.
    objective : float
        x' M x for the returned x (without the shift).
    iterations : int
        Products with the operator in the truncated iterations, all stages together.
    converged : bool
        True when the last stage's support stopped changing and its step fell below
        tolerance.
    shift : float
        The nu of M + nu I used to make the iteration monotone.
    """

    vector: np.ndarray
    support: np.ndarray
    objective: float
    iterations: int
    converged: bool
    shift: float


def _as_operator(metric) -> LinearOperator:
    op = aslinearoperator(metric)
    if op.shape[0] != op.shape[1]:
        raise ValueError(f"metric should be square, shape is {op.shape}")
    return op


def principal_eigenpair(metric, tol: float = 1e-10) -> PrincipalEigenpair:
    """Largest eigenpair of a symmetric operator.

    Uses Lanczos (ARPACK) rather than the plain power method: for a squared-distance
    matrix the most negative eigenvalue can be nearly as large in magnitude as the
    largest, and the power method then converges very slowly. The start vector is
    fixed (all ones), so the result is deterministic.

    Parameters
    ----------
    metric : (N, N) array or LinearOperator, symmetric.
    tol : float
        Relative accuracy of the eigenvalue.
    """
    op = _as_operator(metric)
    n = op.shape[0]
    if n <= 2:
        dense = op @ np.eye(n)
        values, vectors = np.linalg.eigh(0.5 * (dense + dense.T))
        value, vector = values[-1], vectors[:, -1]
    else:
        values, vectors = eigsh(op, k=1, which="LA", v0=np.ones(n), tol=tol)
        value, vector = values[0], vectors[:, 0]
    if vector.sum() < 0:
        vector = -vector
    return PrincipalEigenpair(value=float(value), vector=vector / np.linalg.norm(vector))


def _truncate(y: np.ndarray, k: int) -> np.ndarray:
    """Zero all but the k largest entries of max(y, 0); a new array."""
    x = np.maximum(y, 0.0)
    if k < x.size:
        x[np.argpartition(-x, k)[k:]] = 0.0
    return x


def _truncated_iterations(op, x, k, shift, tol, max_iter):
    """Iterate x <- T_k((M + shift I) x) / norm from a unit vector with <= k non-zeros."""
    converged = False
    iterations = 0
    for iterations in range(1, max_iter + 1):
        y = _truncate(op @ x + shift * x, k)
        norm = np.linalg.norm(y)
        if norm == 0.0:
            return x, iterations, True
        y /= norm
        same_support = np.array_equal(x > 0, y > 0)
        step = np.linalg.norm(y - x)
        x = y
        if same_support and step < tol:
            converged = True
            break
    return x, iterations, converged


def sparsity_schedule(n: int, k: int, factor: float | None) -> list[int]:
    """Support sizes of the continuation: n, n f, n f^2, ... down to k (just [k] if None)."""
    if factor is None:
        return [k]
    if not 0.0 < factor < 1.0:
        raise ValueError(f"continuation factor should be in (0, 1), is {factor}")
    sizes, size = [], n
    while size > k:
        size = max(k, int(size * factor))
        sizes.append(size)
    return sizes or [k]


def truncated_power_method(
    metric,
    k: int,
    start: np.ndarray | None = None,
    shift: float | None = None,
    tol: float = 1e-8,
    max_iter: int = 1000,
    continuation: float | None = None,
) -> SparseEigenvector:
    """Sparse non-negative principal eigenvector of a symmetric metric.

    Parameters
    ----------
    metric : (N, N) array or LinearOperator
        Symmetric with non-negative entries (a metric).
    k : int
        Largest number of non-zeros, 1 <= k <= N (the thesis uses k = mu N, mu = 0.2).
    start : (N,) float, optional
        Start vector; default the principal eigenvector. Never modified.
    shift : float, optional
        nu in M + nu I; default the principal eigenvalue. A Euclidean squared-distance
        matrix has exactly one positive eigenvalue and zero trace (Schoenberg), so its
        negative eigenvalues sum to -lambda_max and M + lambda_max I is positive
        semi-definite: each step then increases the objective.
    tol : float
        Stop when the support is unchanged and ||x_t - x_{t-1}|| < tol.
    max_iter : int
        Largest number of truncated steps per stage.
    continuation : float or None
        None (the thesis) truncates to k at once from the start vector and finds the
        local optimum nearest it: on small random metrics within 5 % of the best k-subset
        in 80 % of cases, 20 % below at worst. With a factor f the support shrinks
        N f, N f^2, ... to k, each stage starting from the last (Yuan and Zhang 2013):
        within 5.5 % at worst, at a few times the cost. A higher objective is not a more
        salient map: see docs/decisions/truncated-power-method.md.
    """
    op = _as_operator(metric)
    n = op.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"k should be in [1, {n}], k is {k}")
    if start is None or shift is None:
        pair = principal_eigenpair(op)
        start = pair.vector if start is None else start
        shift = pair.value if shift is None else shift
    start = np.asarray(start, dtype=np.float64)
    if start.shape != (n,):
        raise ValueError(f"start should have shape ({n},), shape is {start.shape}")

    sizes = sparsity_schedule(n, k, continuation)
    x = _truncate(start, sizes[0])
    norm = np.linalg.norm(x)
    if norm == 0.0:
        x = np.zeros(n)
        x[: sizes[0]] = 1.0
        norm = np.sqrt(sizes[0])
    x /= norm
    total = 0
    converged = False
    for stage, size in enumerate(sizes):
        last = stage == len(sizes) - 1
        x = _truncate(x, size)
        x /= np.linalg.norm(x)
        x, iterations, converged = _truncated_iterations(
            op, x, size, shift, tol if last else max(tol, 1e-4), max_iter
        )
        total += iterations
    return SparseEigenvector(
        vector=x,
        support=np.flatnonzero(x),
        objective=float(x @ (op @ x)),
        iterations=total,
        converged=converged,
        shift=float(shift),
    )
