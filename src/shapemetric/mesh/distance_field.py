"""Gaussian of the unsigned distance to a surface, on a regular grid (thesis §3.2.3).

The field exp(-d^2 / (2 w^2)), w one voxel, is non-zero only in a thin band around the
surface, so it is computed there alone: every voxel the surface passes through gets a
seed, the exact closest surface point to its centre, and each seed writes its distance
into the voxels within the band around it, keeping the smallest. This costs
O(seeds x band^3) with seeds ~ area / voxel^2, independent of the triangle count; a full
Euclidean distance transform or a KD-tree query per band voxel was 3-6 times slower on
the 38k-vertex bunny at 256^3 (see docs/decisions/distance-field.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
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


@numba.njit(parallel=True, fastmath=True, cache=True)
def _trilinear_around(values, centres, offsets):
    nx, ny, nz = values.shape
    out = np.empty((centres.shape[0], offsets.shape[0]), dtype=np.float32)
    for p in numba.prange(centres.shape[0]):
        for q in range(offsets.shape[0]):
            x = min(max(centres[p, 0] + offsets[q, 0], 0.0), nx - 1.001)
            y = min(max(centres[p, 1] + offsets[q, 1], 0.0), ny - 1.001)
            z = min(max(centres[p, 2] + offsets[q, 2], 0.0), nz - 1.001)
            i, j, k = int(x), int(y), int(z)
            fx, fy, fz = x - i, y - j, z - k
            c00 = values[i, j, k] * (1 - fz) + values[i, j, k + 1] * fz
            c01 = values[i, j + 1, k] * (1 - fz) + values[i, j + 1, k + 1] * fz
            c10 = values[i + 1, j, k] * (1 - fz) + values[i + 1, j, k + 1] * fz
            c11 = values[i + 1, j + 1, k] * (1 - fz) + values[i + 1, j + 1, k + 1] * fz
            out[p, q] = (c00 * (1 - fy) + c01 * fy) * (1 - fx) + (c10 * (1 - fy) + c11 * fy) * fx
    return out


@numba.njit(cache=True)
def _closest_point_per_voxel(points, origin, spacing, shape):
    """Index of the point nearest each voxel centre among the points inside that voxel.

    Returns (occupied voxel linear indices, chosen point index), both int64.
    """
    nx, ny, nz = shape
    best = np.full(nx * ny * nz, np.inf, dtype=np.float32)
    who = np.full(nx * ny * nz, -1, dtype=np.int64)
    count = 0
    for p in range(points.shape[0]):
        gx = (points[p, 0] - origin[0]) / spacing
        gy = (points[p, 1] - origin[1]) / spacing
        gz = (points[p, 2] - origin[2]) / spacing
        i, j, k = int(np.floor(gx + 0.5)), int(np.floor(gy + 0.5)), int(np.floor(gz + 0.5))
        d2 = (gx - i) ** 2 + (gy - j) ** 2 + (gz - k) ** 2
        lin = (i * ny + j) * nz + k
        if who[lin] < 0:
            count += 1
        if d2 < best[lin]:
            best[lin] = d2
            who[lin] = p
    voxels = np.empty(count, dtype=np.int64)
    chosen = np.empty(count, dtype=np.int64)
    n = 0
    for lin in range(who.size):
        if who[lin] >= 0:
            voxels[n] = lin
            chosen[n] = who[lin]
            n += 1
    return voxels, chosen


@numba.njit(cache=True)
def _splat_gaussian(seeds, normals, disc_radius, origin, spacing, shape, reach, width):
    """Gaussian of the distance from each voxel centre to the nearest surfel within reach.

    A surfel is a disc of radius ``disc_radius`` centred at a seed, normal to its normal
    (a zero normal makes it a point). Each seed visits only the voxels of the ball of
    radius ``reach`` voxels around it. Distances are in voxel units internally.
    """
    nx, ny, nz = shape
    reach2 = reach * reach
    d2grid = np.full((nx, ny, nz), reach2, dtype=np.float32)
    radius = int(np.ceil(reach)) + 1
    rho = disc_radius / spacing
    for s in range(seeds.shape[0]):
        gx = (seeds[s, 0] - origin[0]) / spacing
        gy = (seeds[s, 1] - origin[1]) / spacing
        gz = (seeds[s, 2] - origin[2]) / spacing
        mx, my, mz = normals[s, 0], normals[s, 1], normals[s, 2]
        ci, cj = int(np.floor(gx + 0.5)), int(np.floor(gy + 0.5))
        for i in range(max(ci - radius, 0), min(ci + radius + 1, nx)):
            rx = i - gx
            if rx * rx >= reach2:
                continue
            for j in range(max(cj - radius, 0), min(cj + radius + 1, ny)):
                ry = j - gy
                rest = reach2 - rx * rx - ry * ry
                if rest <= 0.0:
                    continue
                half = np.sqrt(rest)
                for k in range(max(int(np.ceil(gz - half)), 0), min(int(gz + half) + 1, nz)):
                    rz = k - gz
                    r2 = rx * rx + ry * ry + rz * rz
                    along = rx * mx + ry * my + rz * mz
                    across = np.sqrt(max(r2 - along * along, 0.0)) - rho
                    d2 = along * along + (across * across if across > 0.0 else 0.0)
                    if d2 < d2grid[i, j, k]:
                        d2grid[i, j, k] = d2
    scale = -0.5 * (spacing / width) ** 2
    flat = d2grid.ravel()
    for v in range(flat.size):
        flat[v] = np.exp(scale * flat[v]) if flat[v] < reach2 else 0.0
    return d2grid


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
