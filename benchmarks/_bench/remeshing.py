"""Meshes as the matching benchmarks hand them to both methods, and the re-meshing that
gives each side of a pair its own triangulation (quadric decimation, ``fast-simplification``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh: (V, 3) float64 vertices, (F, 3) int64 faces."""

    vertices: np.ndarray
    faces: np.ndarray


def decimate(vertices: np.ndarray, faces: np.ndarray, count: int) -> Mesh:
    """The mesh simplified by quadric decimation to about ``count`` vertices, vertices no face
    uses dropped."""
    import fast_simplification

    reduction = 1.0 - count / len(vertices)
    points, triangles = fast_simplification.simplify(
        np.asarray(vertices, dtype=np.float64), faces.astype(np.int64), reduction, agg=7
    )
    used = np.unique(triangles)
    index = np.full(len(points), -1)
    index[used] = np.arange(len(used))
    return Mesh(np.asarray(points, dtype=np.float64)[used], index[triangles].astype(np.int64))
