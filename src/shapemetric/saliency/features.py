"""Feature points from a saliency map (thesis §3.4.5).

A vertex is a candidate when its saliency is a local maximum over its 1-ring (its k nearest
neighbours for a point cloud) and above the mean of all local-maximum values. Candidates are
taken in decreasing saliency, each kept only if it lies at least ``separation`` (geodesic,
normalised units: radius 1) from every point kept before. Geodesic distances come from the
heat method (Crane et al. 2013) as implemented by potpourri3d, which handles meshes and point
clouds alike and precomputes its factorisation once per shape.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from shapemetric.errors import InvalidInputError
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import Shape
from shapemetric.saliency.parameters import SEPARATION

#: neighbours that stand in for the 1-ring of a point-cloud point
CLOUD_NEIGHBOURS = 10

#: clouds this small use straight-line distances (the heat solver needs ~30 neighbours)
SMALL_CLOUD = 40


@dataclass(frozen=True)
class FeaturePoints:
    """Feature points of a shape, most salient first.

    Attributes
    ----------
    vertices : (k,) int, input vertex ids.
    positions : (k, 3) float, input units.
    saliency : (k,) float, the map's value at each point.
    candidates : int, local maxima above the threshold, before separation.
    """

    vertices: np.ndarray
    positions: np.ndarray
    saliency: np.ndarray
    candidates: int

    def to_json(self) -> dict:
        return {
            "n_points": int(self.vertices.size),
            "candidates": self.candidates,
            "points": [
                {"vertex": int(v), "position": [float(c) for c in p], "saliency": float(s)}
                for v, p, s in zip(self.vertices, self.positions, self.saliency, strict=True)
            ],
        }


def _neighbour_pairs(shape: Shape, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Directed (i, j) pairs of neighbouring vertices: mesh edges, or k-NN for a cloud."""
    if shape.faces is None:
        k = min(CLOUD_NEIGHBOURS + 1, len(points))
        _, neighbours = cKDTree(points).query(points, k=k)
        i = np.repeat(np.arange(len(points)), k - 1)
        return i, neighbours[:, 1:].ravel()
    f = shape.faces
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    return i, j


def local_maxima(shape: Shape, values: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(m,) int: vertices whose value is >= every neighbour's and > the smallest of them."""
    i, j = _neighbour_pairs(shape, points)
    highest = np.full(len(values), -np.inf)
    lowest = np.full(len(values), np.inf)
    np.maximum.at(highest, i, values[j])
    np.minimum.at(lowest, i, values[j])
    has_neighbours = np.isfinite(highest)
    return np.flatnonzero(has_neighbours & (values >= highest) & (values > lowest))


class _Geodesics:
    """Heat-method distances on the surface part of a shape, in normalised units."""

    def __init__(self, shape: Shape, points: np.ndarray):
        import potpourri3d as pp3d

        self.points = points
        self.solver = None
        if shape.faces is None:
            self.local = np.arange(len(points))
            if len(points) > SMALL_CLOUD:  # potpourri3d needs a neighbourhood per point
                self.solver = pp3d.PointCloudHeatSolver(points)
        else:
            used = np.flatnonzero(~shape.unreferenced)
            self.local = np.full(len(points), -1)
            self.local[used] = np.arange(len(used))
            self.solver = pp3d.MeshHeatMethodDistanceSolver(points[used], self.local[shape.faces])
        self.global_ids = np.flatnonzero(self.local >= 0)

    def from_vertex(self, vertex: int) -> np.ndarray:
        """(V,) geodesic distance from ``vertex`` to every vertex (inf off the surface)."""
        distance = np.full(len(self.local), np.inf)
        if self.solver is None:  # a tiny cloud: straight-line distances
            distance = np.linalg.norm(self.points - self.points[vertex], axis=1)
        else:
            distance[self.global_ids] = self.solver.compute_distance(int(self.local[vertex]))
        return distance


def feature_points(shape: Shape, values, separation: float = SEPARATION) -> FeaturePoints:
    """Well-separated salient vertices (thesis §3.4.5).

    Parameters
    ----------
    shape : Shape
    values : (V,) float, a saliency map, one value per input vertex.
    separation : float
        Least geodesic distance between two feature points, normalised units (radius 1).
    """
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (len(shape.vertices),):
        raise InvalidInputError(
            f"the map has {values.size} values but the shape has {len(shape.vertices)} vertices"
        )
    if not np.all(np.isfinite(values)):
        raise InvalidInputError("the map has NaN or inf values")
    if not 0 <= separation < float("inf"):
        raise InvalidInputError(f"separation should be finite and >= 0, is {separation}")
    points = normalising_frame(shape).apply(shape.vertices)
    maxima = local_maxima(shape, values, points)
    maxima = maxima[~shape.unreferenced[maxima]]
    if maxima.size == 0:
        empty = np.empty(0, dtype=np.int64)
        return FeaturePoints(empty, np.empty((0, 3)), np.empty(0), 0)
    candidates = maxima[values[maxima] > values[maxima].mean()]
    if candidates.size == 0:  # all maxima equal
        candidates = maxima
    order = candidates[np.argsort(-values[candidates], kind="stable")]
    geodesics = _Geodesics(shape, points)
    free = np.ones(len(order), dtype=bool)
    kept = []
    for index, vertex in enumerate(order):
        if not free[index]:
            continue
        kept.append(vertex)
        free &= geodesics.from_vertex(vertex)[order] >= separation
    kept = np.asarray(kept, dtype=np.int64)
    return FeaturePoints(kept, shape.vertices[kept], values[kept], int(candidates.size))
