"""Multi-scale spherical-harmonic shell descriptors (Kazhdan et al. 2003; thesis §3.2.3).

For a point p, scale tau and shell k = 1..K the field is sampled on the sphere of radius
tau k / K around p, and the descriptor holds the amplitude ||f_l|| of each band
l = 0..L-1 of that spherical function, a rotation-invariant quantity. Scales that share a
radius (0.04 * 2/8 = 0.02 * 4/8) share the field samples, so the default 5 scales x 8
shells need only 24 distinct spheres instead of 40. Each sphere gets a Lebedev rule dense
enough for the voxel size (see ``quadrature_for``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from shapemetric.mesh.distance_field import DistanceField
from shapemetric.mesh.scales import THESIS_SCALES


@dataclass(frozen=True)
class SphereQuadrature:
    """Directions, weights and the real SH basis of a Lebedev rule.

    Attributes
    ----------
    directions : (Q, 3) float, unit vectors.
    weights : (Q,) float, quadrature weights summing to 4 pi.
    basis : (Q, B^2) float
        Real orthonormal spherical harmonics of degrees 0..B-1, times the quadrature
        weight, so ``f @ basis`` gives the SH coefficients of samples f.
    band : (B^2,) int
        The degree l of each basis column.
    """

    directions: np.ndarray
    weights: np.ndarray
    basis: np.ndarray
    band: np.ndarray


#: degrees of the Lebedev rules scipy provides, and their numbers of points
LEBEDEV_ORDERS = (
    3,
    5,
    7,
    9,
    11,
    13,
    15,
    17,
    19,
    21,
    23,
    25,
    27,
    29,
    31,
    35,
    41,
    47,
    53,
    59,
    65,
    71,
    77,
    83,
    89,
    95,
    101,
    107,
    113,
    119,
    125,
    131,
)
LEBEDEV_POINTS = (
    6,
    14,
    26,
    38,
    50,
    74,
    86,
    110,
    146,
    170,
    194,
    230,
    266,
    302,
    350,
    434,
    590,
    770,
    974,
    1202,
    1454,
    1730,
    2030,
    2354,
    2702,
    3074,
    3470,
    3890,
    4334,
    4802,
    5294,
    5810,
)


def quadrature_for(bands: int, min_points: float = 0.0) -> SphereQuadrature:
    """The smallest Lebedev rule that is exact for bands < ``bands`` and has >= min_points.

    A shell of radius r cuts the thin band of the distance field in curves about a voxel
    wide; points much sparser than a voxel alias them and break rotation invariance, so
    large shells need many more points than the 86 that exactness alone asks for.
    """
    for order, points in zip(LEBEDEV_ORDERS, LEBEDEV_POINTS, strict=True):
        if order >= 2 * bands - 1 and points >= min_points:
            return sphere_quadrature(bands, order)
    return sphere_quadrature(bands, LEBEDEV_ORDERS[-1])


@lru_cache(maxsize=64)
def sphere_quadrature(bands: int, order: int | None = None) -> SphereQuadrature:
    """A Lebedev rule of degree ``order`` (default 2 bands - 1, the least that is exact
    for products of two functions of degree < bands) with the real SH basis of the bands.

    The rule is octahedrally symmetric, so reflecting the shape in a coordinate plane
    permutes the directions and leaves the amplitudes exactly unchanged. Rules are kept in the
    user's cache folder (``cache_folder()``) after their first use, which spares later runs
    the import of scipy's quadrature and special functions; the cached rule is the computed
    one, bit for bit.
    """
    least = 2 * bands - 1
    order = min(o for o in LEBEDEV_ORDERS if o >= (least if order is None else order))
    path = _cache_path(bands, order)
    if path is not None and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = [data[key] for key in ("directions", "weights", "basis", "band")]
            return SphereQuadrature(*arrays)
        except (OSError, ValueError, KeyError, EOFError):
            pass  # a damaged cache file is recomputed and rewritten
    rule = computed_sphere_quadrature(bands, order)
    if path is not None:
        _store(path, rule)
    return rule


def computed_sphere_quadrature(bands: int, order: int) -> SphereQuadrature:
    """``sphere_quadrature`` computed with scipy, without the cache."""
    from scipy.integrate import lebedev_rule
    from scipy.special import sph_harm_y

    directions, weights = lebedev_rule(order)
    directions = directions.T
    polar = np.arccos(np.clip(directions[:, 2], -1.0, 1.0))
    azimuth = np.arctan2(directions[:, 1], directions[:, 0])
    columns, degree = [], []
    for ell in range(bands):
        for m in range(-ell, ell + 1):
            y = sph_harm_y(ell, abs(m), polar, azimuth)
            if m == 0:
                columns.append(y.real)
            elif m > 0:
                columns.append(np.sqrt(2.0) * y.real)
            else:
                columns.append(np.sqrt(2.0) * y.imag)
            degree.append(ell)
    basis = np.stack(columns, axis=1) * weights[:, None]
    return SphereQuadrature(directions, weights, basis, np.asarray(degree))


def cache_folder() -> Path:
    """Where computed rules are kept: ``$SHAPEMETRIC_CACHE``, else
    ``$XDG_CACHE_HOME/shapemetric`` or ``~/.cache/shapemetric``."""
    if os.environ.get("SHAPEMETRIC_CACHE"):
        return Path(os.environ["SHAPEMETRIC_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "shapemetric"


def _cache_path(bands: int, order: int) -> Path | None:
    if os.environ.get("SHAPEMETRIC_NO_CACHE") == "1":
        return None
    import scipy  # the package alone, cheap; its rules may change between releases

    return cache_folder() / "sphere" / f"sh{bands}_lebedev{order}_scipy{scipy.__version__}.npz"


def _store(path: Path, rule: SphereQuadrature) -> None:
    """Write the rule atomically; a cache that cannot be written is simply not used."""
    from shapemetric.files import atomic_path

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as temporary:
            np.savez(
                temporary,
                directions=rule.directions,
                weights=rule.weights,
                basis=rule.basis,
                band=rule.band,
            )
    except OSError:
        pass


def shell_radii(scales, shells: int) -> tuple[np.ndarray, np.ndarray]:
    """Distinct shell radii and, per (scale, shell), the index of its radius.

    Returns
    -------
    radii : (R,) float, sorted.
    index : (S, K) int, radii[index[s, k]] = scales[s] * (k + 1) / shells.
    """
    all_radii = np.outer(np.asarray(scales, dtype=np.float64), np.arange(1, shells + 1) / shells)
    rounded = np.round(all_radii, 12)
    radii, index = np.unique(rounded, return_inverse=True)
    return radii, index.reshape(all_radii.shape)


def band_amplitudes(samples: np.ndarray, quad: SphereQuadrature) -> np.ndarray:
    """Amplitudes ||f_l|| of spherical functions sampled at the directions of ``quad``.

    Parameters
    ----------
    samples : (..., Q) float, function values at the quadrature directions.
    quad : SphereQuadrature with B^2 basis columns.

    Returns
    -------
    (..., B) float
    """
    bands = int(quad.band.max()) + 1
    coefficients = samples @ quad.basis.astype(samples.dtype)
    energy = np.zeros(coefficients.shape[:-1] + (bands,), dtype=np.float64)
    for ell in range(bands):
        energy[..., ell] = np.sum(coefficients[..., quad.band == ell] ** 2, axis=-1)
    return np.sqrt(energy)


def shell_descriptors(
    field: DistanceField,
    points: np.ndarray,
    scales=THESIS_SCALES,
    shells: int = 8,
    bands: int = 8,
    density: float = 0.25,
    chunk: int = 8192,
    progress=None,
) -> np.ndarray:
    """Concatenated multi-scale SH descriptors of points on a normalised shape.

    Parameters
    ----------
    field : DistanceField
    points : (N, 3) float, normalised units.
    scales : sequence of float
        Region radii tau, normalised units.
    shells, bands : int
        K concentric shells per region, amplitudes of bands l = 0..bands-1 per shell.
    density : float
        Sphere points per voxel^2 of shell area (at least the 86 of an exact rule for 8
        bands). On a bumpy sphere at 256^3, rotating the shape about the point changes the
        descriptor of each scale by at most 3.4 % at 0.25 (3.2 % at 1, the grid's own
        error), and by up to 10 % at the largest scale at 0, the least exact rule
        everywhere.
    chunk : int
        Points processed at a time (bounds memory to about chunk x Q floats). Keep it
        large: alternating many small numba and BLAS calls costs more than the work.
    progress : callable(float) or None
        Called after each block with the points finished, as a fraction of all shells
        (the calls add up to N).

    Returns
    -------
    (N, len(scales) * shells * bands) float64, ordered scale-major, then shell, then band.
    """
    radii, index = shell_radii(scales, shells)
    rules = [quadrature_for(bands, density * 4.0 * np.pi * (r / field.spacing) ** 2) for r in radii]
    points = np.asarray(points, dtype=np.float64)
    order = locality_order(field, points)
    ordered = points[order]
    amplitudes = np.empty((len(points), len(radii), bands), dtype=np.float64)
    for r, (radius, quad) in enumerate(zip(radii, rules, strict=True)):
        offsets = radius * quad.directions
        for start in range(0, len(points), chunk):
            block = ordered[start : start + chunk]
            samples = field.sample_around(block, offsets)
            amplitudes[order[start : start + len(block)], r] = band_amplitudes(samples, quad)
            if progress is not None:
                progress(len(block) / len(radii))
    return amplitudes[:, index, :].reshape(len(points), -1)


#: edge of the blocks of voxels by which ``locality_order`` sorts points
LOCALITY_BLOCK = 8


def locality_order(field: DistanceField, points: np.ndarray) -> np.ndarray:
    """(N,) int64 permutation that visits ``points`` block of voxels by block, so that the
    shells of consecutive points read the same part of the field from memory caches (the
    bundled bunny's descriptors: 6 % less time on one thread, 19 % on two, best of 6 runs).
    Each point's descriptor is the same in any order, to float32 rounding.
    """
    blocks = np.floor((points - field.origin) / (field.spacing * LOCALITY_BLOCK)).astype(np.int64)
    return np.lexsort((blocks[:, 2], blocks[:, 1], blocks[:, 0]))
