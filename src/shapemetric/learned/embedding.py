"""Saliency-induced embeddings of a mesh from a learned metric (thesis §4.2.3, eq. 4.2).

``A = (1 - theta) C + theta S``: C the cotangent affinity, S = 1 - M (zero diagonal) for the
learned metric M over *all* the mesh's vertices. The thesis leaves the two matrices' relative
scale open; raw, a dense S (n entries of order 1 per row) outweighs C (about 6 per row) by a
factor of the vertex count, and theta would no longer balance anything. So S is rescaled to
the total weight of C before mixing (docs/decisions.md). The eigenproblem keeps the lumped
mass of the spectral baseline, so theta = 0 gives exactly ``matching.mesh_embedding``.
"""

from __future__ import annotations

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.learned import budget
from shapemetric.matching.embedding import (
    DEFAULT_DIMENSION,
    Embedding,
    cotangent_affinity,
    metric_embedding,
    salient_affinity,
)
from shapemetric.mesh.curvature import surface_laplacian
from shapemetric.mesh.validate import Shape

#: the metric is dense, n x n: more vertices than this are refused (about 0.6 GB at 9,000)
MAX_VERTICES = 9000
#: theta of A = (1 - theta) C + theta S for embeddings used beside the spectral ones (``match``
#: with second embeddings): the best of 0.001-0.1 on FAUST pairs of training people
#: (benchmarks/learned_metric.py)
LEARNED_THETA = 0.01
#: theta for embeddings matched alone: the best there too; the thesis' 0.1 was the worst
ALONE_THETA = 0.001


def balanced_salient_affinity(metric: np.ndarray, cotangent) -> np.ndarray:
    """S = 1 - M (zero diagonal), scaled so that its entries sum to those of C."""
    S = salient_affinity(metric)
    total = S.sum()
    if total <= 0:
        return S
    return S * (float(cotangent.sum()) / total)


def learned_embedding(
    shape: Shape,
    model,
    theta: float = LEARNED_THETA,
    m: int = DEFAULT_DIMENSION,
    metric: np.ndarray | None = None,
    memory_limit: float | None = None,
) -> Embedding:
    """The m-dimensional embedding of a triangle mesh from ``model``'s metric (eq. 4.2).

    ``metric``: the (n, n) ``model.metric_at(shape, every vertex)`` when already computed
    (several theta on one shape); None to compute it. ``memory_limit``: megabytes the process
    may hold; more is refused before any work (``learned.budget``).
    """
    if shape.faces is None:
        raise InvalidInputError("matching needs a triangle mesh, not a point cloud")
    if shape.unreferenced.any():
        raise InvalidInputError(
            f"{int(shape.unreferenced.sum())} vertices are used by no face; remove them first"
        )
    n = len(shape.vertices)
    if n > MAX_VERTICES:
        raise InvalidInputError(
            f"the learned embedding builds a dense {n} x {n} metric; simplify the mesh to at "
            f"most {MAX_VERTICES} vertices first"
        )
    if theta > 0:
        budget.check_limit(
            budget.embedding_bytes(n),
            memory_limit,
            f"the learned embedding of {n:,} vertices",
            "simplify the mesh first",
        )
    laplacian, mass = surface_laplacian(shape.vertices, shape.faces)
    C = cotangent_affinity(laplacian)
    if theta == 0:
        return metric_embedding(C, None, 0.0, m, mass=mass)
    if metric is None:
        metric = model.metric_at(shape, np.arange(n))
    elif np.shape(metric) != (n, n):
        raise InvalidInputError(f"the metric should be ({n}, {n}), is {np.shape(metric)}")
    S = balanced_salient_affinity(metric, C)
    return metric_embedding(C, S, theta, m, mass=mass)
