"""Reader of the Schelling points benchmark (Chen, Saparov, Pang & Funkhouser, SIGGRAPH 2012).

"Schelling points on 3D surface meshes": 400 watertight SHREC'07 meshes (20 classes), the
points each user clicked on each mesh, and a per-vertex Schelling distribution (the clicks
blurred over the surface), the data of thesis Tables 3.1-3.2. The data are not available to
this project, so the format was taken from the library the authors' group wrote the data
with, T. Funkhouser's GAPS (github.com/tomfunkhouser/gaps): ``R3MeshProperty::ReadValues`` /
``WriteValues`` and ``ReadPoints`` (pkgs/R3Shapes/R3MeshProperty.cpp), and ``WritePoints``
in apps/msh2pts/msh2pts.cpp:

* mesh ``.off``: vertex ids are positions in the file's vertex list, from 0;
* ``.val``: ASCII, one value per vertex in vertex order (written ``"%g\\n"``, read as
  whitespace-separated numbers);
* ``.pid``: ASCII, one vertex id per line (written ``"%d\\n"``), **0-based** (GAPS keeps ids
  below the vertex count). GAPS's reader silently skips id 0 and out-of-range ids; here 0
  is a valid id and an out-of-range id is an error.

How the files of a mesh are named in the distribution could not be checked, so
``read_schelling`` pairs them by name (its docstring gives the rule) and rejects a file it
cannot pair rather than guess.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.mesh.io import load_shape

_SEPARATORS = ("_", "-", ".")
_INTEGER = re.compile(r"[+-]?[0-9]+")


@dataclass(frozen=True)
class SchellingShape:
    """One mesh of the Schelling benchmark with its files.

    Attributes
    ----------
    name : str
        The mesh file's stem.
    vertices : (V, 3) float64
        All vertices, in file order and file units.
    faces : (F, 3) int64
        The mesh's non-degenerate faces (``mesh.validate_shape``).
    values : (V,) float64 or None
        The ``.val`` per-vertex Schelling distribution, when there is one.
    user_points : tuple of (k,) int64
        0-based vertex ids clicked, one array per ``.pid`` file (sorted by file name).
    users : tuple of str
        The stems of those ``.pid`` files.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    values: np.ndarray | None
    user_points: tuple[np.ndarray, ...]
    users: tuple[str, ...]


def _tokens(path: Path) -> list[str]:
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such file")
    try:
        return path.read_text(encoding="ascii").split()
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"{path}: not a readable ASCII file ({exc})") from None


def read_val(path: str | os.PathLike, n_vertices: int) -> np.ndarray:
    """Read a ``.val`` file: one number per vertex, in vertex order.

    Parameters
    ----------
    path : str or path-like
    n_vertices : int
        The mesh's vertex count; the file must hold exactly that many values.

    Returns
    -------
    (n_vertices,) float64

    Raises
    ------
    InvalidInputError
        Missing file, a token that is not a number, NaN or inf, or the wrong count.
    """
    tokens = _tokens(path)
    try:
        values = np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        bad = next(t for t in tokens if not _is_float(t))
        raise InvalidInputError(f"{path}: {bad!r} is not a number") from None
    if values.size != n_vertices:
        raise InvalidInputError(
            f"{path}: {values.size} values but the mesh has {n_vertices} vertices"
        )
    if not np.all(np.isfinite(values)):
        raise InvalidInputError(f"{path}: NaN or inf values")
    return values


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def read_pid(path: str | os.PathLike, n_vertices: int, index_base: int = 0) -> np.ndarray:
    """Read a ``.pid`` file: vertex ids, one per line (any whitespace accepted).

    Parameters
    ----------
    path : str or path-like
    n_vertices : int
        The mesh's vertex count, for the range check.
    index_base : 0 or 1
        The id of the first vertex in the file: 0 for GAPS ``.pid`` files.

    Returns
    -------
    (k,) int64
        0-based vertex ids in file order (repeats kept); empty for an empty file.

    Raises
    ------
    InvalidInputError
        Missing file, a token that is not an integer, or an id out of range.
    """
    if index_base not in (0, 1):
        raise InvalidInputError(f"index_base should be 0 or 1, got {index_base}")
    tokens = _tokens(path)
    bad = [t for t in tokens if not _INTEGER.fullmatch(t)]
    if bad:
        raise InvalidInputError(f"{path}: {bad[0]!r} is not an integer vertex id")
    ids = np.array([int(t) for t in tokens], dtype=np.int64) - index_base
    return check_vertex_ids(ids, n_vertices, index_base, path)


