"""Read meshes and point clouds from files.

trimesh parses every format; a binary PLY file of triangles (or of points alone), the common
case, is read by plyfile instead, which gives the same arrays without trimesh's import (a
quarter of a second, most of what a small input costs to read). Anything else, a text PLY
and any file plyfile cannot read included, goes to trimesh, whose reading and error messages
stay the reference."""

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


#: the PLY elements the plyfile path reads; a file with any other goes to trimesh
PLY_ELEMENTS = ("vertex", "face")
#: the names a PLY face element gives its list of corners (read as lists of exactly 3)
PLY_CORNERS = ("vertex_indices", "vertex_index")
#: bytes read to find a PLY header's format line
PLY_HEADER = 4096


def _read_ply(path: Path):
    """(vertices (V, 3) float64, faces (F, 3) int64) of a binary PLY file of triangles or of
    points alone, as ``_read_with_trimesh`` gives them; None for a text PLY (trimesh parses
    those faster), other content (polygons, other elements) or a file plyfile cannot read,
    which trimesh then reads."""
    import plyfile

    try:
        with open(path, "rb") as stream:
            if b"\nformat binary_" not in stream.read(PLY_HEADER).split(b"end_header")[0]:
                return None
            stream.seek(0)
            triangles = {name: 3 for name in PLY_CORNERS}  # plyfile refuses any other length
            data = plyfile.PlyData.read(stream, known_list_len={"face": triangles})
            return _ply_arrays(data)
    except Exception:  # noqa: BLE001 - trimesh reads it, or words what is wrong with it
        return None


def _ply_arrays(data):
    """``_read_ply``'s arrays (copies: plyfile maps the file) of a read ``PlyData``, or None."""
    names = [element.name for element in data.elements]
    if names not in (["vertex"], list(PLY_ELEMENTS)):
        return None
    vertex = data["vertex"].data
    vertices = np.stack([np.array(vertex[axis], dtype=np.float64) for axis in "xyz"], axis=1)
    if names == ["vertex"]:
        return vertices, np.empty((0, 3), dtype=np.int64)
    face = data["face"].data
    corners = next((name for name in PLY_CORNERS if name in face.dtype.names), None)
    if corners is None or len(face) == 0:
        return None
    faces = np.array(face[corners], dtype=np.int64)
    return (vertices, faces) if faces.shape == (len(face), 3) else None


def load_shape(path: str | os.PathLike) -> Shape:
    """Load and validate a triangle mesh or a point cloud.

    Any format trimesh reads (PLY, OFF, OBJ, STL, GLB, ...) is accepted, vertex order kept
    exactly as in the file (a binary PLY of triangles is read by plyfile: module notes); a
    file without faces is a point cloud. A ``.npy`` file holding a (V, 3) array is read as a
    point cloud.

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
        read = _read_ply(path) if path.suffix.lower() == ".ply" else None
        vertices, faces = read if read is not None else _read_with_trimesh(path)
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
