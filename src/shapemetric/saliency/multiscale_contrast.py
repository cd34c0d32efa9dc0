"""Multi-scale centre-surround saliency, the "MS" baseline of thesis §3.4 (Lee et al. 2005).

What this follows
-----------------
Lee, Varshney and Jacobs (2005), "Mesh saliency", SIGGRAPH, §3:

1. the mean curvature ``C(v)`` of every vertex;
2. Gaussian-weighted averages over Euclidean neighbourhoods cut off at 2 sigma,
   ``G(C, v, sigma) = sum_{|x - v| <= 2 sigma} C(x) exp(-|x - v|^2 / (2 sigma^2)) / sum exp(..)``;
3. the saliency at scale ``sigma_i`` is ``S_i = |G(C, sigma_i) - G(C, 2 sigma_i)|``, with
   ``sigma_i`` in {2, 3, 4, 5, 6} epsilon and epsilon 0.3 % of the bounding-box diagonal;
4. the non-linear suppression of Itti et al. per scale: normalise ``S_i`` to [0, 1], find the
   global maximum ``M`` and the mean ``m_bar`` of the other local maxima, multiply by
   ``(M - m_bar)^2``; this promotes maps with few strong peaks;
5. the sum over scales.

Choices
-------
- ``C`` is the mean-curvature magnitude of ``shapemetric.saliency.mean_curvature`` (Meyer et al.
  2002, from ``robust_laplacian``'s cotangent Laplacian, robust on non-manifold input; point
  clouds use its point-cloud Laplacian) rather than Taubin's estimate; the magnitude, since a
  sign needs an orientation non-manifold meshes and point clouds lack.
- Everything is in normalised units (radius 1, ``shapemetric.mesh.normalise``), whose principal-
  axes box has diagonal 2, so epsilon = 0.006 there, and the map is invariant to pose and scale.
- Cost: the public ports loop over all pairs of vertices, O(V^2). Here one KD-tree self-join
  (``cKDTree.query_pairs`` at the largest cut-off, 24 epsilon) lists every pair once, and a
  compiled loop over that list accumulates all eight Gaussians (the ten of the paper share
  {4, 6} epsilon) and the local maxima: O(V k) time for k neighbours within 24 epsilon, and 16
  bytes per pair of memory, twice that while scipy builds the list (18 million pairs on the
  38k-vertex bunny00: 1.7 s, 460 MB at the peak). k grows with the sampling density, since the
  scales are fixed fractions of the shape's size.
- "Local maximum" (the paper leaves it open): a vertex whose ``S_i`` is at least that of every
  vertex within 2 sigma_i, the support of the finer Gaussian at that scale. A map with no local
  maximum below its global one keeps its weight 1 (m_bar = 0). "Normalise to [0, 1]" is division
  by the maximum (``S_i >= 0``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from shapemetric.mesh.curvature import mean_curvature_magnitude
from shapemetric.mesh.neighbour_count import mean_neighbour_count, probe_points
from shapemetric.mesh.neighbourhoods import Neighbourhoods
from shapemetric.mesh.validate import Shape
from shapemetric.saliency.surface_part import surface_part, vertex_map

#: the paper's scales, in units of epsilon
SCALES = (2.0, 3.0, 4.0, 5.0, 6.0)
#: epsilon as a fraction of the bounding-box diagonal
EPSILON = 0.003
#: Lee et al. cut their Gaussians off at 2 sigma
CUTOFF = 2.0
#: most neighbour pairs listed at once (16 bytes each, twice that while listing): beyond,
#: on very dense meshes, the averages are taken over a uniform subset of the vertices
MAX_PAIRS = 30_000_000


def _suppression_weight(saliency: np.ndarray, is_max: np.ndarray) -> float:
    """(M - m_bar)^2 for a map normalised to M = 1; m_bar: mean of the other local maxima."""
    others = saliency[is_max & (saliency < 1.0)]
    return (1.0 - (others.mean() if others.size else 0.0)) ** 2


def multiscale_contrast_saliency(
    shape: Shape, scales: Sequence[float] = SCALES, epsilon: float = EPSILON
) -> np.ndarray:
    """Mesh saliency of Lee, Varshney and Jacobs (2005), scaled to a maximum of 1.

    Parameters
    ----------
    shape : Shape
        A validated mesh or point cloud.
    scales : sequence of float
        sigma_i in units of epsilon (the paper's 2, 3, 4, 5, 6).
    epsilon : float
        The unit of scale, as a fraction of the bounding-box diagonal (the paper's 0.3 %),
        the box taken in the principal-axes frame.

    Returns
    -------
    (V,) float64
        In [0, 1], one value per input vertex, in input order.
    """
    scales = np.asarray(scales, dtype=np.float64)
    if scales.ndim != 1 or scales.size == 0 or not np.all(scales > 0) or not epsilon > 0:
        raise ValueError("scales and epsilon should be positive")
    points, faces, index = surface_part(shape)
    curvature = mean_curvature_magnitude(points, faces)
    unit = epsilon * 2.0  # the normalised box has half-diagonal 1
    multiples = np.unique(np.concatenate([scales, 2.0 * scales]))
    sigmas = multiples * unit
    subset = _bounded_subset(points, CUTOFF * sigmas.max())
    if subset is not None:  # too many pairs: Lee's averages from a uniform subset
        on_subset = _saliency(points[subset], curvature[subset], scales, unit, multiples)
        _, nearest = cKDTree(points[subset]).query(points, k=1)
        return vertex_map(shape, index, on_subset[nearest])
    return vertex_map(shape, index, _saliency(points, curvature, scales, unit, multiples))


def _bounded_subset(points: np.ndarray, radius: float) -> np.ndarray | None:
    """Indices of one point per cubic cell when the pairs within ``radius`` would exceed
    ``MAX_PAIRS`` (None otherwise); the cell is sized for about ``MAX_PAIRS`` pairs."""
    tree = cKDTree(points)
    pairs = 0.5 * len(points) * mean_neighbour_count(tree, points, radius)
    if pairs <= MAX_PAIRS:
        return None
    keep = len(points) * np.sqrt(MAX_PAIRS / pairs)  # pairs grow as the square of the count
    spacing = np.median(tree.query(probe_points(points), k=2)[0][:, 1])
    cell = spacing * np.sqrt(len(points) / keep)
    _, first = np.unique(np.floor(points / cell).astype(np.int64), axis=0, return_index=True)
    return np.sort(first)


def _saliency(points, curvature, scales, unit, multiples) -> np.ndarray:
    """Summed, suppressed centre-surround maps of Lee et al. at each point."""
    sigmas = multiples * unit
    near = Neighbourhoods(points, CUTOFF * sigmas.max())
    averages = near.averages(curvature[near.order], sigmas, CUTOFF)
    fine = np.searchsorted(multiples, scales)
    coarse = np.searchsorted(multiples, 2.0 * scales)
    maps = np.abs(averages[fine] - averages[coarse])
    top = maps.max(axis=1, keepdims=True)
    maps = np.divide(maps, top, out=np.zeros_like(maps), where=top > 0)
    is_max = near.local_maxima(maps, CUTOFF * scales * unit)
    saliency = sum(_suppression_weight(m, x) * m for m, x in zip(maps, is_max, strict=True))
    result = np.empty(len(points))
    result[near.order] = saliency
    return result
