"""Similarity frame that puts a shape at the origin with radius 1 (thesis §3.2.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapemetric.mesh.fragments import main_surface
from shapemetric.mesh.validate import Shape

#: a shape farther from the origin than this many times its size is measured about its mean
FAR_FROM_ORIGIN = 100.0


@dataclass(frozen=True)
class Frame:
    """x_normalised = scale * (x - center) @ axes.T

    Attributes
    ----------
    center : (3,) float
        Area-weighted centroid of the surface (mean point of a cloud), input units.
    axes : (3, 3) float
        Rows are the principal axes of the surface's second moment, a proper rotation.
    scale : float
        1 / (half the diagonal of the tight box in that frame): input units -> radius 1.
    """

    center: np.ndarray
    axes: np.ndarray
    scale: float

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) input-unit points -> (n, 3) normalised points."""
        return self.scale * (np.asarray(points, dtype=np.float64) - self.center) @ self.axes.T


def _surface_moments(vertices: np.ndarray, faces: np.ndarray):
    """Per-face areas and centroids, the surface centroid and its second moment about 0."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    total = area.sum()
    s = a + b + c
    centroid = area @ s / (3.0 * total)
    # E[x x'] over a triangle = (a a' + b b' + c c' + s s') / 12 with s = a + b + c.
    second = sum((p * area[:, None]).T @ p for p in (a, b, c, s))
    return area, s / 3.0, centroid, second / (12.0 * total)


def normalising_frame(shape: Shape) -> Frame:
    """The frame of thesis §3.2.2, made rotation invariant.

    The thesis scales "the half diagonal of the tight bounding box" to 1. An axis-aligned
    box changes with the shape's orientation, so the box is taken in the principal-axes
    frame of the surface; for a shape already aligned with its principal axes the two agree.

    Stray far fragments of a scan (``mesh.fragments.main_surface``) are left out of the
    centroid, the axes and the box, so that one triangle far away cannot shrink the real
    shape to a dot; a clean shape's frame is unchanged by this.
    """
    shape = main_surface(shape).shape
    if shape.is_point_cloud:
        points = shape.vertices
        center = points.mean(axis=0)
        centered = points - center
        cov = centered.T @ centered / len(points)
        anchors, weights = points, np.ones(len(points))
    else:
        points = shape.surface_vertices
        # moments about a near point when the shape lies far from the origin (survey
        # coordinates): E[xx'] - cc' would cancel away the shape's own spread
        extent = float(np.ptp(points, axis=0).max())
        mean = points.mean(axis=0)
        near = mean if np.linalg.norm(mean) > FAR_FROM_ORIGIN * extent else np.zeros(3)
        weights, anchors, center, second = _surface_moments(shape.vertices - near, shape.faces)
        cov = second - np.outer(center, center)
        anchors, center = anchors + near, center + near
    _, vectors = np.linalg.eigh(cov)
    axes = vectors[:, ::-1].T.copy()
    # fix each axis' sign by the skew of the shape along it, so that a rotated copy of
    # the shape lands on exactly the same normalised coordinates
    skew = weights @ (((anchors - center) @ axes.T) ** 3)
    axes[skew < 0] *= -1.0
    if np.linalg.det(axes) < 0:
        axes[2] = -axes[2]
    local = (points - center) @ axes.T
    half_diagonal = 0.5 * np.linalg.norm(local.max(axis=0) - local.min(axis=0))
    return Frame(center=center, axes=axes, scale=1.0 / half_diagonal)
