"""Read meshes and point clouds from files (trimesh does the parsing)."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.mesh.validate import Shape, validate_shape


def _read_with_trimesh(path: Path):
    import trimesh

    logging.getLogger("trimesh").setLevel(logging.ERROR)
    try:
        loaded = trimesh.load(str(path), process=False, validate=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InvalidInputError(f"{path}: not a readable mesh or point cloud ({reason})") from None
    if isinstance(loaded, trimesh.Scene):
        geometries = [g for g in loaded.dump() if hasattr(g, "vertices")]
        if not geometries:
            raise InvalidInputError(f"{path}: the file holds no geometry")
        meshes = [g for g in geometries if isinstance(g, trimesh.Trimesh)]
        loaded = trimesh.util.concatenate(meshes) if meshes else geometries[0]
    vertices = np.asarray(getattr(loaded, "vertices", np.empty((0, 3))))
    faces = np.asarray(getattr(loaded, "faces", np.empty((0, 3), dtype=np.int64)))
    return vertices, faces


def load_shape(path: str | os.PathLike) -> Shape:
    """Load and validate a triangle mesh or a point cloud.

    Any format trimesh reads (PLY, OFF, OBJ, STL, GLB, ...) is accepted, vertex order
    kept exactly as in the file; a file without faces is a point cloud. A ``.npy``
    file holding a (V, 3) array is read as a point cloud.

    Parameters
    ----------
    path : str or path-like

    Raises
    ------
    InvalidInputError
        Missing, empty, unreadable or invalid input (see ``validate_shape``).
    """
    path = Path(path)
    if not path.exists():
        raise InvalidInputError(f"{path}: no such file")
    if not path.is_file():
        raise InvalidInputError(f"{path}: not a file")
    if path.stat().st_size == 0:
        raise InvalidInputError(f"{path}: the file is empty")
    if path.suffix.lower() == ".npy":
        try:
            vertices = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise InvalidInputError(f"{path}: not a readable .npy array ({exc})") from None
        faces = None
    else:
        vertices, faces = _read_with_trimesh(path)
    if vertices.size == 0:
        raise InvalidInputError(f"{path}: the file holds no vertices")
    try:
        return validate_shape(vertices, faces)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: {exc}") from None


def position_dtype(vertices) -> np.dtype:
    """The narrowest float type that stores every coordinate exactly: float32 when the
    positions survive a round trip through it (a float32 file, small coordinates), else
    float64 (survey offsets, positions read from a float64 file).

    Parameters
    ----------
    vertices : (V, 3) array_like of float, input units.
    """
    v = np.asarray(vertices, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        exact = np.array_equal(v.astype(np.float32).astype(np.float64), v)
    return np.dtype(np.float32) if exact else np.dtype(np.float64)
