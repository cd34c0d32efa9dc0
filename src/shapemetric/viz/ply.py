"""PLY with per-vertex saliency as ``quality`` and as colours (MeshLab, Blender, CloudCompare)."""

from __future__ import annotations

import os

import numpy as np
import plyfile

from shapemetric.files import atomic_path
from shapemetric.mesh.io import position_dtype
from shapemetric.viz.colormap import DEFAULT_COLORMAP, DEFAULT_SCALE, saliency_colors


def write_saliency_ply(
    path: str | os.PathLike,
    vertices: np.ndarray,
    faces: np.ndarray | None,
    values: np.ndarray,
    colormap: str = DEFAULT_COLORMAP,
    scale: str = DEFAULT_SCALE,
) -> None:
    """Write a binary PLY: x, y, z, quality (float32), red, green, blue, alpha.

    Positions are float32 when that stores them exactly, else float64
    (``mesh.io.position_dtype``): survey-style coordinates come back unchanged.

    Parameters
    ----------
    path : output file, written atomically.
    vertices : (V, 3) float, input units.
    faces : (F, 3) int or None (a point cloud).
    values : (V,) float, one per vertex, stored as they are in ``quality``.
    colormap, scale : the colours' map and scale (``viz.colormap.COLOUR_SCALES``).
    """
    vertices = np.asarray(vertices)
    values = np.asarray(values)
    if values.shape != (len(vertices),):
        raise ValueError(f"values should have shape ({len(vertices)},), shape is {values.shape}")
    rgba = saliency_colors(values, colormap, scale)
    position = position_dtype(vertices).str
    vertex = np.empty(
        len(vertices),
        dtype=[
            ("x", position),
            ("y", position),
            ("z", position),
            ("quality", "f4"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
            ("alpha", "u1"),
        ],
    )
    for i, axis in enumerate("xyz"):
        vertex[axis] = vertices[:, i]
    vertex["quality"] = values
    for i, channel in enumerate(("red", "green", "blue", "alpha")):
        vertex[channel] = rgba[:, i]
    elements = [plyfile.PlyElement.describe(vertex, "vertex")]
    if faces is not None and len(faces):
        face = np.empty(len(faces), dtype=[("vertex_indices", "i4", (3,))])
        face["vertex_indices"] = faces
        elements.append(plyfile.PlyElement.describe(face, "face"))
    with atomic_path(path) as temporary:
        plyfile.PlyData(elements, comments=["saliency by shapemetric"]).write(str(temporary))


def write_mesh_ply(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write a binary PLY of a triangle mesh alone: x, y, z and the faces (positions as in
    ``write_saliency_ply``), atomically."""
    vertices = np.asarray(vertices)
    position = position_dtype(vertices).str
    vertex = np.empty(len(vertices), dtype=[("x", position), ("y", position), ("z", position)])
    for i, axis in enumerate("xyz"):
        vertex[axis] = vertices[:, i]
    face = np.empty(len(faces), dtype=[("vertex_indices", "i4", (3,))])
    face["vertex_indices"] = faces
    elements = [
        plyfile.PlyElement.describe(vertex, "vertex"),
        plyfile.PlyElement.describe(face, "face"),
    ]
    with atomic_path(path) as temporary:
        plyfile.PlyData(elements, comments=["shapemetric"]).write(str(temporary))
