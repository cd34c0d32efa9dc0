"""Our matcher against pyFM on strongly non-isometric shapes that are not people: warps.

Run from the repository root (part of ``make matching-peers``; needs the ``bench`` extra)::

    python benchmarks/matching_warps.py [--data ../shared/data/meshes/cgal] [--seeds 11,12]
        [--page-only]

The bodies page measures non-isometry on people alone, where the bundled descriptor network
was trained. Here each pair is one closed CGAL shape of an animal or a figure (``SHAPES``)
warped twice, on purpose far from an isometry and somewhat as two species of one body plan
differ: parts pushed by smooth bumps (sd ``AMPLITUDE`` of the shape's size), so that they
come out thicker, thinner, longer or shorter, and the whole stretched by ``SCALE_RANGE``
along each axis.

* **Warps.** The shape is subdivided to at least ``DENSE`` vertices (the topology both sides
  share), then moved by a smooth displacement (``CENTRES`` Gaussian bumps of width
  ``WIDTH`` and random amplitudes of sd ``AMPLITUDE``, lengths in units of the shape's
  largest extent) made symmetric through the shape's plane of symmetry (of the three planes
  through the centroid normal to an axis, the one its reflection fits best), and scaled per
  axis by factors drawn log-uniformly from ``SCALE_RANGE``. Seeded by ``--seeds``, one pair
  a seed and shape; generated once into ``benchmarks/out/matching-warps/``.
* **Re-meshing.** Each warped copy is decimated on its own to ``VERTICES`` vertices
  (``_bench.remeshing.decimate``), so the two sides share no triangulation.
* **Ground truth** (``datasets.remeshed``): each re-meshed vertex is located on its own warped
  copy; a target vertex's truth is the source vertex nearest the same material point, judged
  on the source's warped copy. The mirror-image truth goes through the nearest vertex of the
  shape's reflection (the shapes are symmetric up to their modelling, so it is approximate);
  a map closer to it counts as flipped.

Both methods as on the bodies page (``_bench.peers``: ours, ``match_meshes`` with its
defaults; pyFM, its README recipe), one pair after the other, timed from the arrays to the
map, scored by the same code (geodesic error over sqrt(source area), every target vertex).
Nothing was tuned on these pairs; the warp's constants were set once by looking at the
shapes, and the seeds differ from those of the explorations recorded in the decision pages.
"""

from __future__ import annotations

import importlib.metadata
import platform
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from _bench import machine, pages, peers
from _bench.remeshing import Mesh, decimate
from shapemetric.datasets.remeshed import corresponding_vertices, locate
from shapemetric.evaluate.matching import (
    GeodesicDistances,
    MatchingCase,
    evaluate_case,
    surface_area,
)

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["matching-warps"]
DATA = REPO / ".." / "shared" / "data" / "meshes" / "cgal"
METHODS = {"ours": peers.ours, "pyFM": peers.pyfm}
#: the closed, genus-0 CGAL shapes of animals and figures (four legs, two, a tail or none)
SHAPES = ("bull", "camel", "bear", "dino", "triceratops", "man", "armadillo", "homer")
SEEDS = (11, 12)
#: vertices of each re-meshed side, as FAUST_r's
VERTICES = 5000
#: vertices of the shared topology at least (subdivided to it)
DENSE = 15000
#: Gaussian bumps of the displacement, their width and amplitude (units of the largest extent)
CENTRES = 6
WIDTH = 0.35
AMPLITUDE = 0.12
#: per-axis scale factors, drawn log-uniformly
SCALE_RANGE = (0.75, 1.35)
#: part of the cache files' names (bumped when what they hold changes)
CACHE_TAG = "warps1"


def dense_copy(path: Path) -> Mesh:
    """The shape, subdivided (each triangle in four) until it has ``DENSE`` vertices."""
    import trimesh

    mesh = trimesh.load(path, process=False)
    vertices, faces = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
    while len(vertices) < DENSE:
        vertices, faces = trimesh.remesh.subdivide(vertices, faces)
    return Mesh(vertices, faces)


def symmetry_plane(vertices: np.ndarray) -> tuple[int, np.ndarray, float]:
    """(axis, centroid, residual): of the planes through the centroid normal to an axis, the
    one whose reflection lands nearest the shape's vertices (mean distance over the largest
    extent: 0 for an exactly symmetric shape)."""
    centre = vertices.mean(axis=0)
    tree = cKDTree(vertices)
    fits = []
    for axis in range(3):
        reflected = _reflect(vertices, axis, centre)
        fits.append(tree.query(reflected)[0].mean() / np.ptp(vertices, axis=0).max())
    axis = int(np.argmin(fits))
    return axis, centre, float(fits[axis])


def _reflect(points: np.ndarray, axis: int, centre: np.ndarray) -> np.ndarray:
    out = points.copy()
    out[:, axis] = 2.0 * centre[axis] - out[:, axis]
    return out


def warp(vertices: np.ndarray, axis: int, centre: np.ndarray, rng) -> np.ndarray:
    """A smooth displacement, symmetric through the plane, then a per-axis scaling (notes)."""
    size = float(np.ptp(vertices, axis=0).max())
    bumps = vertices[rng.choice(len(vertices), CENTRES, replace=False)]
    amplitudes = rng.normal(0.0, AMPLITUDE * size, (CENTRES, 3))
    width = WIDTH * size

    def displacement(points: np.ndarray) -> np.ndarray:
        squared = ((points[:, None, :] - bumps[None]) ** 2).sum(axis=-1)
        return np.exp(-squared / (2.0 * width**2)) @ amplitudes

    flip = np.ones(3)
    flip[axis] = -1.0
    mirrored = displacement(_reflect(vertices, axis, centre))
    symmetric = 0.5 * (displacement(vertices) + flip * mirrored)
    scale = np.exp(rng.uniform(*np.log(SCALE_RANGE), 3))
    return centre + (vertices + symmetric - centre) * scale


