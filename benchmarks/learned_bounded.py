"""Bounded learned inference: time and peak memory of learned saliency beside chapter 3's.

Run from the repository root (``make learned-bounded`` runs it)::

    python benchmarks/learned_bounded.py [--model DIR] [--repeats 1] [--page-only]

For each mesh of ``MESHES`` (the 26k armadillo, the 100k Stanford dragon, and that dragon
subdivided once, 400k vertices: the shared data holds no 437k scan), chapter 3's saliency
(``saliency --method ours``, the library's defaults) and the learned metric's (the bundled
model's recorded inference settings, or ``--model``'s) each run in a fresh process, one after
the other, so that both see the same machine load: a warm-up on the bundled bunny, then the
median of ``--repeats`` runs on the mesh, with the learned stages (choosing the draws, raw
inputs, every draw's metric, eigenvector, carrying to the vertices) and the process's peak
resident memory (ru_maxrss). The targets: learned at most ``RATIO_TARGET`` times
chapter 3 and ``ARMADILLO_MIB`` on the armadillo; at most ``LARGE_SECONDS`` and
``LARGE_MIB`` on the largest mesh. Results go to ``docs/results/learned-bounded.json`` and
``.md`` (``_bench.pages``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _bench import pages

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["learned-bounded"]
MESHES_DIR = REPO / ".." / "shared" / "data" / "meshes"
BUNNY = REPO / "src" / "shapemetric" / "data" / "bunny.ply"
#: (label, path under the shared meshes, midpoint subdivisions)
MESHES = (
    ("armadillo", "cgal/armadillo.off", 0),
    ("dragon 100k", "stanford_dragon/dragon_res2.ply", 0),
    ("dragon 100k subdivided once", "stanford_dragon/dragon_res2.ply", 1),
)
METHODS = ("ours", "learned")
#: the targets
RATIO_TARGET = 10.0
ARMADILLO_MIB = 2048
LARGE_SECONDS = 60.0
LARGE_MIB = 4096


def _shape(path: Path, subdivisions: int):
    from shapemetric.mesh.io import load_shape
    from shapemetric.mesh.validate import validate_shape

    shape = load_shape(path)
    if subdivisions:
        import trimesh

        vertices, faces = shape.vertices, shape.faces
        for _ in range(subdivisions):
            vertices, faces = trimesh.remesh.subdivide(vertices, faces)
        shape = validate_shape(vertices, faces)
    return shape


def _worker(method: str, path: str, subdivisions: int, model: str, repeats: int) -> None:
    """In a fresh process: median seconds (and learned stages) and peak memory of one method."""
    from shapemetric import models
    from shapemetric.learned.store import load_model
    from shapemetric.mesh.io import load_shape
    from shapemetric.saliency.methods import saliency_map

    learned = load_model(model or models.bundled("learned-metric")) if method == "learned" else None

    def run(shape):
        if learned is None:
            return saliency_map(shape, "ours").seconds, {}
        started = time.perf_counter()
        result = learned.saliency(shape)
        return time.perf_counter() - started, result.timings | {"draws_built": len(result.ids)}

    run(load_shape(BUNNY))  # warm-up: first-use compilation
    shape = _shape(Path(path), subdivisions)
    runs = [run(shape) for _ in range(repeats)]
    seconds = statistics.median(r[0] for r in runs)
    stages = min(runs, key=lambda r: abs(r[0] - seconds))[1]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    row = {"seconds": seconds, "peak_mib": peak, "vertices": int(len(shape.vertices))}
    print(json.dumps(row | ({"stages": stages} if stages else {})))


def measure(model: Path | None, repeats: int) -> list[dict]:
    """One row per mesh: both methods, each in a fresh process, chapter 3 first."""
    rows = []
    for label, relative, subdivisions in MESHES:
        path = MESHES_DIR / relative
        if not path.is_file():
            print(f"skipped {label}: no {path}", file=sys.stderr)
            continue
        row = {"mesh": label, "path": relative, "subdivisions": subdivisions}
        row["load_before"] = os.getloadavg()[0]
        for method in METHODS:
            command = [sys.executable, __file__, "--worker", method, str(path)]
            command += [str(subdivisions), str(model or ""), str(repeats)]
            output = subprocess.run(command, check=True, capture_output=True, text=True).stdout
            row[method] = json.loads(output.strip().splitlines()[-1])
        row["load_after"] = os.getloadavg()[0]
        row["vertices"] = row["learned"]["vertices"]
        rows.append(row)
        print(f"{label}: {row}", file=sys.stderr)
    return rows


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/learned-bounded.md.j2``)."""
    return pages.render_template(
        "learned-bounded",
        report=report,
        ratio_target=RATIO_TARGET,
        armadillo_mib=ARMADILLO_MIB,
        large_seconds=LARGE_SECONDS,
        large_mib=LARGE_MIB,
    )


def main(argv=None) -> int:
    import torch

    parser = pages.parser(__doc__)
    parser.add_argument("--model", type=Path, help="a model folder (default: the bundled one)")
    parser.add_argument("--repeats", type=int, default=1, help="timed runs a method and mesh")
    parser.add_argument("--worker", nargs=5, help=argparse.SUPPRESS)
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    if args.worker:
        method, path, subdivisions, model, repeats = args.worker
        _worker(method, path, int(subdivisions), model, int(repeats))
        return 0
    from shapemetric import models
    from shapemetric.learned.store import load_model

    record = pages.provenance(PAGE, argv)
    learned = load_model(args.model or models.bundled("learned-metric"))
    report = {
        "provenance": record,
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "model": str(args.model) if args.model else "the bundled learned-metric",
        "settings": {
            "layout": learned.layout,
            "points": learned.draw_points,
            "sweeps": learned.inference_sweeps,
            "interpolation_width": learned.interpolation_width,
        },
        "repeats": args.repeats,
        "rows": measure(args.model, args.repeats),
    }
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
