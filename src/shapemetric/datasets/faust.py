"""Reader of FAUST as distributed with BCICP (Ren et al. 2018, ``Dataset/FAUST``).

The 100 registered FAUST training shapes (Bogo et al. 2014; 10 people x 10 poses), each
re-meshed independently to about 5,000 vertices, so no two share a connectivity. Layout, as
found in the shared copy::

    FAUST/
      test_pairs.txt                  # one pair a line: two shape names, tab-separated
      vtx_5k/<name>.off               # e.g. tr_reg_000.off, 4,999 to 5,001 vertices
      vtx_5k/corres/<name>.vts        # 5,000 lines: 1-based vertex of each shared point
      vtx_5k/corres/<name>.sym.vts    # the same for the points' left-right mirror images
      vtx_5k/corres/sampleID.vts      # which vertices of the original 6,890 (not needed)

Point i of every ``.vts`` is the same point of the FAUST template, so the ground truth between
two shapes is ``vts_source[i] <-> vts_target[i]`` for the 5,000 points i (several points may
fall on one vertex: about 3,500 distinct vertices each). ``.sym.vts`` gives the vertex of
point i's mirror image, the ground truth of the left-right flipped map.

Pairs: ``read_pairs`` keeps the file's order, the **first name the source and the second the
target**; the maps here and in ``matching`` give, for each target vertex, its source vertex.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from shapemetric.datasets.schelling import check_vertex_ids
from shapemetric.errors import InvalidInputError
from shapemetric.mesh.io import load_shape

#: the shapes' folder inside the data set
MESH_FOLDER = "vtx_5k"
#: the ground truth's folder inside ``MESH_FOLDER``
CORRESPONDENCE_FOLDER = "corres"
PAIRS_FILE = "test_pairs.txt"
_NOT_A_SHAPE = "sampleID"


@dataclass(frozen=True)
class FaustShape:
    """One shape with its ground-truth points.

    Attributes
    ----------
    name : str
        The file stem, e.g. ``tr_reg_000``.
    vertices : (V, 3) float64
        File units (metres) and order.
    faces : (F, 3) int64
        0-based triangles (``mesh.validate_shape``).
    points : (P,) int64
        0-based vertex of each shared ground-truth point (P = 5,000).
    symmetric_points : (P,) int64 or None
        0-based vertex of each point's mirror image; None without a ``.sym.vts``.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    points: np.ndarray
    symmetric_points: np.ndarray | None


def _mesh_folder(directory: str | os.PathLike) -> Path:
    directory = Path(directory)
    if not directory.is_dir():
        raise InvalidInputError(f"{directory}: no such folder")
    if (directory / MESH_FOLDER).is_dir():
        return directory / MESH_FOLDER
    if (directory / CORRESPONDENCE_FOLDER).is_dir():
        return directory
    raise InvalidInputError(
        f"{directory}: not a FAUST folder (no {MESH_FOLDER}/ or {CORRESPONDENCE_FOLDER}/ in it)"
    )


def faust_shapes(directory: str | os.PathLike) -> list[str]:
    """Sorted names of the shapes that have both an ``.off`` mesh and a ``.vts`` file.

    ``directory`` is the data set's folder (holding ``vtx_5k/``) or ``vtx_5k/`` itself.
    """
    folder = _mesh_folder(directory)
    corres = folder / CORRESPONDENCE_FOLDER
    names = sorted(
        p.stem
        for p in folder.glob("*.off")
        if p.stem != _NOT_A_SHAPE and (corres / f"{p.stem}.vts").is_file()
    )
    if not names:
        raise InvalidInputError(f"{folder}: no .off mesh with a {CORRESPONDENCE_FOLDER}/*.vts")
    return names


