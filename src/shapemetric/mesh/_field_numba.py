"""The distance field's loops as numba kernels: the reference the compiled kernels
(``mesh/_field.c``) are tested against, and what runs where they were not built.

Each is the plain loop its C twin follows step for step (``mesh.distance_field`` calls
whichever is present)."""

import numba
import numpy as np


@numba.njit(parallel=True, fastmath=True, cache=True)
def trilinear_around(values, centres, offsets):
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
def closest_point_per_voxel(points, origin, spacing, shape):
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
def splat_gaussian(seeds, normals, disc_radius, origin, spacing, shape, reach, width):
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
