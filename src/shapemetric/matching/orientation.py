"""Telling a map from its mirror image by the surfaces' orientation.

No intrinsic quantity (Laplacian eigenvectors, a learned metric of rotation-invariant inputs)
separates a bilaterally symmetric shape from its mirror image, so an intrinsic matcher returns
the true map or its left-right mirror about equally often. The surfaces' orientation does
separate them: a map that keeps orientation sends a small triangle of target points that turns
anticlockwise about the outward normal to source points that also turn anticlockwise about
theirs; a reflection reverses every such triangle.

``orientation_agreement`` scores a point map by that test over many small triangles of sampled
target points: about +1 for an orientation-preserving map, about -1 for a mirrored one, near 0
for a map that scrambles the surface.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from shapemetric.errors import InvalidInputError

#: nearest sampled neighbours of a point that form its test triangles (all pairs: 28 for 8)
NEIGHBOURS = 8


@dataclass(frozen=True)
class OrientedSurface:
    """Vertex positions with outward unit normals.

    Attributes
    ----------
    points : (n, 3) float64
    normals : (n, 3) float64, unit length, pointing out of the enclosed volume.
    """

    points: np.ndarray
    normals: np.ndarray

    @property
    def n(self) -> int:
        return len(self.points)


def oriented_surface(vertices, faces) -> OrientedSurface:
    """Area-weighted vertex normals of a triangle mesh, turned outward.

    The faces' winding fixes the normals up to one global sign, chosen so that the signed
    volume is positive (outward normals on a closed surface). A mesh whose faces are not wound
    consistently has no orientation to test; its normals are then meaningless.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (F, 3) int
    """
    import trimesh

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.all(np.isfinite(vertices)):
        raise InvalidInputError("an oriented surface needs finite (n, 3) vertices")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise InvalidInputError("an oriented surface needs (F, 3) triangle faces")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InvalidInputError(f"face vertex ids should lie in [0, {len(vertices)})")
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    normals = np.array(mesh.vertex_normals, dtype=np.float64)
    corners = vertices[faces] - vertices.mean(axis=0)
    volume = np.einsum("fi,fi->f", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])).sum()
    if volume < 0:
        normals = -normals
    return OrientedSurface(vertices, normals)


def _triangles(points: np.ndarray) -> np.ndarray:
    """(T, 3) ids of small triangles: each point with every pair of its nearest neighbours."""
    k = min(NEIGHBOURS, len(points) - 1)
    if k < 2:
        return np.empty((0, 3), dtype=np.int64)
    _, near = cKDTree(points).query(points, k=k + 1)
    pairs = np.array(list(itertools.combinations(range(1, k + 1), 2)))
    centre = np.repeat(near[:, 0], len(pairs))
    return np.c_[centre, near[:, pairs[:, 0]].ravel(), near[:, pairs[:, 1]].ravel()]


def _turns(surface: OrientedSurface, triangles: np.ndarray) -> np.ndarray:
    """(T,) sign of each triangle's turn about the outward normal at its first corner."""
    p = surface.points[triangles]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return np.sign(np.einsum("ti,ti->t", cross, surface.normals[triangles[:, 0]]))


def orientation_agreement(
    p2p: np.ndarray, rows: np.ndarray, source: OrientedSurface, target: OrientedSurface
) -> float:
    """In [-1, 1]: how consistently a map keeps the surfaces' orientation.

    Parameters
    ----------
    p2p : (len(rows),) int
        Source vertex of each target vertex in ``rows``.
    rows : (p,) int
        Target vertices the map is known on (p >= 3).
    source, target : OrientedSurface

    Returns
    -------
    float
        Mean of ``turn(target triangle) * turn(mapped source triangle)`` over the small
        triangles of the ``rows`` points (``_triangles``): +1 when every triangle keeps its
        orientation, -1 for a mirror image; a triangle whose corners map onto a line counts 0.
    """
    rows = np.asarray(rows, dtype=np.int64)
    p2p = np.asarray(p2p, dtype=np.int64)
    if p2p.shape != rows.shape:
        raise InvalidInputError(f"the map has {p2p.size} entries for {rows.size} target points")
    triangles = _triangles(target.points[rows])
    if len(triangles) == 0:
        return 0.0
    kept = _turns(OrientedSurface(target.points[rows], target.normals[rows]), triangles)
    mapped = _turns(source, p2p[triangles])
    return float(np.mean(kept * mapped))
