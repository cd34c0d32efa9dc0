"""Ground truth between re-meshed copies of meshes that share one topology.

Bodies drawn from one parametric model (anny, SMPL, a registered template) correspond vertex
for vertex, which makes matching them too easy: a matcher can lean on the shared
triangulation. Re-meshing each copy on its own (a quadric decimation, say) removes that, and
the ground truth survives through the original surface:

1. ``locate`` puts every vertex of a re-meshed copy on its own original: the closest surface
   point, as a triangle of the shared topology and barycentric coordinates
   (`SurfacePoints`).
2. The same triangle and coordinates name the same material point on every copy, so for a
   target vertex the true source vertex is the source's re-meshed vertex nearest that point
   (`corresponding_vertices`). The nearest vertex is looked for on a ``reference`` copy of
   the topology (the source in a rest pose, say) where no two parts of the surface touch, so
   a hand resting on a thigh cannot send the truth across the gap.
3. A template symmetric left to right gives the mirror-image truth too: ``mirror_map``
   pairs each vertex with the one nearest its reflection, and a reflected surface point is
   the same coordinates on the reflected triangle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from shapemetric.errors import InvalidInputError

#: nearest triangle centroids searched for each point's closest surface point
CANDIDATES = 16


@dataclass(frozen=True)
class SurfacePoints:
    """Points on a triangle mesh, by triangle and barycentric coordinates.

    Attributes
    ----------
    triangles : (P,) int64
        Row of the mesh's faces each point lies on.
    barycentric : (P, 3) float64
        Coordinates of each point in its triangle (non-negative, summing to 1).
    distances : (P,) float64
        How far each located point was from the surface, in the mesh's units (0 for points
        given on it).
    """

    triangles: np.ndarray
    barycentric: np.ndarray
    distances: np.ndarray

    def positions(self, vertices, faces) -> np.ndarray:
        """(P, 3) the points on a copy of the mesh: ``vertices`` (V, 3) on the same ``faces``."""
        corners = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)[self.triangles]]
        return np.einsum("pk,pkd->pd", self.barycentric, corners)


def _mesh(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise InvalidInputError(f"vertices should have shape (V, 3), shape is {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise InvalidInputError(f"faces should have shape (F, 3), shape is {faces.shape}")
    if not np.issubdtype(faces.dtype, np.integer):
        raise InvalidInputError("faces should hold integer vertex ids")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InvalidInputError(f"faces should hold vertex ids in [0, {len(vertices)})")
    return vertices, faces.astype(np.int64)


def locate(points, vertices, faces, candidates: int = CANDIDATES) -> SurfacePoints:
    """The closest surface point of each of ``points`` (P, 3) on the mesh (V, 3), (F, 3).

    Each point is tested against the ``candidates`` triangles whose centroids are nearest;
    on a mesh of well-shaped triangles that holds the closest one (on a re-meshed copy of
    the same surface the points lie on or next to it).
    """
    import trimesh

    vertices, faces = _mesh(vertices, faces)
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InvalidInputError(f"points should have shape (P, 3), shape is {points.shape}")
    corners = vertices[faces]
    k = int(min(candidates, len(faces)))
    nearest = cKDTree(corners.mean(axis=1)).query(points, k=k)[1].reshape(len(points), k)
    flat = nearest.ravel()
    repeated = np.repeat(points, k, axis=0)
    closest = trimesh.triangles.closest_point(corners[flat], repeated)
    gaps = np.linalg.norm(closest - repeated, axis=1).reshape(len(points), k)
    best = np.argmin(gaps, axis=1)
    rows = np.arange(len(points))
    triangles = nearest[rows, best]
    on_surface = closest.reshape(len(points), k, 3)[rows, best]
    barycentric = trimesh.triangles.points_to_barycentric(corners[triangles], on_surface)
    barycentric = np.clip(barycentric, 0.0, None)
    barycentric /= barycentric.sum(axis=1, keepdims=True)
    return SurfacePoints(triangles.astype(np.int64), barycentric, gaps[rows, best])


def mirror_map(vertices, axis: int = 0, tolerance: float = 1e-4) -> np.ndarray:
    """(V,) int64: the vertex nearest each vertex's reflection through the plane
    ``x[axis] = 0``, for a mesh symmetric about that plane.

    Raises InvalidInputError when a reflected vertex lies further than ``tolerance`` times
    the bounding-box diagonal from every vertex (the mesh is not symmetric about the plane)
    or when the map is not its own inverse.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise InvalidInputError(f"vertices should have shape (V, 3), shape is {vertices.shape}")
    if axis not in (0, 1, 2):
        raise InvalidInputError(f"axis should be 0, 1 or 2, got {axis!r}")
    reflected = vertices.copy()
    reflected[:, axis] *= -1.0
    gaps, mirror = cKDTree(vertices).query(reflected)
    diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    worst = float(gaps.max()) / diagonal if diagonal > 0 else 0.0
    if worst > tolerance:
        raise InvalidInputError(
            f"the mesh is not symmetric about x[{axis}] = 0: a reflected vertex lies "
            f"{worst:.2g} diagonals from the nearest vertex (tolerance {tolerance:g})"
        )
    mirror = mirror.astype(np.int64)
    if not np.array_equal(mirror[mirror], np.arange(len(vertices))):
        raise InvalidInputError("the mirror map is not its own inverse (duplicate vertices?)")
    return mirror


def corresponding_vertices(
    target: SurfacePoints,
    source: SurfacePoints,
    faces,
    reference,
    mirror=None,
) -> np.ndarray:
    """For each re-meshed target vertex, the re-meshed source vertex at the same point.

    Parameters
    ----------
    target, source : SurfacePoints
        Each re-meshed copy's vertices on its own original (``locate``), both originals on
        the shared ``faces``.
    faces : (F, 3) int
        The shared topology.
    reference : (V, 3) float
        One copy of the topology on which nearness is judged (say the source in a rest pose,
        where no parts of the surface touch).
    mirror : (V,) int or None
        ``mirror_map`` of the topology: the truth of the mirror-image map instead.

    Returns
    -------
    (n_target,) int64
        Source vertex ids.
    """
    reference, faces = _mesh(reference, faces)
    corners = faces if mirror is None else np.asarray(mirror, dtype=np.int64)[faces]
    if corners.min() < 0 or corners.max() >= len(reference):
        raise InvalidInputError(f"the mirror map should hold vertex ids in [0, {len(reference)})")
    wanted = target.positions(reference, corners)
    available = source.positions(reference, faces)
    return cKDTree(available).query(wanted)[1].astype(np.int64)
