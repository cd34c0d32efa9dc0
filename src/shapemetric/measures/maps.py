"""Measures of a saliency map against human data (thesis §3.4.3, after Borji and Itti 2013).

* ``lcc``: linear correlation coefficient of two maps (continuous ground truth);
* ``nss``: normalised scanpath saliency at fixated points;
* ``gaussian_blur``: the Gaussian filter of a map over a surface's points;
* ``auc_blur_curve``: AUC of salient points after blurring the map at a range of scales
  (thesis Fig. 3.7, where AUC is "sensitive to the blurring of saliency maps").

All maps are per point: ``values[i]`` belongs to ``points[i]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from shapemetric.errors import InvalidInputError
from shapemetric.measures.roc import roc_auc
from shapemetric.mesh.interpolate import gaussian_interpolate
from shapemetric.mesh.neighbour_count import mean_neighbour_count

#: the thesis' blur scales (Fig. 3.7), normalised units: 0, 0.02, ..., 0.2
THESIS_SCALES = tuple(round(0.02 * i, 2) for i in range(11))


def _map(values, name: str) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1:
        raise InvalidInputError(f"{name} should be a (n,) map, shape is {v.shape}")
    if v.size == 0:
        raise InvalidInputError(f"{name} is empty")
    if not np.all(np.isfinite(v)):
        raise InvalidInputError(f"{name} has NaN or inf values")
    return v


def _maps(values, name: str) -> np.ndarray:
    """A (n,) map or (n, k) stack of maps, checked."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 2:
        if v.shape[0] == 0 or v.shape[1] == 0:
            raise InvalidInputError(f"{name} is empty")
        if not np.all(np.isfinite(v)):
            raise InvalidInputError(f"{name} has NaN or inf values")
        return v
    return _map(v, name)


def _standardised(v: np.ndarray) -> np.ndarray:
    """(v - mean) / std, population std; all zeros for a constant map (to rounding).

    A constant map carries no information, so it is normalised to zeros, as GAPS's
    ``R3MeshProperty::Normalize`` does: its LCC and NSS are then 0, the chance level (and
    its AUC is 1/2), rather than an error in the middle of an evaluation.
    """
    std = v.std()
    if std <= 1e-12 * np.abs(v).max():
        return np.zeros_like(v)
    return (v - v.mean()) / std


def lcc(a, b) -> float:
    """Pearson's linear correlation coefficient of two maps, in [-1, 1].

    As the thesis computes it: each map is normalised by its own mean and (population)
    standard deviation, and LCC is the inner product of the two normalised maps divided by
    the number of points. It is unchanged by any positive affine rescaling of either map,
    and 0 when either map is constant.

    Parameters
    ----------
    a, b : (n,) array_like of float
        Two maps over the same n points.

    Returns
    -------
    float
    """
    a = _map(a, "a")
    b = _map(b, "b")
    if a.shape != b.shape:
        raise InvalidInputError(f"the maps differ in length: {a.size} and {b.size}")
    return float(np.dot(_standardised(a), _standardised(b)) / a.size)


def nss(values, fixated) -> float:
    """Normalised scanpath saliency: the mean z-score of the map over the fixated points.

    The map is normalised to zero mean and unit (population) standard deviation over all
    points, then averaged over the fixated ones: 0 is chance, positive means the map is
    higher where people looked. For the fixation indicator itself with k of n points
    fixated, NSS = sqrt((n - k) / k). A constant map scores 0.

    Parameters
    ----------
    values : (n,) array_like of float
    fixated : (n,) array_like of bool, at least one True

    Returns
    -------
    float
    """
    v = _map(values, "values")
    mask = np.asarray(fixated)
    if mask.shape != v.shape:
        raise InvalidInputError(f"fixated should have shape {v.shape}, shape is {mask.shape}")
    if mask.dtype != bool:
        raise InvalidInputError(f"fixated should be a bool mask, dtype is {mask.dtype}")
    if not mask.any():
        raise InvalidInputError("fixated marks no point")
    return float(_standardised(v)[mask].mean())


