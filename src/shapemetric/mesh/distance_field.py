"""Gaussian of the unsigned distance to a surface, on a regular grid (thesis §3.2.3).

The field exp(-d^2 / (2 w^2)), w one voxel, is non-zero only in a thin band around the
surface, so it is computed there alone: every voxel the surface passes through gets a
seed, the exact closest surface point to its centre, and each seed writes its distance
into the voxels within the band around it, keeping the smallest. This costs
O(seeds x band^3) with seeds ~ area / voxel^2, independent of the triangle count; a full
Euclidean distance transform or a KD-tree query per band voxel was 3-6 times slower on
the 38k-vertex bunny at 256^3 (see docs/decisions/distance-field.md).

The three loops are compiled ahead of time (``mesh/_field.c``, built on installation), so a
command on a small mesh neither imports numba nor compiles anything on its first run; where
the extension was not built, the same loops run as numba kernels (``mesh/_field_numba.py``),
and the tests hold the two equal.
"""

from __future__ import annotations

import functools
import math
import os
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from shapemetric.mesh.sampling import surface_lattice

#: the field is set to zero beyond this many widths from the surface (exp(-4.5) = 0.011)
TRUNCATION = 3.0

#: radius of each seed's surfel, in voxels: seeds are about one voxel apart on the surface
DISC_RADIUS = 0.5


