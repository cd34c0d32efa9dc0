"""Reader of the interest-point benchmark of Dutagaci, Cheung & Godil (The Visual Computer 2012).

"Evaluation of 3D interest point detection techniques via human-generated ground truth"
(NIST): 43 meshes, each with the interest points marked by 16 subjects (thesis §3.4.5 and
Fig. 3.9; the distribution has two sets, A and B). The data are not available to
this project. The published MATLAB distribution (``3DInterestPoint/``), as public code that
reads it shows (scipy ``loadmat`` calls on ``MODEL_DATASET/<model>.mat``,
``IP_BENCHMARK/OUTPUT_DATA/GROUND_TRUTH_{A,B}/<model>.mat`` and
``IP_BENCHMARK/ALGORITHMs_INTEREST_POINTS/<method>/<model>.mat``), stores:

* a model as a ``.mat`` file with ``V`` (V, 3) vertex positions and ``F`` (F, 3) triangles,
  **1-based** (MATLAB);
* a detector's points as a ``.mat`` file with ``IP_vertex_indices``, 1-based vertex ids;
* the ground truth as ``GT_MODEL``, a cell array over (sigma, n) of 1-based vertex ids
  (not read here: ``evaluate.interest_points.ground_truth_points`` rebuilds it from the
  subjects' points, and the cell's axes could not be checked).

How the per-subject point sets are laid out could not be checked either, so
``read_dutagaci`` reads a layout it states: one folder per model, one file per subject,
each file a ``.mat`` vertex-id array (1-based) or a text file of vertex ids (0-based, as
``schelling.read_pid``). ``read_point_ids`` takes any other layout one file at a time.
Models may also be meshes any format ``mesh.load_shape`` reads (``.off``, ``.ply``, ...).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.datasets.schelling import check_vertex_ids, read_pid
from shapemetric.errors import InvalidInputError
from shapemetric.mesh.io import load_shape
from shapemetric.mesh.validate import Shape, validate_shape

#: the variable the benchmark's detector outputs use
POINTS_KEY = "IP_vertex_indices"
_MODEL_SUFFIXES = (".mat", ".off", ".ply", ".obj", ".stl")
_POINT_SUFFIXES = (".mat", ".txt", ".pid")


@dataclass(frozen=True)
class DutagaciModel:
    """One model of the interest-point benchmark with its subjects' points.

    Attributes
    ----------
    name : str
        The model file's stem.
    vertices : (V, 3) float64
        File units and order.
    faces : (F, 3) int64
        0-based non-degenerate triangles (``mesh.validate_shape``).
    subject_points : tuple of (k,) int64
        0-based vertex ids marked by each subject (sorted by file name).
    subjects : tuple of str
        The subjects' file stems.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    subject_points: tuple[np.ndarray, ...]
    subjects: tuple[str, ...]


def _loadmat(path: Path) -> dict:
    from scipy.io import loadmat

    if not path.is_file():
        raise InvalidInputError(f"{path}: no such file")
    try:
        data = loadmat(path)
    except NotImplementedError:
        raise InvalidInputError(
            f"{path}: a MATLAB v7.3 (HDF5) file; save it with -v7 to read it here"
        ) from None
    except Exception as exc:
        raise InvalidInputError(f"{path}: not a readable .mat file ({exc})") from None
    return {k: v for k, v in data.items() if not k.startswith("__")}


def _integral(array: np.ndarray, path: Path, what: str) -> np.ndarray:
    a = np.asarray(array)
    if a.dtype == object or not (np.issubdtype(a.dtype, np.number)):
        raise InvalidInputError(f"{path}: {what} should be numeric, dtype is {a.dtype}")
    if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
        raise InvalidInputError(f"{path}: {what} should be integers")
    return a.astype(np.int64)


def read_model(path: str | os.PathLike) -> Shape:
    """Read a benchmark model: a ``.mat`` with ``V`` and 1-based ``F``, or any mesh file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    mesh.Shape
        Validated, faces 0-based, vertices in file order and units.

    Raises
    ------
    InvalidInputError
        Missing or unreadable file, missing ``V`` or ``F``, a face index outside 1..V,
        or an invalid mesh (the message names the file).
    """
    path = Path(path)
    if path.suffix.lower() != ".mat":
        shape = load_shape(path)
        if shape.is_point_cloud:
            raise InvalidInputError(f"{path}: the model has no faces")
        return shape
    data = _loadmat(path)
    missing = [k for k in ("V", "F") if k not in data]
    if missing:
        raise InvalidInputError(
            f"{path}: missing variable(s) {', '.join(missing)} (has {', '.join(data) or 'none'})"
        )
    faces = _integral(data["F"], path, "F")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise InvalidInputError(f"{path}: F should have shape (F, 3), shape is {faces.shape}")
    n = len(np.atleast_2d(data["V"]))
    if faces.size and (faces.min() < 1 or faces.max() > n):
        raise InvalidInputError(
            f"{path}: F should hold 1-based indices in [1, {n}], "
            f"found range [{faces.min()}, {faces.max()}]"
        )
    try:
        return validate_shape(np.asarray(data["V"], dtype=np.float64), faces - 1)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: {exc}") from None


