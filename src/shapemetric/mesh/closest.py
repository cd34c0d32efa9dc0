"""Exact distances from points to a triangle surface (simplification error, Hausdorff distance).

Each point's nearest triangle is searched exactly: the triangle whose centroid is nearest
gives a first bound, and only triangles that a sweep along x and their bounding spheres
cannot rule out are measured (the closest point on a triangle by its Voronoi regions, Ericson,
*Real-Time Collision Detection*, 2005, §5.1.5).
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.spatial import cKDTree

from shapemetric.errors import InvalidInputError


def point_surface_distances(points, vertices, faces) -> np.ndarray:
    """(N,) float64: the distance from each point to the nearest point of the triangles
    ``faces`` over ``vertices`` (input units)."""
    q = np.ascontiguousarray(points, dtype=np.float64)
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    if q.ndim != 2 or q.shape[1] != 3:
        raise InvalidInputError(f"points should have shape (N, 3), shape is {q.shape}")
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise InvalidInputError("the surface needs (V, 3) vertices and (F, 3) faces")
    if f.min() < 0 or f.max() >= len(v):
        raise InvalidInputError("face indices should index the vertices")
    corners = v[f]
    centroids = corners.mean(axis=1)
    radii = np.sqrt(((corners - centroids[:, None, :]) ** 2).sum(axis=2).max(axis=1))
    _, nearest = cKDTree(centroids).query(q)
    order = np.argsort(centroids[:, 0], kind="stable")
    return _distances(q, corners, centroids, radii, order, centroids[order, 0], nearest)


@numba.njit(cache=True)
def _closest_on_triangle(p, a, b, c):
    """Squared distance from p to triangle abc (Ericson 2005, §5.1.5)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = ab @ ap
    d2 = ac @ ap
    if d1 <= 0.0 and d2 <= 0.0:
        x = a
    else:
        bp = p - b
        d3 = ab @ bp
        d4 = ac @ bp
        if d3 >= 0.0 and d4 <= d3:
            x = b
        else:
            vc = d1 * d4 - d3 * d2
            if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
                x = a + (d1 / (d1 - d3)) * ab
            else:
                cp = p - c
                d5 = ab @ cp
                d6 = ac @ cp
                if d6 >= 0.0 and d5 <= d6:
                    x = c
                else:
                    vb = d5 * d2 - d1 * d6
                    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
                        x = a + (d2 / (d2 - d6)) * ac
                    else:
                        va = d3 * d6 - d5 * d4
                        if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
                            x = b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b)
                        else:
                            total = va + vb + vc
                            if total == 0.0:  # a degenerate triangle: its nearest corner
                                best = a
                                for corner in (b, c):
                                    if (p - corner) @ (p - corner) < (p - best) @ (p - best):
                                        best = corner
                                x = best
                            else:
                                x = a + ab * (vb / total) + ac * (vc / total)
    d = p - x
    return d @ d


@numba.njit(parallel=True, cache=True)
def _distances(points, corners, centroids, radii, order, xs, nearest):
    out = np.empty(points.shape[0])
    reach = radii.max()
    for i in numba.prange(points.shape[0]):
        p = points[i]
        t = nearest[i]
        best = _closest_on_triangle(p, corners[t, 0], corners[t, 1], corners[t, 2])
        bound = np.sqrt(best)
        lo = np.searchsorted(xs, p[0] - bound - reach, side="left")
        hi = np.searchsorted(xs, p[0] + bound + reach, side="right")
        for j in range(lo, hi):
            t = order[j]
            g = p - centroids[t]
            gap = np.sqrt(g @ g) - radii[t]
            if gap > 0.0 and gap * gap >= best:
                continue
            d = _closest_on_triangle(p, corners[t, 0], corners[t, 1], corners[t, 2])
            if d < best:
                best = d
        out[i] = np.sqrt(best)
    return out
