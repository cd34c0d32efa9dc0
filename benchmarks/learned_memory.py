"""The memory estimates of ``learned.budget`` against measured peaks.

Run from the repository root (``make learned-bounded`` runs it)::

    python benchmarks/learned_memory.py [--page-only]

Each case runs in a fresh process with one thread: the bundled learned metric and the mesh
are loaded, the process's resident memory is read, then the step runs and its peak resident
memory (ru_maxrss) is read. *Measured* is the peak minus what was held before the step;
*estimated* is ``budget.saliency_bytes`` (draws of the given points on the 26k armadillo) or
``budget.embedding_bytes`` (the learned embedding of every vertex, as ``match --model``
builds it). An estimate is meant as an upper bound, not far above the measurement; a ratio
below 1 is a case where ``--memory-limit`` would let through more than it says.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from _bench import pages

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["learned-memory"]
MESHES = REPO / ".." / "shared" / "data" / "meshes" / "cgal"
FAUST = REPO / ".." / "shared" / "data" / "correspondence" / "bcicp" / "Dataset" / "FAUST"
#: (step, mesh, draw points or 0 for every vertex)
CASES = (
    ("saliency", MESHES / "armadillo.off", 1000),
    ("saliency", MESHES / "armadillo.off", 4000),
    ("saliency", MESHES / "armadillo.off", 8000),
    ("saliency", MESHES / "armadillo.off", 12000),
    ("embedding", MESHES / "elephant.off", 0),
    ("embedding", FAUST / "vtx_5k" / "tr_reg_080.off", 0),
    ("embedding", MESHES / "bull.off", 0),
)
ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}


def _worker(step: str, path: str, points: int) -> None:
    """In a fresh process: the step's extra peak bytes, printed as JSON."""
    import resource

    import torch

    from shapemetric import models
    from shapemetric.learned import budget
    from shapemetric.learned.embedding import learned_embedding
    from shapemetric.learned.store import load_model
    from shapemetric.mesh.io import load_shape

    torch.set_num_threads(1)
    model = load_model(models.bundled("learned-metric"))
    shape = load_shape(path)

    def peak() -> int:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024

    before = max(budget.resident_bytes(), peak())
    if step == "saliency":
        result = model.saliency(shape, points=points)
        size = int(max(len(ids) for ids in result.ids))
        estimate = budget.saliency_bytes(size)
    else:
        learned_embedding(shape, model)
        size = len(shape.vertices)
        estimate = budget.embedding_bytes(size)
    print(json.dumps({"size": size, "measured": peak() - before, "estimated": estimate}))


def measure() -> list[dict]:
    rows = []
    for step, path, points in CASES:
        if not path.is_file():
            print(f"skipped {path.name}: not found", file=sys.stderr)
            continue
        command = [sys.executable, __file__, "--worker", step, str(path), str(points)]
        done = subprocess.run(
            command, check=True, capture_output=True, text=True, env={**os.environ, **ONE_THREAD}
        )
        row = {"step": step, "mesh": path.stem, **json.loads(done.stdout.strip().splitlines()[-1])}
        rows.append(row)
        print(row, file=sys.stderr)
    return rows


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/learned-memory.md.j2``)."""
    ratios = [row["estimated"] / row["measured"] for row in report["rows"]]
    return pages.render_template("learned-memory", report=report, ratios=ratios)


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    if args.worker:
        step, path, points = args.worker
        _worker(step, path, int(points))
        return 0
    record = pages.provenance(PAGE, argv)
    report = {"provenance": record, "rows": measure()}
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