def read_vts(path: str | os.PathLike, n_vertices: int) -> np.ndarray:
    """0-based vertex ids from a ``.vts`` file (one 1-based id a line); (P,) int64."""
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such file")
    tokens = path.read_text(errors="replace").split()
    if not tokens:
        raise InvalidInputError(f"{path}: the file holds no vertex ids")
    try:
        ids = np.array([int(t) for t in tokens], dtype=np.int64)
    except ValueError:
        bad = next(t for t in tokens if not t.lstrip("+-").isdigit())
        raise InvalidInputError(f"{path}: {bad[:40]!r} is not an integer vertex id") from None
    return check_vertex_ids(ids - 1, n_vertices, 1, path)


def read_faust_shape(directory: str | os.PathLike, name: str) -> FaustShape:
    """Load one shape's mesh and ground-truth points (``name`` as from ``faust_shapes``)."""
    folder = _mesh_folder(directory)
    mesh_path = folder / f"{name}.off"
    if not mesh_path.is_file():
        raise InvalidInputError(f"{mesh_path}: no such shape")
    shape = load_shape(mesh_path)
    if shape.is_point_cloud:
        raise InvalidInputError(f"{mesh_path}: the shape has no faces")
    n = len(shape.vertices)
    corres = folder / CORRESPONDENCE_FOLDER
    points = read_vts(corres / f"{name}.vts", n)
    symmetric_path = corres / f"{name}.sym.vts"
    symmetric = read_vts(symmetric_path, n) if symmetric_path.is_file() else None
    if symmetric is not None and len(symmetric) != len(points):
        raise InvalidInputError(
            f"{symmetric_path}: {len(symmetric)} ids, but {name}.vts has {len(points)}"
        )
    return FaustShape(name, shape.vertices, shape.faces, points, symmetric)


def read_pairs(path: str | os.PathLike) -> list[tuple[str, str]]:
    """(source, target) names, one pair per non-empty line of a pairs file, in file order.

    ``path`` is the file or the data set's folder (then its ``test_pairs.txt``).
    """
    path = Path(path)
    if path.is_dir():
        path = path / PAIRS_FILE
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such pairs file")
    pairs = []
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) != 2:
            raise InvalidInputError(
                f"{path}:{number}: expected two shape names, found {len(fields)} field(s)"
            )
        pairs.append((fields[0], fields[1]))
    if not pairs:
        raise InvalidInputError(f"{path}: the file lists no pairs")
    return pairs


def _check_same_points(source: FaustShape, target: FaustShape) -> None:
    if len(source.points) != len(target.points):
        raise InvalidInputError(
            f"{source.name} has {len(source.points)} ground-truth points but {target.name} "
            f"has {len(target.points)}"
        )


def ground_truth_points(
    source: FaustShape, target: FaustShape, symmetric: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(target vertices, source vertices), each (P,): point i lies at both.

    With ``symmetric`` the source side holds point i's mirror image (the flipped map's truth).
    """
    _check_same_points(source, target)
    if not symmetric:
        return target.points, source.points
    if source.symmetric_points is None:
        raise InvalidInputError(f"{source.name} has no .sym.vts")
    return target.points, source.symmetric_points


def ground_truth_map(
    source: FaustShape, target: FaustShape, fill: bool = False, symmetric: bool = False
) -> np.ndarray:
    """(n_target,) source vertex of each target vertex, through the shared points.

    A target vertex that several points fall on takes the first point's source vertex. A
    target vertex no point falls on gets -1, or with ``fill`` the source vertex of the nearest
    (Euclidean, on the target) vertex that has one.
    """
    target_ids, source_ids = ground_truth_points(source, target, symmetric)
    mapping = np.full(len(target.vertices), -1, dtype=np.int64)
    hit, first = np.unique(target_ids, return_index=True)
    mapping[hit] = source_ids[first]
    if fill:
        known = np.flatnonzero(mapping >= 0)
        missing = np.flatnonzero(mapping < 0)
        if missing.size:
            nearest = cKDTree(target.vertices[known]).query(target.vertices[missing])[1]
            mapping[missing] = mapping[known[nearest]]
    return mapping
