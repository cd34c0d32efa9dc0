"""Saliency-induced embeddings of a mesh from a learned metric (thesis §4.2.3, eq. 4.2).

``A = (1 - theta) C + theta S``: C the cotangent affinity, S = 1 - M (zero diagonal) for the
learned metric M over *all* the mesh's vertices. The thesis leaves the two matrices' relative
scale open; raw, a dense S (n entries of order 1 per row) outweighs C (about 6 per row) by a
factor of the vertex count, and theta would no longer balance anything. So S is rescaled to
the total weight of C before mixing (docs/decisions/affinity-balance.md). The eigenproblem
keeps the lumped mass of the spectral baseline, so theta = 0 gives exactly
``matching.mesh_embedding``.

Above ``MAX_VERTICES`` the dense n x n metric would not fit, so the metric is built on
``REDUCED_SAMPLES`` spread vertices and blended to every vertex through the reduced basis
``P`` of ``matching.reduced_mesh_embedding``: S ~ P S_s P^T (``reduced_learned_embedding``),
never formed; the cost is then that of the samples' metric, whatever the mesh's size.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from shapemetric.errors import InvalidInputError
from shapemetric.learned import budget
from shapemetric.matching.embedding import (
    DEFAULT_DIMENSION,
    REDUCED_SAMPLES,
    Embedding,
    cotangent_affinity,
    graph_laplacian,
    metric_embedding,
    reduced_basis,
    reduced_mesh_embedding,
    ritz_embedding,
    salient_affinity,
)
from shapemetric.matching.settings import ALONE_THETA, LEARNED_THETA
from shapemetric.mesh.curvature import surface_laplacian
from shapemetric.mesh.validate import Shape

#: the metric is dense, n x n (about 5 GB of work at 9,000 vertices): above this many vertices
#: it is built on a reduced basis of ``REDUCED_SAMPLES`` spread vertices instead
MAX_VERTICES = 9000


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
    large: int = MAX_VERTICES,
) -> Embedding:
    """The m-dimensional embedding of a triangle mesh from ``model``'s metric (eq. 4.2).

    ``metric``: the (n, n) ``model.metric_at(shape, every vertex)`` when already computed
    (several theta on one shape); None to compute it. ``memory_limit``: megabytes the process
    may hold; more is refused before any work (``learned.budget``). Above ``large`` vertices
    (and without ``metric``) the metric is built on a reduced basis
    (``reduced_learned_embedding``).
    """
    if shape.faces is None:
        raise InvalidInputError("matching needs a triangle mesh, not a point cloud")
    if shape.unreferenced.any():
        raise InvalidInputError(
            f"{int(shape.unreferenced.sum())} vertices are used by no face; remove them first"
        )
    n = len(shape.vertices)
    if n > large and metric is None:
        return reduced_learned_embedding(shape, model, theta, m, memory_limit=memory_limit)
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


def reduced_learned_embedding(
    shape: Shape,
    model,
    theta: float = LEARNED_THETA,
    m: int = DEFAULT_DIMENSION,
    samples: int = REDUCED_SAMPLES,
    memory_limit: float | None = None,
) -> Embedding:
    """``learned_embedding`` of a large mesh: the metric on ``samples`` spread vertices only.

    With the reduced basis ``P`` (n, s) of ``matching.reduced_basis`` and the samples' salient
    affinity ``S_s`` (s, s), the mesh's S is taken as ``P S_s P^T``, scaled so that its entries
    sum to those of C (as ``balanced_salient_affinity``). Then
    ``K = (1 - theta) Delta[C] + theta Delta[P S_s P^T]`` is solved by Rayleigh-Ritz in the
    span of P and refined against K itself (``matching.ritz_embedding``), without forming any
    n x n matrix. Work and memory are those of an s-point metric plus the sparse Laplacian.
    """
    if shape.faces is None:
        raise InvalidInputError("matching needs a triangle mesh, not a point cloud")
    n = len(shape.vertices)
    if theta == 0 or n <= samples:
        if theta == 0:
            return reduced_mesh_embedding(shape.vertices, shape.faces, m=m, samples=samples)
        return learned_embedding(shape, model, theta, m, memory_limit=memory_limit, large=n)
    budget.check_limit(
        budget.embedding_bytes(samples),
        memory_limit,
        f"the learned embedding of {n:,} vertices (its metric on {samples:,} of them)",
        "simplify the mesh first",
    )
    laplacian, mass = surface_laplacian(shape.vertices, shape.faces)
    if np.any(mass <= 0):
        raise InvalidInputError("the mesh has vertices of zero area")
    C = cotangent_affinity(laplacian)
    L = graph_laplacian(C)
    chosen, P = reduced_basis(shape.vertices, samples)
    S = salient_affinity(model.metric_at(shape, chosen))  # (s, s), rows in chosen's order
    column = np.asarray(P.sum(axis=0)).ravel()  # P^T 1
    total = float(column @ S @ column)  # the entries' sum of P S P^T
    if total > 0:
        S *= float(C.sum()) / total
    degree = P @ (S @ column)  # (n,) row sums of P S P^T
    gram = sp.csr_matrix(P.T @ P)
    reduced_K = (1.0 - theta) * (P.T @ L @ P).toarray() + theta * (
        (P.T @ sp.diags(degree) @ P).toarray() - gram @ (gram @ S).T
    )

    def apply_K(X):
        return (1.0 - theta) * (L @ X) + theta * (degree[:, None] * X - P @ (S @ (P.T @ X)))

    return ritz_embedding(apply_K, reduced_K, P, mass, m)


#: learned embeddings kept at once (each shape of an evaluation is embedded once, not per pair)
CACHE_SIZE = 64
#: (model's network, its up axis, shape digest, theta, m) -> (network, Embedding)
_EMBEDDED: dict = {}


class LearnedEmbedder:
    """A learned metric's embeddings for matching (eq. 4.2), each shape embedded once.

    ``embedder(vertices, faces, alone)`` -> ``Embedding`` of the mesh (vertices in any units),
    at ``theta`` (None: ``ALONE_THETA`` for embeddings matched alone, ``LEARNED_THETA`` beside
    the spectral ones) and ``m`` eigenvectors; ``memory_limit``: megabytes, more refused before
    any work. What ``matching.match_meshes(..., learned=model)`` calls.
    """

    def __init__(
        self,
        model,
        m: int = DEFAULT_DIMENSION,
        theta: float | None = None,
        memory_limit: float | None = None,
    ):
        if theta is not None and not 0.0 <= theta <= 1.0:
            raise InvalidInputError(f"theta should lie in [0, 1], is {theta}")
        if m < 1:
            raise InvalidInputError(f"m should be a positive number of eigenvectors, is {m}")
        self.model, self.m, self.theta, self.memory_limit = model, m, theta, memory_limit

    def theta_for(self, alone: bool) -> float:
        """theta of embeddings matched alone or beside the spectral ones."""
        if self.theta is not None:
            return self.theta
        return ALONE_THETA if alone else LEARNED_THETA

    def __call__(self, vertices, faces, alone: bool = False) -> Embedding:
        import hashlib

        from shapemetric.mesh.validate import validate_shape

        shape = validate_shape(vertices, faces)
        theta = self.theta_for(alone)
        digest = hashlib.sha256(shape.vertices.tobytes() + shape.faces.tobytes()).hexdigest()
        net = getattr(self.model, "net", self.model)
        key = (id(net), getattr(self.model, "_up", None), digest, theta, self.m)
        hit = _EMBEDDED.get(key)
        if hit is not None and hit[0] is net:
            return hit[1]
        found = learned_embedding(
            shape, self.model, theta=theta, m=self.m, memory_limit=self.memory_limit
        )
        _EMBEDDED[key] = (net, found)
        while len(_EMBEDDED) > CACHE_SIZE:
            _EMBEDDED.pop(next(iter(_EMBEDDED)))
        return found

    @staticmethod
    def note(name: str, n_vertices: int) -> str | None:
        """What a user should know about the embedding of an ``n_vertices`` mesh, or None."""
        if n_vertices <= MAX_VERTICES:
            return None
        return (
            f"{name}: {n_vertices:,} vertices; the learned metric was built on "
            f"{REDUCED_SAMPLES:,} of them and blended to the others"
        )