def _points(points, n: int | None = None) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InvalidInputError(f"points should have shape (n, 3), shape is {p.shape}")
    if n is not None and len(p) != n:
        raise InvalidInputError(f"{len(p)} points but {n} values")
    if not np.all(np.isfinite(p)):
        raise InvalidInputError("points have NaN or inf coordinates")
    return p


def _binned(points: np.ndarray, values: np.ndarray, cell: float):
    """Points pooled into cubic cells: centroid, mean value and count of each cell."""
    keys = np.floor(points / cell).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    centres = np.stack([np.bincount(inverse, points[:, d]) for d in range(3)], axis=1)
    centres /= counts[:, None]
    flat = values.reshape(len(values), -1)
    means = np.stack([np.bincount(inverse, flat[:, k]) for k in range(flat.shape[1])], axis=1)
    means /= counts[:, None]
    return centres, means.reshape((len(counts),) + values.shape[1:]), counts.astype(np.float64)


def gaussian_blur(points, values, sigma: float, max_sources: int = 512) -> np.ndarray:
    """Gaussian filter of a map over a surface's points (Euclidean distances, within 3 sigma).

    Each point gets the Gaussian-weighted mean of the values at the points closer than
    3 sigma to it (itself included), the filter the thesis uses to carry saliency to
    vertices (eq. 3.2) and to blur maps before computing AUC (§3.4.3).

    **Approximation for large sigma.** The exact filter costs about n c kernel evaluations,
    c being the mean number of points within 3 sigma of a point (estimated from 256
    points), and c grows as sigma^2 on a surface: at sigma = 0.2 on a shape of radius 1
    with 20,000 points, c is about 7,000. When c exceeds ``max_sources`` (and there are more
    than ``max_sources`` points), the points are first pooled into cubic cells of edge
    sigma / 3: each cell becomes one source at its points' centroid, carrying their mean
    value and weighted by their number. Every point is still a target. The kernel varies
    little across a cell, so the error is second order in cell / sigma, deterministic (no
    sampling noise to lower an AUC), and the cost is about n times the number of cells
    within 3 sigma (a few hundred), whatever n. Small sigma is always computed exactly.
    On the VR set's bunny (20,000 points, its fixation map) at the default threshold, the
    pooled filter differs from the exact one by at most 0.8 % of the map's range and the AUC
    of the salient points by at most 0.001, at scales 0.06-0.2, for 5-20 times less time.

    Parameters
    ----------
    points : (n, 3) array_like of float
        The surface's points (vertices or samples), in the units sigma is given in: the
        thesis' scales are in normalised units (radius 1, ``mesh.normalise``).
    values : (n,) or (n, k) array_like of float
        The map, one value per point, or k maps blurred together (the weights are built once).
    sigma : float >= 0
        Width of the Gaussian, same units as ``points``; 0 returns a copy of ``values``.
    max_sources : int >= 1
        Mean number of points within 3 sigma above which the pooled filter is used.

    Returns
    -------
    (n,) or (n, k) float64
        The blurred map(s); a constant map stays the same constant.
    """
    v = _maps(values, "values")
    p = _points(points, len(v))
    if not np.isfinite(sigma) or sigma < 0:
        raise InvalidInputError(f"sigma should be finite and >= 0, got {sigma}")
    if int(max_sources) != max_sources or max_sources < 1:
        raise InvalidInputError(f"max_sources should be an integer >= 1, got {max_sources}")
    if sigma == 0:
        return v.copy()
    if len(p) > max_sources and mean_neighbour_count(cKDTree(p), p, 3.0 * sigma) > max_sources:
        centres, means, counts = _binned(p, v, sigma / 3.0)
        return gaussian_interpolate(centres, means, p, float(sigma), sample_weights=counts)
    return gaussian_interpolate(p, v, p, float(sigma))