def check_vertex_ids(ids: np.ndarray, n_vertices: int, index_base: int, path) -> np.ndarray:
    """Return 0-based ``ids`` if all are in [0, n_vertices), else name the first bad one."""
    if ids.size and (ids.min() < 0 or ids.max() >= n_vertices):
        first = int(ids[(ids < 0) | (ids >= n_vertices)][0]) + index_base
        raise InvalidInputError(
            f"{path}: vertex id {first} is out of range for {n_vertices} vertices "
            f"({index_base}-based ids run {index_base}..{n_vertices - 1 + index_base})"
        )
    return ids


def _owner(path: Path, meshes: dict[str, Path]) -> str | None:
    if path.parent.name in meshes:
        return path.parent.name
    stem = path.stem
    owners = [
        name
        for name in meshes
        if stem == name or any(stem.startswith(name + sep) for sep in _SEPARATORS)
    ]
    return max(owners, key=len) if owners else None


def read_schelling(directory: str | os.PathLike) -> list[SchellingShape]:
    """Read every ``.off`` mesh under ``directory`` with its ``.val`` and ``.pid`` files.

    Files are found in ``directory`` and all its sub-folders and paired by name:

    * a ``.val`` belongs to the mesh of the same stem (``12.off`` and ``12.val``);
    * a ``.pid`` belongs to the mesh named by its folder (``12/user3.pid``), else to the
      mesh whose stem is its own stem or starts it followed by ``_``, ``-`` or ``.``
      (``12.pid``, ``12_user3.pid``); the longest such mesh stem wins.

    Parameters
    ----------
    directory : str or path-like

    Returns
    -------
    list of SchellingShape, sorted by name.

    Raises
    ------
    InvalidInputError
        A missing folder, no mesh, two meshes or two ``.val`` files with one name, a file
        that pairs with no mesh, or an invalid mesh, ``.val`` or ``.pid`` (named).
    """
    folder = Path(directory)
    if not folder.is_dir():
        raise InvalidInputError(f"{folder}: no such folder")
    meshes: dict[str, Path] = {}
    for path in sorted(folder.rglob("*.off")):
        if path.stem in meshes:
            raise InvalidInputError(
                f"{path}: a second mesh named {path.stem!r} (also {meshes[path.stem]})"
            )
        meshes[path.stem] = path
    if not meshes:
        raise InvalidInputError(f"{folder}: no .off meshes")
    values: dict[str, Path] = {}
    for path in sorted(folder.rglob("*.val")):
        if path.stem not in meshes:
            raise InvalidInputError(f"{path}: no mesh {path.stem}.off to pair it with")
        if path.stem in values:
            raise InvalidInputError(
                f"{path}: a second .val for mesh {path.stem!r} (also {values[path.stem]})"
            )
        values[path.stem] = path
    points: dict[str, list[Path]] = {name: [] for name in meshes}
    for path in sorted(folder.rglob("*.pid")):
        owner = _owner(path, meshes)
        if owner is None:
            raise InvalidInputError(f"{path}: no mesh to pair it with (by folder or name)")
        points[owner].append(path)
    shapes = []
    for name in sorted(meshes):
        shape = load_shape(meshes[name])
        if shape.is_point_cloud:
            raise InvalidInputError(f"{meshes[name]}: the mesh has no faces")
        n = len(shape.vertices)
        pids = sorted(points[name], key=lambda p: p.name)
        shapes.append(
            SchellingShape(
                name=name,
                vertices=shape.vertices,
                faces=shape.faces,
                values=read_val(values[name], n) if name in values else None,
                user_points=tuple(read_pid(p, n) for p in pids),
                users=tuple(p.stem for p in pids),
            )
        )
    return shapes
