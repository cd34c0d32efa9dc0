"""Matching a large mesh: a held-out FAUST person subdivided to about 80,000 vertices.

Run from the repository root (``make matching-peers`` runs it)::

    python benchmarks/matching_large.py [--data DIR] [--pairs 2] [--page-only]

Pairs: the first ``--pairs`` of ``peers.held_out_pairs`` (two different held-out
people, 7-9). The source is subdivided twice by midpoints (``trimesh.remesh.subdivide``,
which keeps the original vertices first), so the ground-truth points keep their ids; the
target stays at 5,000 vertices. Each pair is matched by the command a user runs,
``shapemetric match SOURCE TARGET -o MAP --json``, spectral (the defaults: above 20,000
vertices a reduced basis) and with ``--model default`` (the bundled learned metric beside the
spectral embeddings: above 9,000 vertices its metric is built on 5,000 spread vertices), each
in a fresh process on one thread, and the same pair at 5,000 vertices for comparison. Errors
by the Princeton protocol on the original source (a predicted vertex of the subdivided mesh
is taken to the nearest original vertex), as ``matching_peers``. Peak memory: the process's
ru_maxrss.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from _bench import pages
from _bench.peers import DATA, held_out_pairs
from shapemetric.datasets.faust import ground_truth_points, read_faust_shape
from shapemetric.evaluate.matching import GeodesicDistances, surface_area

PAGE = pages.PAGES["matching-large"]
ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
#: runs the CLI in this process and prints its peak resident memory (bytes) last on stderr
RUN = (
    "import resource, sys\n"
    "from shapemetric.cli import main\n"
    "code = main(sys.argv[1:])\n"
    "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, file=sys.stderr)\n"
    "raise SystemExit(code)\n"
)
METHODS = {"spectral": [], "spectral + learned": ["--model", "default"]}


def _subdivided(path: Path, out: Path) -> Path:
    import trimesh

    from shapemetric.mesh import load_shape

    shape = load_shape(path)
    vertices, faces = trimesh.remesh.subdivide(shape.vertices, shape.faces)
    vertices, faces = trimesh.remesh.subdivide(vertices, faces)
    trimesh.Trimesh(vertices, faces, process=False).export(out)
    return out


def _match(source: Path, target: Path, options: list[str], folder: Path) -> dict:
    out = folder / "map.txt"
    command = [sys.executable, "-c", RUN, "match", str(source), str(target), "-o", str(out)]
    done = subprocess.run(
        [*command, "--json", *options],
        capture_output=True,
        text=True,
        env={**os.environ, **ONE_THREAD},
        check=True,
    )
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    summary["peak_bytes"] = int(done.stderr.strip().splitlines()[-1])
    summary["map"] = np.loadtxt(out, dtype=np.int64)
    return summary


def measure(data: Path, count: int) -> list[dict]:
    import trimesh
    from scipy.spatial import cKDTree

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for source_name, target_name in held_out_pairs(data, count):
            source = read_faust_shape(data, source_name)
            target = read_faust_shape(data, target_name)
            target_points, source_points = ground_truth_points(source, target)
            geodesics = GeodesicDistances(source.vertices, source.faces)
            scale = np.sqrt(surface_area(source.vertices, source.faces))
            files = {5000: data / "vtx_5k" / f"{source_name}.off"}
            files["large"] = _subdivided(files[5000], folder / f"{source_name}_x16.ply")
            large_vertices = np.asarray(trimesh.load(files["large"], process=False).vertices)
            to_original = cKDTree(source.vertices)
            for size, path in files.items():
                for method, options in METHODS.items():
                    found = _match(path, data / "vtx_5k" / f"{target_name}.off", options, folder)
                    predicted = found["map"][target_points]
                    if size == "large":
                        predicted = to_original.query(large_vertices[predicted])[1]
                    errors = geodesics.between(predicted, source_points) / scale
                    row = {
                        "source": source_name,
                        "target": target_name,
                        "source_vertices": found["n_source_vertices"],
                        "method": method,
                        "error": float(errors.mean()),
                        "within_005": float((errors < 0.05).mean()),
                        "orientation": found["orientation"],
                        "seconds": found["seconds"],
                        "peak_bytes": found["peak_bytes"],
                        "notes": found["notes"],
                    }
                    rows.append(row)
                    print(row, file=sys.stderr)
    return rows


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/matching-large.md.j2``)."""
    start, end = (load[0] for load in report["load"])
    return pages.render_template(
        "matching-large",
        report=report,
        load_start=start,
        load_end=end,
        notes=sorted({note for row in report["rows"] for note in row["notes"]}),
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--data", type=Path, default=DATA, help="the FAUST folder (BCICP)")
    parser.add_argument("--pairs", type=int, default=2, help="held-out pairs")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    record = pages.provenance(PAGE, argv)
    load = os.getloadavg()
    rows = measure(args.data, args.pairs)
    report = {
        "provenance": record,
        "pairs": args.pairs,
        "rows": rows,
        "load": [load, os.getloadavg()],
    }
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
