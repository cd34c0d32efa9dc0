"""How much a saliency map changes when the mesh is corrupted (thesis §3.4.4, Fig. 3.8).

Each corruption returns a new mesh (rotation is undone before the comparison) and the map of
the corrupted mesh is compared with the original map by linear correlation (LCC), vertex by
vertex. Where the corruption keeps the vertices (noise, holes, rotation) vertex i is compared
with vertex i, leaving out the vertices a hole left without faces. Where it changes them
(simplification, re-tessellation) the map is carried back from the nearest corrupted vertex,
and original vertices farther than ``CARRY_DISTANCE`` (normalised units) from the corrupted
surface are left out. A corruption that does not apply (simplifying a mesh that already has
fewer vertices than asked) is reported as None, shown as n/a.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from shapemetric.files import atomic_path
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.sampling import surface_lattice
from shapemetric.mesh.validate import Shape, validate_shape
from shapemetric.progress import progress_bar
from shapemetric.saliency.methods import saliency_map

#: vertices of the original farther than this from the corrupted mesh are not compared
CARRY_DISTANCE = 0.02

#: noise amplitudes along the vertex normals, normalised units (radius 1)
NOISE_LEVELS = (0.005, 0.01, 0.02)

#: patches removed for the holes corruption, and their radius in normalised units
HOLES, HOLE_RADIUS = 5, 0.06


def _normalised(shape: Shape) -> tuple[np.ndarray, float]:
    frame = normalising_frame(shape)
    return frame.apply(shape.vertices), frame.scale


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    import trimesh

    return np.asarray(trimesh.Trimesh(vertices, faces, process=False).vertex_normals)


def noise(level: float) -> Callable:
    """Displace each vertex along its normal by level x N(0, 1), in normalised units."""

    def corrupt(shape: Shape, rng: np.random.Generator):
        _, scale = _normalised(shape)
        normals = _vertex_normals(shape.vertices, shape.faces)
        amount = rng.normal(scale=level / scale, size=(len(shape.vertices), 1))
        return shape.vertices + amount * normals, shape.faces, None, True

    return corrupt


def simplify(target_vertices: int | None = None, keep: float | None = None) -> Callable:
    """Quadric simplification (fast-simplification) to a vertex count or a kept fraction."""

    def corrupt(shape: Shape, rng: np.random.Generator):
        import fast_simplification

        n = len(shape.surface_vertices)
        goal = target_vertices if target_vertices is not None else int(keep * n)
        if goal >= n:
            return None
        reduction = float(np.clip(1.0 - goal / n, 0.0, 0.99))
        v, f = fast_simplification.simplify(shape.vertices, shape.faces, reduction)
        return v, f, None, False

    return corrupt


def holes(shape: Shape, rng: np.random.Generator):
    """Remove the faces within HOLE_RADIUS of HOLES random surface points."""
    points, _ = _normalised(shape)
    surface = np.flatnonzero(~shape.unreferenced)
    centres = points[rng.choice(surface, size=min(HOLES, len(surface)), replace=False)]
    face_centres = points[shape.faces].mean(axis=1)
    distance, _ = cKDTree(centres).query(face_centres)
    kept = shape.faces[distance > HOLE_RADIUS]
    return (shape.vertices, kept if len(kept) else shape.faces[:1], None, True)


def rotation(shape: Shape, rng: np.random.Generator):
    """A random rotation about the centroid (undone before comparing)."""
    matrix = Rotation.random(random_state=rng).as_matrix()
    center = shape.vertices.mean(axis=0)
    return (shape.vertices - center) @ matrix.T + center, shape.faces, (matrix, center), True


def retessellation(shape: Shape, rng: np.random.Generator):
    """Midpoint subdivision, then quadric simplification back to the original face count."""
    import fast_simplification
    import trimesh

    fine = trimesh.Trimesh(shape.vertices, shape.faces, process=False).subdivide()
    v, f = fast_simplification.simplify(
        np.asarray(fine.vertices), np.asarray(fine.faces), target_count=len(shape.faces)
    )
    return v, f, None, False


def corruptions() -> dict[str, tuple[str, Callable]]:
    """name -> (description, corrupt(shape, rng)).

    ``corrupt`` returns (vertices, faces, rotation to undo or None, same vertices?), or None
    when it does not apply to the shape.
    """
    table = {
        f"noise {level:g}": (
            f"vertex noise along normals, std {level:g} of the radius",
            noise(level),
        )
        for level in NOISE_LEVELS
    }
    table["simplified 5k"] = ("quadric simplification to 5,000 vertices", simplify(5000))
    table["simplified 25%"] = (
        "quadric simplification to 25 % of the vertices",
        simplify(keep=0.25),
    )
    table["holes"] = (f"{HOLES} patches of radius {HOLE_RADIUS:g} removed", holes)
    table["rotation"] = ("random rotation", rotation)
    table["retessellation"] = (
        "midpoint subdivision, simplified back to the face count",
        retessellation,
    )
    return table


def carried_lcc(
    original: Shape, values: np.ndarray, corrupted: Shape, moved, same_vertices: bool, other
) -> float | None:
    """LCC between ``values`` on the original and ``other`` on the corrupted mesh.

    None when fewer than two vertices can be compared or either map is constant there.
    """
    other = np.asarray(other, dtype=np.float64)
    if same_vertices:
        close = ~original.unreferenced & ~corrupted.unreferenced
        carried = other
    else:
        vertices = corrupted.vertices
        if moved is not None:
            matrix, center = moved
            vertices = (vertices - center) @ matrix + center
        scale = normalising_frame(original).scale
        lattice, _ = surface_lattice(vertices, corrupted.faces, 0.25 * CARRY_DISTANCE / scale)
        to_surface, _ = cKDTree(lattice).query(original.vertices)
        _, nearest = cKDTree(vertices).query(original.vertices)
        close = ~original.unreferenced & (to_surface * scale < CARRY_DISTANCE)
        carried = other[nearest]
    a, b = values[close], carried[close]
    if a.size < 2 or a.std() == 0 or b.std() == 0:
        return None
    return float(np.corrcoef(a, b)[0, 1])


def evaluate_robustness(
    shapes: dict[str, Shape],
    methods: list[str],
    seed: int = 0,
    progress: bool = False,
    model=None,
) -> dict:
    """LCC of each method's map under each corruption, per mesh and averaged (``model``: the
    trained model that method ``learned`` needs).

    Returns a JSON-ready dict: ``{"corruptions": {name: description}, "meshes": {mesh:
    {method: {corruption: lcc}}}, "mean": {method: {corruption: lcc}}}``.
    """
    table = corruptions()
    per_mesh: dict = {}
    total = len(shapes) * len(table)
    with progress_bar(total, "robustness", progress, unit="corruption") as bar:
        for mesh_index, (name, shape) in enumerate(shapes.items()):
            rng = np.random.default_rng([seed, mesh_index])
            corrupted = {}
            for corruption, (_, corrupt) in table.items():
                made = corrupt(shape, rng)
                if made is not None:
                    vertices, faces, moved, same = made
                    corrupted[corruption] = (validate_shape(vertices, faces), moved, same)
            per_mesh[name] = {}
            for method in methods:
                reference = saliency_map(shape, method, model=model).values
                row = dict.fromkeys(table)
                for corruption, (other, moved, same) in corrupted.items():
                    other_map = saliency_map(other, method, model=model).values
                    row[corruption] = carried_lcc(shape, reference, other, moved, same, other_map)
                per_mesh[name][method] = row
            bar.update(len(table))
    mean = {
        method: {corruption: _mean(per_mesh, method, corruption) for corruption in table}
        for method in methods
    }
    return {
        "corruptions": {name: description for name, (description, _) in table.items()},
        "meshes": per_mesh,
        "mean": mean,
    }


def _mean(per_mesh: dict, method: str, corruption: str) -> float | None:
    """Mean LCC over the meshes where the corruption applied (None if it applied nowhere)."""
    scores = [per_mesh[m][method][corruption] for m in per_mesh]
    scores = [s for s in scores if s is not None]
    return float(np.mean(scores)) if scores else None


def robustness_markdown(results: dict) -> str:
    """A markdown table: methods x corruptions, mean LCC over the meshes (n/a: not applied)."""
    names = list(results["corruptions"])
    lines = [
        "| method | " + " | ".join(names) + " |",
        "|---|" + "---:|" * len(names),
    ]
    means = results["mean"]
    for method, row in means.items():
        cells = []
        for c in names:
            scores = [means[m][c] for m in means if means[m][c] is not None]
            if row[c] is None:
                cells.append("n/a")
            elif row[c] == max(scores):
                cells.append(f"**{row[c]:.3f}**")
            else:
                cells.append(f"{row[c]:.3f}")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    legend = [f"- *{name}*: {text}" for name, text in results["corruptions"].items()]
    meshes = ", ".join(results["meshes"])
    return (
        f"LCC between the map of the original and of the corrupted mesh (mean over {meshes}; "
        "best per column in bold).\n\n" + "\n".join(lines) + "\n\n" + "\n".join(legend) + "\n"
    )


def write_robustness(results: dict, out: Path) -> None:
    """OUT/robustness.json and OUT/robustness.md, each written atomically."""
    with atomic_path(out / "robustness.json") as temporary:
        temporary.write_text(json.dumps(results, indent=1, allow_nan=False) + "\n")
    with atomic_path(out / "robustness.md") as temporary:
        temporary.write_text("# Robustness of saliency maps\n\n" + robustness_markdown(results))
