"""How many points lie near a point: the estimate that sizes neighbourhood searches (no
compiled loops here, so that interpolation does not import numba)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: points probed to estimate neighbour counts
PROBES = 256


def probe_points(points: np.ndarray, count: int = PROBES) -> np.ndarray:
    """(min(count, n), 3) points spread evenly through the array order, deterministic."""
    return points[np.linspace(0, len(points) - 1, min(len(points), count)).astype(int)]


def mean_neighbour_count(tree: cKDTree, points: np.ndarray, radius: float) -> float:
    """Mean number of the tree's points within ``radius`` of (up to 256 of) ``points``."""
    return float(tree.query_ball_point(probe_points(points), radius, return_length=True).mean())
