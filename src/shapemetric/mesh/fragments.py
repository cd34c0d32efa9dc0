"""Stray fragments of real scans: far-away bits of surface (or outlier points) that would
otherwise decide the shape's frame and grid and shrink the real shape to a dot.

A mesh's connected parts (faces sharing vertices) are ranked by area; the largest ones that
together hold half of the area are the core. A part is stray when it holds less than
``STRAY_AREA_SHARE`` of the area and lies farther than ``STRAY_DISTANCE`` core radii from the
core's box. For a point cloud, a point is an outlier when it lies farther than
``STRAY_DISTANCE`` times the 90th-percentile distance from the median point, as long as such
points are fewer than ``STRAY_AREA_SHARE`` of all. A clean shape has none, so nothing
downstream changes for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapemetric.mesh.area import face_areas
from shapemetric.mesh.validate import Shape

#: a part holding less than this share of the area (of the points, for a cloud) may be stray
STRAY_AREA_SHARE = 0.01
#: ... when it lies farther than this many core radii from the core's box
STRAY_DISTANCE = 1.0


@dataclass(frozen=True)
class MainSurface:
    """A shape without its stray fragments.

    Attributes
    ----------
    shape : Shape
        For a mesh, the same vertices with the stray parts' faces left out (their vertices are
        then unreferenced); for a cloud, the inlier points only.
    stray : (V,) bool
        Input vertices left out: used by stray parts only (outlier points of a cloud).
    parts : int
        Connected parts of the mesh (1 for a cloud).
    largest_share : float
        Share of the surface area in the largest part (1 for a cloud).
    stray_parts : int
        Parts (points, for a cloud) left out.
    stray_share : float
        Share of the surface area (of the points, for a cloud) left out, in [0, 1).
    """

    shape: Shape
    stray: np.ndarray
    parts: int = 1
    largest_share: float = 1.0
    stray_parts: int = 0
    stray_share: float = 0.0

    @property
    def clean(self) -> bool:
        return self.stray_parts == 0

    def extend(self, values: np.ndarray, vertices: np.ndarray) -> np.ndarray:
        """Per-vertex values of ``shape`` -> (V,) values on every input vertex: a left-out
        vertex takes the value of its nearest kept vertex.

        Parameters
        ----------
        values : (len(shape.vertices),) float
        vertices : (V, 3) float, the input vertices (input units).
        """
        values = np.asarray(values, dtype=np.float64)
        if self.clean:
            return values
        from scipy.spatial import cKDTree

        full = np.empty(len(vertices), dtype=np.float64)
        if self.shape.faces is None:  # a cloud: values belong to the kept points only
            full[~self.stray] = values
            kept = np.flatnonzero(~self.stray)
        else:
            full[:] = values
            kept = np.flatnonzero(~self.shape.unreferenced)
        missing = np.flatnonzero(self.stray)
        _, nearest = cKDTree(vertices[kept]).query(vertices[missing], k=1)
        full[missing] = full[kept[nearest]]
        return full

    def warnings(self) -> list[str]:
        """What was found, in words, for the JSON's ``warnings``."""
        found = []
        if self.stray_parts and self.shape.faces is None:
            found.append(
                f"{self.stray_parts} outlier point(s) far from the main shape left out "
                f"({100 * self.stray_share:.2g} % of the points); they take the value of the "
                "nearest kept point"
            )
        elif self.stray_parts:
            found.append(
                f"{self.stray_parts} stray fragment(s) far from the main shape left out "
                f"({100 * self.stray_share:.2g} % of the surface area); their vertices take the "
                "value of the nearest kept vertex"
            )
        if self.parts - self.stray_parts > 1:
            found.append(
                f"{self.parts - self.stray_parts} disconnected parts kept (the largest holds "
                f"{100 * self.largest_share:.3g} % of the area)"
            )
        return found


def _box_gap(lo, hi, core_lo, core_hi) -> float:
    """Distance between two axis-aligned boxes (0 when they overlap)."""
    gap = np.maximum(0.0, np.maximum(core_lo - hi, lo - core_hi))
    return float(np.linalg.norm(gap))


def main_surface(shape: Shape) -> MainSurface:
    """The shape without stray far fragments or outlier points (see the module's notes).

    Parameters
    ----------
    shape : Shape, validated.

    Returns
    -------
    MainSurface (``shape`` itself, ``clean`` True, when nothing is stray).
    """
    if shape.is_point_cloud:
        return _main_cloud(shape)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    vertices, faces = shape.vertices, shape.faces
    n = len(vertices)
    rows = np.concatenate([faces[:, 0], faces[:, 1]])
    cols = np.concatenate([faces[:, 1], faces[:, 2]])
    graph = coo_matrix((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n, n))
    parts, label = connected_components(graph, directed=False)
    face_label = label[faces[:, 0]]
    used_labels, face_part = np.unique(face_label, return_inverse=True)
    area = np.bincount(face_part, weights=face_areas(vertices, faces))
    share = area / area.sum()
    count = len(used_labels)
    none = np.zeros(n, dtype=bool)
    if count == 1:
        return MainSurface(shape, none, 1, 1.0)
    order = np.argsort(-share)
    core_count = int(np.searchsorted(np.cumsum(share[order]), 0.5) + 1)
    core = np.zeros(count, dtype=bool)
    core[order[:core_count]] = True
    core_vertices = vertices[np.unique(faces[core[face_part]])]
    core_lo, core_hi = core_vertices.min(axis=0), core_vertices.max(axis=0)
    radius = 0.5 * np.linalg.norm(core_hi - core_lo)
    stray = np.zeros(count, dtype=bool)
    for part in np.flatnonzero(~core & (share < STRAY_AREA_SHARE)):
        points = vertices[np.unique(faces[face_part == part])]
        gap = _box_gap(points.min(axis=0), points.max(axis=0), core_lo, core_hi)
        stray[part] = gap > STRAY_DISTANCE * radius
    largest = float(share.max())
    if not stray.any():
        return MainSurface(shape, none, count, largest)
    keep_faces = ~stray[face_part]
    kept_faces = faces[keep_faces]
    used = np.zeros(n, dtype=bool)
    used[kept_faces.ravel()] = True
    cleaned = Shape(vertices, kept_faces, shape.dropped_faces, ~used)
    left_out = ~used & ~shape.unreferenced
    return MainSurface(
        cleaned, left_out, count, largest, int(stray.sum()), float(share[stray].sum())
    )


def _main_cloud(shape: Shape) -> MainSurface:
    points = shape.vertices
    centre = np.median(points, axis=0)
    distance = np.linalg.norm(points - centre, axis=1)
    reach = np.quantile(distance, 0.9)
    outlier = (
        distance > (1.0 + STRAY_DISTANCE) * 2.0 * reach
        if reach > 0
        else np.zeros(len(points), dtype=bool)
    )
    share = float(outlier.mean())
    if not outlier.any() or share >= STRAY_AREA_SHARE or (~outlier).sum() < 4:
        return MainSurface(shape, np.zeros(len(points), dtype=bool))
    inliers = points[~outlier]
    cleaned = Shape(inliers, None, 0, np.zeros(len(inliers), dtype=bool))
    return MainSurface(cleaned, outlier, 1, 1.0, int(outlier.sum()), share)
