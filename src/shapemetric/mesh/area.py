"""Triangle areas of a mesh."""

from __future__ import annotations

import numpy as np


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) float64 area of each triangle, in squared units of ``vertices`` (V, 3)."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def surface_area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Total triangle area, in squared units of ``vertices``."""
    return float(face_areas(vertices, faces).sum())
