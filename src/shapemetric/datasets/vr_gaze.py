"""Reader of the VR eye-tracking saliency set (A. Fandos, Univ. Zaragoza 2022; 32 viewers).

Format, from the set's ``README_upstream.md`` and the files themselves: a folder of
``gaze_<split>_<name>.npz``, each holding, for N = 20,000 points of one shape,

* ``xyz`` (N, 3) float32: point positions (the shapes are scaled into a 2 x 2 x 2 cube);
* ``normal`` (N, 3) float32: per-point normals, *not* unit length (lengths from about 0 to 8,
  typically 2 pi: they look like angle-weighted sums of face normals);
* ``fixation_time`` (N,) float32 >= 0: seconds each point was looked at, over all viewers;
* ``salient_binary`` (N,) uint8 in {0, 1}: the most-fixated points (about 5 %, 1 % on some);

and, for 19 of the 42 shapes, ``mesh_<name>.npz`` with ``vertices`` (M, 3) float32 and
``faces`` (F, 3) int32.

**The gaze points and the mesh vertices, as found in the data (42 shapes, 19 meshes).**
The set's notes say the gaze points are the mesh's vertices; they are, but never in the
same order:

* 14 meshes (bunny, carter, casting, chair, cow, dragon, fandisk, flowerpot, gorgoile,
  michael3, michael8, prot, rockerarm, turbine) have exactly the 20,000 gaze points as
  vertices, permuted;
* 3 meshes have fewer vertices, each one exactly a gaze point (MaxPlanck 19,999, sofa
  15,162, meca 15,000); the remaining gaze points lie near the surface but are no vertex
  (1 on MaxPlanck, 4,838 on sofa, 5,000 on meca, 144 of those salient);
* 2 meshes have vertices that are no gaze point: alien2 (23,383 vertices, 3,383 of them up
  to 0.037 from any gaze point, median 0.003) and car (20,890 vertices at 20,781 distinct
  positions, 883 of them up to 0.020 away; its 20,000 gaze points hold 19,898 distinct
  positions).

So ``faces`` are re-indexed into the gaze points: every mesh vertex is mapped to the gaze
point at its position, or, where there is none, to the nearest gaze point (a vertex-
clustering simplification of that mesh); faces that collapse (a repeated corner) and
repeated faces are dropped. ``snapped_vertices`` counts the mesh vertices that had to move
and ``alignment_error`` is the farthest move, both 0 for the 17 exact meshes: filter on
them where an exact surface matters. Gaze points that no face uses stay in ``points``
(``mesh.validate_shape`` reports them as unreferenced). Where a gaze position repeats, the
faces use one of the copies.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from shapemetric.errors import InvalidInputError

_GAZE = re.compile(r"^gaze_([^_]+)_(.+)\.npz$")
_GAZE_KEYS = ("xyz", "normal", "fixation_time", "salient_binary")
#: a mesh vertex within this fraction of the gaze points' box diagonal is "at" a gaze point
_SAME_POSITION = 1e-6


@dataclass(frozen=True)
class GazeShape:
    """One shape of the VR gaze set.

    Attributes
    ----------
    name : str
    split : str
        The ``<split>`` of the file name (``train`` for all 42 shapes of this copy).
    points : (N, 3) float64
        Gaze point positions, file units (the shape fits a 2 x 2 x 2 cube).
    normals : (N, 3) float64
        The file's normals as stored (not unit length, see the module notes).
    fixation_time : (N,) float64 >= 0
        Fixation time per point, seconds summed over viewers.
    salient : (N,) bool
        The set's binary salient points.
    faces : (F, 3) int64 or None
        Triangles indexing ``points``, when the shape has a mesh (see the module notes).
    snapped_vertices : int
        Mesh vertices with no gaze point at their position, moved to the nearest one.
    alignment_error : float or None
        The largest such move, file units (0.0 when exact); None without a mesh.
    """

    name: str
    split: str
    points: np.ndarray
    normals: np.ndarray
    fixation_time: np.ndarray
    salient: np.ndarray
    faces: np.ndarray | None
    snapped_vertices: int
    alignment_error: float | None


def _load_npz(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in keys if k not in data.files]
            if missing:
                raise InvalidInputError(f"{path}: missing array(s) {', '.join(missing)}")
            return {k: np.asarray(data[k]) for k in keys}
    except InvalidInputError:
        raise
    except Exception as exc:
        raise InvalidInputError(f"{path}: not a readable .npz file ({exc})") from None


def _read_gaze(path: Path) -> tuple[np.ndarray, ...]:
    a = _load_npz(path, _GAZE_KEYS)
    xyz = a["xyz"]
    if xyz.ndim != 2 or xyz.shape[1] != 3 or len(xyz) == 0:
        raise InvalidInputError(f"{path}: xyz should have shape (N, 3), shape is {xyz.shape}")
    n = len(xyz)
    for key, shape in (("normal", (n, 3)), ("fixation_time", (n,)), ("salient_binary", (n,))):
        if a[key].shape != shape:
            raise InvalidInputError(
                f"{path}: {key} should have shape {shape}, shape is {a[key].shape}"
            )
    points = xyz.astype(np.float64)
    normals = a["normal"].astype(np.float64)
    fixation = a["fixation_time"].astype(np.float64)
    for key, array in (("xyz", points), ("normal", normals), ("fixation_time", fixation)):
        if not np.all(np.isfinite(array)):
            raise InvalidInputError(f"{path}: {key} has NaN or inf values")
    if fixation.min() < 0:
        raise InvalidInputError(f"{path}: fixation_time has negative values")
    salient = a["salient_binary"]
    if not np.all((salient == 0) | (salient == 1)):
        raise InvalidInputError(f"{path}: salient_binary should hold only 0 and 1")
    return points, normals, fixation, salient.astype(bool)


def _read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    a = _load_npz(path, ("vertices", "faces"))
    vertices, faces = a["vertices"], a["faces"]
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise InvalidInputError(
            f"{path}: vertices should have shape (M, 3), shape is {vertices.shape}"
        )
    if not np.all(np.isfinite(vertices)):
        raise InvalidInputError(f"{path}: vertices have NaN or inf coordinates")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise InvalidInputError(f"{path}: faces should have shape (F, 3), shape is {faces.shape}")
    if not np.issubdtype(faces.dtype, np.integer):
        raise InvalidInputError(f"{path}: faces should be integers, dtype is {faces.dtype}")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InvalidInputError(
            f"{path}: face indices should be in [0, {len(vertices) - 1}], "
            f"found range [{faces.min()}, {faces.max()}]"
        )
    return vertices.astype(np.float64), faces.astype(np.int64)


def _align(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray):
    """Faces re-indexed into ``points``, the number of moved vertices and the largest move."""
    distance, nearest = cKDTree(points).query(vertices, k=1)
    tolerance = _SAME_POSITION * float(np.linalg.norm(np.ptp(points, axis=0)))
    moved = distance > tolerance
    f = nearest[faces]
    kept = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[kept]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    f = f[np.sort(first)]
    error = float(distance[moved].max()) if moved.any() else 0.0
    return f.astype(np.int64), int(moved.sum()), error


def read_vr_gaze(directory: str | os.PathLike, on_error=None) -> list[GazeShape]:
    """Read every shape of the VR gaze set in ``directory``, sorted by name (then split).

    Parameters
    ----------
    directory : str or path-like
        The folder of ``gaze_<split>_<name>.npz`` and ``mesh_<name>.npz`` files; mesh files
        without a gaze file are ignored.
    on_error : callable(name, message), optional
        Called for each shape whose files are broken, which is then left out; without it
        the first broken file raises.

    Returns
    -------
    list of GazeShape

    Raises
    ------
    InvalidInputError
        A missing folder, a folder without gaze files, or a file with missing, misshapen or
        invalid arrays (the message names the file).
    """
    folder = Path(directory)
    if not folder.is_dir():
        raise InvalidInputError(f"{folder}: no such folder")
    found = []
    for path in folder.iterdir():
        match = _GAZE.match(path.name)
        if match and path.is_file():
            found.append((match.group(2), match.group(1), path))
    if not found:
        raise InvalidInputError(f"{folder}: no gaze_<split>_<name>.npz files")
    shapes = []
    for name, split, path in sorted(found):
        try:
            points, normals, fixation, salient = _read_gaze(path)
            faces, snapped, error = None, 0, None
            mesh_path = folder / f"mesh_{name}.npz"
            if mesh_path.is_file():
                vertices, mesh_faces = _read_mesh(mesh_path)
                faces, snapped, error = _align(points, vertices, mesh_faces)
        except InvalidInputError as problem:
            if on_error is None:
                raise
            on_error(name, str(problem))
            continue
        shapes.append(
            GazeShape(name, split, points, normals, fixation, salient, faces, snapped, error)
        )
    return shapes
