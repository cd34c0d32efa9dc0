"""An alternative final map: one descriptor map of size 35, refined from its own size.

The matcher's candidates are compared at small sizes (12, then 30), where the eigenfunctions
do not tell a body's front from its back: a candidate reflected front to back fails the
orientation test, and undoing it by the source's left-right reflection leaves a map turned
around. A functional map fitted at size ``DESCRIPTOR_MAP_SIZE`` from the paired descriptors
with two commutativity terms (each descriptor's multiplication operator, Nogneng and
Ovsjanikov 2017; the orientation operators, Ren et al. 2018), as pyFM's recipe does, and
refined by ZoomOut from that size, sees the front of a body more often; it fails in other
ways (partly wrong limbs). The matcher keeps whichever of the two final maps carries the
descriptors better (``disagreement``), among those that keep the orientation
(``docs/decisions/oriented-maps.md``).
"""

from __future__ import annotations

import numpy as np

from shapemetric.matching.embedding import Embedding
from shapemetric.matching.functional_maps import (
    functional_map,
    multiplication_operators,
    nearest_rows,
)
from shapemetric.matching.orientation import Surface, operators_in

#: size of the descriptor map (pyFM's recipe fits 35)
DESCRIPTOR_MAP_SIZE = 35
#: every how many of the wave kernel signature's energies the map uses (50 of 100)
DESCRIPTOR_STRIDE = 2
#: ZoomOut's size increment from the descriptor map to the final size (pyFM's is 5)
DESCRIPTOR_MAP_STEP = 5


def shape_operators(unit: Embedding, shape: Surface, descriptors: np.ndarray, summed=None):
    """One shape's (orientation operators, multiplication operators), each (p, K, K), of
    every ``DESCRIPTOR_STRIDE``-th descriptor column, ``K`` the map's size (or the
    embedding's, when smaller); ``unit``: the embedding at unit area; ``summed``: the
    shape's ``orientation.operators_in`` in at least ``K`` of its functions, when known."""
    k = min(DESCRIPTOR_MAP_SIZE, unit.m)
    chosen = descriptors[:, ::DESCRIPTOR_STRIDE]
    if summed is None:
        summed = operators_in(shape, unit.basis[:, :k])
    return summed(chosen, k), multiplication_operators(unit, chosen, k)


def descriptor_map(
    source: Embedding,
    target: Embedding,
    source_descriptors: np.ndarray,
    target_descriptors: np.ndarray,
    operators,
    commutativity: float,
    rows: np.ndarray,
    columns: np.ndarray,
) -> tuple[int, np.ndarray]:
    """(size K, (rows,) map of target ``rows`` onto source ``columns``) of the descriptor
    map (module notes), before ZoomOut; ``operators``: the two shapes' ``shape_operators``."""
    (source_orient, source_products), (target_orient, target_products) = operators
    k = min(DESCRIPTOR_MAP_SIZE, source.m, target.m, source_orient.shape[1])
    C = functional_map(
        source,
        target,
        source_descriptors[:, ::DESCRIPTOR_STRIDE],
        target_descriptors[:, ::DESCRIPTOR_STRIDE],
        k,
        commutativity,
        operators=(source_orient, target_orient),
        products=(source_products, target_products),
    )
    return k, nearest_rows(source, C, target.basis[rows, :k], columns)[1]


def disagreement(p2p, source_descriptors, target_descriptors, target_mass) -> float:
    """How badly a map (n_target,) carries the descriptors: ``sum_v m_v ||f_t(v) -
    f_s(p2p(v))||^2`` over target vertices ``v`` of area weights ``m_v``; 0 for a map that
    carries every descriptor to its pair."""
    difference = target_descriptors - source_descriptors[p2p]
    return float(np.asarray(target_mass) @ np.sum(difference**2, axis=1))