def read_point_ids(
    path: str | os.PathLike,
    n_vertices: int,
    index_base: int | None = None,
    key: str | None = None,
) -> np.ndarray:
    """Read one set of vertex ids: a ``.mat`` variable, or a text file of integers.

    Parameters
    ----------
    path : str or path-like
        ``.mat``: the variable ``key``, else ``IP_vertex_indices``, else the file's only
        variable. Any other suffix: whitespace-separated integers.
    n_vertices : int
        The model's vertex count, for the range check.
    index_base : 0, 1 or None
        The id of the first vertex in the file; None means 1 for ``.mat`` (MATLAB, as the
        benchmark's files are) and 0 for text.
    key : str, optional
        The ``.mat`` variable to read.

    Returns
    -------
    (k,) int64
        0-based vertex ids in file order.

    Raises
    ------
    InvalidInputError
        Missing file or variable, non-integer ids, or an id out of range (names the file).
    """
    path = Path(path)
    is_mat = path.suffix.lower() == ".mat"
    base = (1 if is_mat else 0) if index_base is None else index_base
    if base not in (0, 1):
        raise InvalidInputError(f"index_base should be 0 or 1, got {index_base}")
    if not is_mat:
        return read_pid(path, n_vertices, index_base=base)
    data = _loadmat(path)
    if key is None:
        key = POINTS_KEY if POINTS_KEY in data else (next(iter(data)) if len(data) == 1 else None)
        if key is None:
            raise InvalidInputError(
                f"{path}: no {POINTS_KEY} and {len(data)} variables "
                f"({', '.join(data) or 'none'}); say which with key="
            )
    elif key not in data:
        raise InvalidInputError(f"{path}: no variable {key!r} (has {', '.join(data) or 'none'})")
    raw = np.asarray(data[key])
    if raw.size and min(raw.shape) > 1:
        raise InvalidInputError(f"{path}: {key} should be a vector of ids, shape is {raw.shape}")
    return check_vertex_ids(_integral(raw, path, key).ravel() - base, n_vertices, base, path)


def read_dutagaci(
    models: str | os.PathLike, subjects: str | os.PathLike | None = None
) -> list[DutagaciModel]:
    """Read the benchmark's models and, optionally, every subject's points on each.

    Parameters
    ----------
    models : str or path-like
        A folder of models, ``<name>.mat`` (``V``, 1-based ``F``; the distribution's
        ``MODEL_DATASET``) or mesh files (``.off``, ``.ply``, ``.obj``, ``.stl``).
    subjects : str or path-like, optional
        A folder with one sub-folder per model name, holding one file per subject:
        ``<subject>.mat`` (1-based ids, read by ``read_point_ids``) or ``<subject>.txt`` /
        ``.pid`` (0-based ids). A model without a sub-folder gets no subjects.

    Returns
    -------
    list of DutagaciModel, sorted by name.

    Raises
    ------
    InvalidInputError
        A missing folder, no model, two models with one name, a sub-folder with no model of
        its name, or an invalid model or point file (named).
    """
    model_dir = Path(models)
    if not model_dir.is_dir():
        raise InvalidInputError(f"{model_dir}: no such folder")
    paths: dict[str, Path] = {}
    for path in sorted(model_dir.iterdir()):
        if path.is_file() and path.suffix.lower() in _MODEL_SUFFIXES:
            if path.stem in paths:
                raise InvalidInputError(
                    f"{path}: a second model named {path.stem!r} (also {paths[path.stem]})"
                )
            paths[path.stem] = path
    if not paths:
        raise InvalidInputError(f"{model_dir}: no model files ({', '.join(_MODEL_SUFFIXES)})")
    folders: dict[str, Path] = {}
    if subjects is not None:
        subject_dir = Path(subjects)
        if not subject_dir.is_dir():
            raise InvalidInputError(f"{subject_dir}: no such folder")
        for folder in sorted(p for p in subject_dir.iterdir() if p.is_dir()):
            if folder.name not in paths:
                raise InvalidInputError(f"{folder}: no model {folder.name!r} in {model_dir}")
            folders[folder.name] = folder
    result = []
    for name, path in sorted(paths.items()):
        shape = read_model(path)
        files = []
        if name in folders:
            files = sorted(
                (
                    p
                    for p in folders[name].iterdir()
                    if p.is_file() and p.suffix.lower() in _POINT_SUFFIXES
                ),
                key=lambda p: p.name,
            )
        points = tuple(read_point_ids(p, len(shape.vertices)) for p in files)
        result.append(
            DutagaciModel(name, shape.vertices, shape.faces, points, tuple(p.stem for p in files))
        )
    return result
