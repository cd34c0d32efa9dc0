"""Refining a map with a second pair of embeddings, beside the first (thesis §4.4.5).

The thesis adds its saliency-induced embeddings to the spectral ones rather than replacing
them ("in addition to the originally used Laplacian spectral embeddings", SDP-SAL). Here a
map found with one pair of embeddings (the spectral ones: sign search, orientation test) is
refined in the stacked space of both: for a target-to-source vertex map, fit each pair's
functional map (``C = Phi_t^T B_t Phi_s[map]``, ``D`` likewise for ``Psi``), then map each
target vertex to the source vertex nearest in ``[Phi_s C^T, w Psi_s D^T]`` to its
``[Phi_t, w Psi_t]``; repeat until the map stops changing. With ``w = 0`` this is ZoomOut at a
fixed size on the first pair alone, the control for what the second pair adds.

Both pairs must share the vertices (row i of every basis is vertex i) and be orthonormal in
their own inner products, so that their rows are on one scale (true of ``mesh_embedding`` and
``learned_embedding``, which keep the same lumped mass).
"""

from __future__ import annotations

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.matching.embedding import Embedding
from shapemetric.matching.functional_maps import functional_from_map, nearest
from shapemetric.matching.settings import DEFAULT_WEIGHT  # noqa: F401  (re-exported)

#: most rounds of fit-and-remap
DEFAULT_ROUNDS = 5


def check_second(source, target, source_extra, target_extra, weight) -> None:
    """One-line errors unless the second pair fits the first (same vertices, same inner
    product) and ``weight`` is a finite number >= 0."""
    if source_extra.n != source.n or target_extra.n != target.n:
        raise InvalidInputError(
            "the second embeddings should have the vertices of the first "
            f"({source.n} and {target.n}), have {source_extra.n} and {target_extra.n}"
        )
    for first, second in ((source, source_extra), (target, target_extra)):
        if not np.allclose(first.mass, second.mass, rtol=1e-6, atol=0.0):
            raise InvalidInputError(
                "the second embeddings should be orthonormal in the first's inner product "
                "(the same vertex masses)"
            )
    if isinstance(weight, bool) or not isinstance(weight, (int, float, np.number)):
        raise InvalidInputError(f"the weight should be a number >= 0, is {weight!r}")
    if not 0.0 <= weight < np.inf:
        raise InvalidInputError(f"the weight should be a finite number >= 0, is {weight}")


def joint_refine(
    source: Embedding,
    target: Embedding,
    p2p,
    source_extra: Embedding,
    target_extra: Embedding,
    weight: float = DEFAULT_WEIGHT,
    rounds: int = DEFAULT_ROUNDS,
) -> np.ndarray:
    """(n_target,) source vertex per target vertex, refined in both pairs of embeddings.

    Parameters
    ----------
    source, target : Embedding
        The pair the map was found with.
    p2p : (n_target,) int
        The map to refine: source vertex per target vertex.
    source_extra, target_extra : Embedding
        The second pair, on the same vertices (n_source and n_target rows).
    weight : float >= 0
        ``w``, the second pair's weight; 0 ignores it.
    rounds : int >= 1
        Most fit-and-remap rounds; fewer when the map stops changing.
    """
    check_second(source, target, source_extra, target_extra, weight)
    if not isinstance(rounds, (int, np.integer)) or rounds < 1:
        raise InvalidInputError(f"rounds should be an integer >= 1, is {rounds!r}")
    p2p = np.asarray(p2p, dtype=np.int64)
    if p2p.shape != (target.n,) or p2p.min() < 0 or p2p.max() >= source.n:
        raise InvalidInputError(f"the map should hold {target.n} source vertex ids")
    k = min(source.m, target.m)
    q = min(source_extra.m, target_extra.m)
    query = np.hstack([target.basis[:, :k], weight * target_extra.basis[:, :q]])
    for _ in range(rounds):
        C = functional_from_map(source, target, p2p, k)
        D = functional_from_map(source_extra, target_extra, p2p, q)
        points = np.hstack([source.basis[:, :k] @ C.T, weight * source_extra.basis[:, :q] @ D.T])
        mapped = nearest(points, query)[1].astype(np.int64)  # 60 dimensions: no k-d tree
        if np.array_equal(mapped, p2p):
            break
        p2p = mapped
    return p2p