def build_pair(out: Path, data: Path, name: str, seed: int) -> dict:
    """One pair's two re-meshed sides, its truth and mirror truth (cached in ``out``)."""
    path = out / f"{name}-seed{seed}-v{VERTICES}-{CACHE_TAG}.npz"
    if path.is_file():
        with np.load(path) as stored:
            return {key: stored[key] for key in stored.files}
    dense = dense_copy(data / f"{name}.off")
    axis, centre, residual = symmetry_plane(dense.vertices)
    rng = np.random.default_rng(seed)
    source_copy, target_copy = (warp(dense.vertices, axis, centre, rng) for _ in range(2))
    source = decimate(source_copy, dense.faces, VERTICES)
    target = decimate(target_copy, dense.faces, VERTICES)
    on_source = locate(source.vertices, source_copy, dense.faces)
    on_target = locate(target.vertices, target_copy, dense.faces)
    mirror = cKDTree(dense.vertices).query(_reflect(dense.vertices, axis, centre))[1]
    arrays = {
        "source_vertices": source.vertices,
        "source_faces": source.faces,
        "target_vertices": target.vertices,
        "target_faces": target.faces,
        "truth": corresponding_vertices(on_target, on_source, dense.faces, source_copy),
        "mirror": corresponding_vertices(on_target, on_source, dense.faces, source_copy, mirror),
        "symmetry_residual": np.float64(residual),
        "area_ratio": np.float64(
            surface_area(target_copy, dense.faces) / surface_area(source_copy, dense.faces)
        ),
    }
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)
    return arrays


def run_pair(pair: dict, name: str, seed: int) -> dict:
    """Both methods on one pair: {method: scores (``evaluate_case``) with trust and notes}."""
    source = Mesh(pair["source_vertices"], pair["source_faces"])
    target = Mesh(pair["target_vertices"], pair["target_faces"])
    distances = GeodesicDistances(source.vertices, source.faces, "heat")
    area = surface_area(source.vertices, source.faces)
    points = np.arange(len(target.vertices))
    rows = {}
    for method, match in METHODS.items():
        start = time.perf_counter()
        predicted, extra = match(source, target)
        seconds = time.perf_counter() - start
        case = MatchingCase(
            f"{name}-{seed}a", f"{name}-{seed}b", predicted, points, pair["truth"],
            pair["mirror"], seconds,
        )  # fmt: skip
        result = evaluate_case(case, distances, area)
        result.update({k: v for k, v in extra.items() if k == "orientation"})
        rows[method] = {
            **result,
            **peers.trust_of(source, target, predicted),
            "shape": name,
            "seed": seed,
            "area_ratio": float(pair["area_ratio"]),
        }
    return rows


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/matching-warps.md.j2``)."""
    pairs = list(zip(report["pairs"]["ours"], report["pairs"]["pyFM"], strict=True))
    return pages.render_template(
        "matching-warps",
        report=report,
        methods=list(METHODS),
        pairs=pairs,
        better=sum(a["mean_error"] < b["mean_error"] for a, b in pairs),
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--data", type=Path, default=DATA, help="the CGAL meshes' folder")
    parser.add_argument(
        "--seeds", default=",".join(map(str, SEEDS)), help="comma-separated (default 11,12)"
    )
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    seeds = [int(s) for s in args.seeds.split(",") if s]
    record = pages.provenance(PAGE, argv)
    load_start = machine.load_average()
    started = time.perf_counter()
    out = PAGE.out_for(args.results)
    results = {method: [] for method in METHODS}
    residuals = {}
    for name in SHAPES:
        for seed in seeds:
            pair = build_pair(out, args.data, name, seed)
            residuals[name] = float(pair["symmetry_residual"])
            for method, row in run_pair(pair, name, seed).items():
                results[method].append(row)
            print(
                f"{name} seed {seed}: "
                + ", ".join(f"{m} {results[m][-1]['mean_error']:.4f}" for m in METHODS),
                flush=True,
            )
    report = {
        "provenance": record,
        "dataset": "CGAL meshes (Debian cgal data), each warped twice and re-meshed",
        "platform": f"{platform.platform()}; Python {platform.python_version()}, numpy "
        f"{np.__version__}",
        "pyfm_version": importlib.metadata.version("pyfmaps"),
        "shapes": list(SHAPES),
        "seeds": seeds,
        "vertices": VERTICES,
        "warp": {
            "dense": DENSE,
            "centres": CENTRES,
            "width": WIDTH,
            "amplitude": AMPLITUDE,
            "scale_range": list(SCALE_RANGE),
        },
        "symmetry_residual": residuals,
        "summary": {method: peers.summary(rows) for method, rows in results.items()},
        "pairs": results,
        "minutes": (time.perf_counter() - started) / 60,
        "load_start": load_start,
        "load_end": machine.load_average(),
    }
    pages.write(PAGE, report, markdown(report), args.results)
    for method in METHODS:
        print(peers.summary_line(method, report["summary"][method]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
