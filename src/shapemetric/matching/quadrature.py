"""Integrals over a large surface from a seeded subset of its elements.

The matcher's operators (orientation, multiplication) are sums over a mesh's faces or
vertices of smooth, low-frequency quantities times an area. On a mesh of many more elements
than those functions need, a stratified sample of ``limit`` elements (``quadrature_subset``)
gives the same operators to within a few percent at a fraction of the cost: the cost of matching
a finely tessellated mesh then stops growing with its faces
(``docs/decisions/oriented-maps.md``). Below ``limit`` every element is used, exactly.
"""

from __future__ import annotations

import numpy as np

#: elements (faces or vertices) an operator sums over at most
QUADRATURE_LIMIT = 20_000
#: the subset's seed: the same mesh always gets the same subset
QUADRATURE_SEED = 0


def quadrature_subset(areas: np.ndarray, limit: int | None = None):
    """(indices, weights) of the elements an integral sums over: all of them with their own
    ``areas`` when there are at most ``limit``; else one element from each of ``limit``
    consecutive runs of the elements' order (a stratified sample: meshes store neighbouring
    faces and vertices near each other, so the runs are patches of the surface), drawn with
    probability proportional to its area (seeded) and weighted by its run's whole area. The
    weights add up to the total area, and ``sum_i w_i g_i`` estimates ``sum_e a_e g_e``
    without bias for any ``g``.

    Parameters
    ----------
    areas : (n,) float
        Each element's area (or lumped mass), >= 0.
    limit : int, optional
        The most elements kept; ``QUADRATURE_LIMIT`` when not given.

    Returns
    -------
    indices : (s,) int, increasing
    weights : (s,) float
    """
    limit = QUADRATURE_LIMIT if limit is None else limit
    areas = np.asarray(areas, dtype=np.float64)
    n = len(areas)
    if n <= limit:
        return np.arange(n), areas
    bounds = np.linspace(0, n, limit + 1).round().astype(np.int64)  # run s: [b_s, b_s+1)
    cumulative = np.concatenate([[0.0], np.cumsum(areas)])
    run_areas = cumulative[bounds[1:]] - cumulative[bounds[:-1]]
    draws = np.random.default_rng(QUADRATURE_SEED).random(limit)
    targets = cumulative[bounds[:-1]] + draws * run_areas
    chosen = np.searchsorted(cumulative, targets, side="right") - 1
    chosen = np.clip(chosen, bounds[:-1], bounds[1:] - 1)  # rounding at a run's ends
    keep = run_areas > 0
    return chosen[keep], run_areas[keep]