@dataclass(frozen=True)
class BlurCurve:
    """AUC of a map's salient points at each blur scale (thesis Fig. 3.7).

    Attributes
    ----------
    scales : (S,) float
        Blur sigmas, in the points' units (normalised units, radius 1, in the thesis).
    auc : (S,) float
        AUC of the positive points against the other points after blurring at each scale.
    peak_auc : float
        The largest AUC (what the thesis' plot legend reports).
    peak_scale : float
        The (first) scale where it is reached.
    """

    scales: np.ndarray
    auc: np.ndarray
    peak_auc: float
    peak_scale: float


def auc_blur_curve(
    points,
    values,
    positives,
    scales=THESIS_SCALES,
    *,
    max_sources: int = 512,
) -> BlurCurve:
    """AUC of the human salient points after Gaussian blurring of the map at each scale.

    The thesis' protocol (§3.4.3, Fig. 3.7): AUC is sensitive to how much a map is blurred,
    so each map is filtered with Gaussians of scales 0 to 0.2 (``gaussian_blur``) and the
    AUC of the positive (salient, fixated) points against all the other points is computed
    at every scale (``roc_auc``: the probability that a random positive scores above a
    random other point, ties 1/2); methods are compared at their peak.

    Parameters
    ----------
    points : (n, 3) array_like of float
        The surface's points, **in normalised units** (radius 1, as ``mesh.normalise``
        produces) so that the scales mean what they mean in the thesis.
    values : (n,) array_like of float
        The map to evaluate.
    positives : (n,) array_like of bool
        The salient points; at least one, and not all.
    scales : (S,) array_like of float >= 0
        Blur sigmas, normalised units (default ``THESIS_SCALES``: 0, 0.02, ..., 0.2;
        0 means no blur).
    max_sources
        Passed to ``gaussian_blur``: above this many points within 3 sigma, the blur pools
        points into cells of sigma / 3 (see there).

    Returns
    -------
    BlurCurve
    """
    return auc_blur_curves(
        points,
        _map(values, "values")[:, None],
        positives,
        scales,
        max_sources=max_sources,
    )[0]


def auc_blur_curves(
    points,
    maps,
    positives,
    scales=THESIS_SCALES,
    *,
    max_sources: int = 512,
) -> list[BlurCurve]:
    """``auc_blur_curve`` of k maps of the same points at once, one blur per scale.

    Parameters
    ----------
    maps : (n, k) array_like of float, one column per map.
    points, positives, scales, max_sources : as ``auc_blur_curve``.

    Returns
    -------
    list of k BlurCurve, in column order.
    """
    v = np.asarray(maps, dtype=np.float64)
    if v.ndim != 2:
        raise InvalidInputError(f"maps should have shape (n, k), shape is {v.shape}")
    v = _maps(v, "maps")
    p = _points(points, len(v))
    labels = np.asarray(positives)
    if labels.shape != (len(v),):
        raise InvalidInputError(f"positives should have shape ({len(v)},), shape is {labels.shape}")
    if labels.dtype != bool:
        raise InvalidInputError(f"positives should be a bool mask, dtype is {labels.dtype}")
    if labels.all() or not labels.any():
        raise InvalidInputError("positives need at least one positive and one other point")
    s = np.asarray(scales, dtype=np.float64).ravel()
    if s.size == 0 or not np.all(np.isfinite(s)) or s.min() < 0:
        raise InvalidInputError("scales should be a non-empty list of finite values >= 0")
    auc = np.empty((v.shape[1], s.size))
    for j, sigma in enumerate(s):
        blurred = gaussian_blur(p, v, sigma, max_sources=max_sources)
        auc[:, j] = [roc_auc(blurred[:, i], labels) for i in range(v.shape[1])]
    curves = []
    for row in auc:
        peak = int(np.argmax(row))
        curves.append(
            BlurCurve(scales=s, auc=row, peak_auc=float(row[peak]), peak_scale=float(s[peak]))
        )
    return curves