@dataclass(frozen=True)
class DistanceField:
    """A scalar field on a regular grid of cubic voxels.

    Attributes
    ----------
    values : (nx, ny, nz) float32
        Field value at voxel centres, in [0, 1].
    origin : (3,) float
        Position of the centre of voxel (0, 0, 0), normalised units.
    spacing : float
        Voxel edge length, normalised units.
    width : float
        The Gaussian's standard deviation, normalised units.
    """

    values: np.ndarray
    origin: np.ndarray
    spacing: float
    width: float

    def sample(self, points: np.ndarray) -> np.ndarray:
        """Trilinear interpolation at (n, 3) points (normalised units) -> (n,) float32.

        Points outside the grid take the value of the nearest boundary cell.
        """
        grid_coords = (np.asarray(points, dtype=np.float64) - self.origin) / self.spacing
        return _trilinear_around(self.values, grid_coords.reshape(-1, 3), np.zeros((1, 3))).ravel()

    def sample_around(self, centres: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """Field at every centres[i] + offsets[j] -> (n, m) float32 (normalised units).

        One fused pass: the n * m points are never stored.
        """
        grid_centres = (np.asarray(centres, dtype=np.float64) - self.origin) / self.spacing
        grid_offsets = np.asarray(offsets, dtype=np.float64) / self.spacing
        return _trilinear_around(self.values, grid_centres, grid_offsets)


#: centres sampled per thread task: large enough that a task outweighs handing it out
SAMPLE_BLOCK = 256
#: slices of the centres per sampling thread: a core another process keeps busy then takes
#: fewer of them instead of holding the whole call back (a static split per thread did)
TASKS_PER_THREAD = 8


@functools.cache
def _compiled():
    """The compiled loops (``mesh/_field.c``), or None where the extension was not built or
    ``SHAPEMETRIC_FIELD_LOOPS=numba`` asks for the numba kernels (to compare the two)."""
    if os.environ.get("SHAPEMETRIC_FIELD_LOOPS") == "numba":
        return None
    try:
        from shapemetric.mesh import _field
    except ImportError:
        return None
    return _field


def _threads() -> int:
    """Threads for sampling: numba's count where numba is in use (a batch worker sets it to
    one), else ``NUMBA_NUM_THREADS`` or the cores this process may run on."""
    if "numba" in sys.modules:
        numba = sys.modules["numba"]
        from numba.np.ufunc import parallel

        # asking a pool not yet started for its count would start it
        if parallel._is_initialized:
            return int(numba.get_num_threads())
        return int(numba.config.NUMBA_NUM_THREADS)
    if os.environ.get("NUMBA_NUM_THREADS", "").isdigit():
        return max(1, int(os.environ["NUMBA_NUM_THREADS"]))
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _trilinear_around(values, centres, offsets, compiled=True):
    """(n, m) float32 field at centres[p] + offsets[q] (grid units, (n, 3) and (m, 3) float),
    clamped to the grid. ``compiled=False`` runs the numba kernel (the reference)."""
    kernels = _compiled() if compiled else None
    values = np.ascontiguousarray(values, dtype=np.float32)
    centres = np.ascontiguousarray(centres, dtype=np.float64)
    offsets = np.ascontiguousarray(offsets, dtype=np.float64)
    if kernels is None:
        from shapemetric.mesh import _field_numba

        return _field_numba.trilinear_around(values, centres, offsets)
    out = np.empty((len(centres), len(offsets)), dtype=np.float32)

    def run(start: int, stop: int) -> None:
        kernels.trilinear_around(
            values,
            *values.shape,
            centres[start:stop],
            stop - start,
            offsets,
            len(offsets),
            out[start:stop],
        )

    threads = min(_threads(), -(-len(centres) // SAMPLE_BLOCK))
    if threads <= 1:
        run(0, len(centres))
    else:  # the loop releases the GIL: slices of the centres, handed to whichever thread is free
        tasks = min(-(-len(centres) // SAMPLE_BLOCK), TASKS_PER_THREAD * threads)
        bounds = np.linspace(0, len(centres), tasks + 1).astype(int)
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(run, bounds[:-1], bounds[1:]))
    return out


def _closest_point_per_voxel(points, origin, spacing, shape, compiled=True):
    """Index of the point nearest each voxel centre among the points inside that voxel.

    Returns (occupied voxel linear indices, ascending; chosen point index), both int64.
    """
    kernels = _compiled() if compiled else None
    points = np.ascontiguousarray(points, dtype=np.float64)
    origin = np.ascontiguousarray(origin, dtype=np.float64)
    if kernels is None:
        from shapemetric.mesh import _field_numba

        return _field_numba.closest_point_per_voxel(points, origin, float(spacing), shape)
    size = math.prod(int(n) for n in shape)
    # zeroed: the pages no point reaches are never written (the kernel stores 1 + the point)
    best = np.zeros(size, dtype=np.float32)
    who = np.zeros(size, dtype=np.int64)
    kernels.closest_point_per_voxel(points, len(points), origin, float(spacing), *shape, best, who)
    voxels = np.flatnonzero(who)
    return voxels, who[voxels] - 1


def _splat_gaussian(
    seeds, normals, disc_radius, origin, spacing, shape, reach, width, compiled=True
):
    """(nx, ny, nz) float32 Gaussian of the distance from each voxel centre to the nearest
    surfel within ``reach`` voxels (see ``mesh/_field_numba.py``)."""
    kernels = _compiled() if compiled else None
    seeds = np.ascontiguousarray(seeds, dtype=np.float64)
    normals = np.ascontiguousarray(normals, dtype=np.float64)
    origin = np.ascontiguousarray(origin, dtype=np.float64)
    if kernels is None:
        from shapemetric.mesh import _field_numba

        return _field_numba.splat_gaussian(
            seeds, normals, disc_radius, origin, spacing, shape, reach, width
        )
    grid = np.full(shape, reach * reach, dtype=np.float32)
    kernels.splat_gaussian(
        seeds,
        normals,
        len(seeds),
        float(disc_radius),
        origin,
        float(spacing),
        *shape,
        float(reach),
        float(width),
        grid,
    )
    return grid


def _exact_closest_points(vertices, faces, owners, centres):
    """Closest point to each centre on its owner triangle (trimesh's routine)."""
    import trimesh

    return trimesh.triangles.closest_point(vertices[faces[owners]], centres)


def gaussian_distance_field(
    vertices: np.ndarray,
    faces: np.ndarray | None,
    resolution: int = 256,
    margin: float = 0.1,
) -> DistanceField:
    """Gaussian distance field of a normalised surface or point cloud.

    Parameters
    ----------
    vertices : (V, 3) float
        Normalised units (see ``normalise``).
    faces : (F, 3) int or None
        None for a point cloud: the distance is then to the nearest point (one point per
        voxel, the one closest to its centre).
    resolution : int
        Voxels along the longest side of the box (the thesis uses 256).
    margin : float
        Space kept around the shape's box, normalised units (the largest descriptor scale).

    Returns
    -------
    DistanceField whose width is one voxel.
    """
    if faces is None:
        used = vertices
    else:
        referenced = np.zeros(len(vertices), dtype=bool)
        referenced[faces.ravel()] = True
        used = vertices[referenced]
    lo, hi = used.min(axis=0), used.max(axis=0)
    pad_voxels = int(np.ceil(TRUNCATION)) + 2
    spacing = float((np.max(hi - lo) + 2.0 * margin) / (resolution - 1 - 2 * pad_voxels))
    origin = lo - margin - pad_voxels * spacing
    shape = tuple(
        int(n) for n in np.ceil((hi + margin + pad_voxels * spacing - origin) / spacing) + 1
    )

    if faces is None:
        surface_points, owners = np.ascontiguousarray(vertices, dtype=np.float64), None
    else:
        surface_points, owners = surface_lattice(vertices, faces, spacing / 2.0)
    voxels, chosen = _closest_point_per_voxel(surface_points, origin, spacing, shape)
    if owners is None:
        seeds = surface_points[chosen]
        normals = np.zeros_like(seeds)
        disc_radius = 0.0
    else:
        centres = origin + spacing * np.stack(np.unravel_index(voxels, shape), axis=1)
        seeds = _exact_closest_points(vertices, faces, owners[chosen], centres)
        tri = vertices[faces[owners[chosen]]]
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        disc_radius = DISC_RADIUS * spacing
    values = _splat_gaussian(
        np.ascontiguousarray(seeds, dtype=np.float64),
        np.ascontiguousarray(normals, dtype=np.float64),
        disc_radius,
        origin,
        spacing,
        shape,
        TRUNCATION,
        spacing,
    )
    return DistanceField(values=values, origin=origin, spacing=spacing, width=spacing)
