"""The final map refined in the spectral embedding and the learned descriptors together.

ZoomOut's last steps match each target vertex to the source vertex whose row of
``Phi_s C^T`` is nearest its row of ``Phi_t``: the spectral coordinates alone, which blur a
map's fine detail where the two shapes are not isometric. Here each step compares the
spectral rows beside the descriptor network's unit descriptors (``descriptor_net``) at
weight ``w``::

    p2p(j) = argmin_i  |(Phi_s C^T)_i - (Phi_t)_j|^2 + w^2 |f_s(i) - f_t(j)|^2

and the functional map ``C`` is refitted to the new map between steps, as in ZoomOut. The
spectral term keeps the map's orientation and its large-scale layout; the descriptors, which
know a fingertip from a knuckle, pull each point onto its like. At unit area a row of
``Phi`` has a norm of about sqrt(k) (about 11 for the matcher's 120 functions) and a
descriptor a norm of 1; between two people (FAUST) the weight comes out at about 10.

The weight is set per pair from the start map (``balanced_weight``): each term counts in
inverse proportion to how badly the map already fits it, so that a shape against a re-meshed
copy of itself, which the spectral map already matches, is left nearly alone. The balance
and the number of steps were chosen on FAUST's training shapes, with a network trained on
other training shapes only (``docs/decisions/descriptor-refinement.md``).
"""

from __future__ import annotations

import numpy as np

from shapemetric.matching.embedding import Embedding
from shapemetric.matching.functional_maps import nearest
from shapemetric.matching.zoomout import fit_map

#: the squared descriptor weight over the ratio of the two terms' residuals at the start
BALANCE = 3.5
#: refinement steps (functional map refitted, then every target vertex matched again)
DESCRIPTOR_ROUNDS = 3


def descriptor_refine(
    source: Embedding,
    target: Embedding,
    p2p: np.ndarray,
    source_features: np.ndarray,
    target_features: np.ndarray,
    weight: float | None = None,
    rounds: int = DESCRIPTOR_ROUNDS,
) -> np.ndarray:
    """(n_target,) source vertex per target vertex: ``p2p`` refined ``rounds`` times in the
    spectral coordinates beside the descriptors (module notes).

    Parameters
    ----------
    source, target : Embedding
        The shapes' embeddings at unit area (every column used).
    p2p : (n_target,) int
        The map to refine: a source vertex per target vertex.
    source_features, target_features : (n_source, d) and (n_target, d) float
        Paired point descriptors, each row of unit norm.
    weight : float >= 0, optional
        The descriptors' weight (0: plain ZoomOut steps at the embeddings' size); default
        ``balanced_weight``'s.
    rounds : int >= 0
    """
    k = min(source.m, target.m)
    every = np.arange(target.n)
    source_features = np.asarray(source_features, dtype=np.float64)
    target_features = np.asarray(target_features, dtype=np.float64)
    p2p = np.asarray(p2p, dtype=np.int64)
    if weight is None:
        weight = balanced_weight(source, target, p2p, source_features, target_features)
    target_rows = np.concatenate([target.basis[:, :k], weight * target_features], axis=1)
    for _ in range(rounds):
        C = fit_map(source, target, p2p, every, k)
        source_rows = np.concatenate([source.basis[:, :k] @ C.T, weight * source_features], axis=1)
        p2p = nearest(source_rows, target_rows)[1]
    return p2p


def balanced_weight(source, target, p2p, source_features, target_features) -> float:
    """The descriptors' weight for refining ``p2p``: ``sqrt(BALANCE * E_s / E_d)``, with
    ``E_s`` the map's mean squared spectral residual ``|(Phi_s C^T)_p2p(j) - (Phi_t)_j|^2``
    (``C`` fitted to it) and ``E_d`` its mean squared descriptor residual, both weighted by
    the target's vertex areas.

    Each term is trusted in inverse proportion to how badly the map already fits it: where
    the spectral map is nearly exact (a shape against a re-meshed copy of itself) the
    descriptors, which differ a little between meshings, weigh little; where the shapes are
    not isometric (two people) the spectral residual is large and the descriptors lead."""
    k = min(source.m, target.m)
    C = fit_map(source, target, p2p, np.arange(target.n), k)
    mass = target.mass / target.mass.sum()
    spectral = mass @ np.sum((source.basis[p2p, :k] @ C.T - target.basis[:, :k]) ** 2, axis=1)
    described = mass @ np.sum((source_features[p2p] - target_features) ** 2, axis=1)
    if described <= 0.0:  # the descriptors agree everywhere already: they cannot pull
        return 0.0
    return float(np.sqrt(BALANCE * spectral / described))
