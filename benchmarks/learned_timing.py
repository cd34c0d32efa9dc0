"""Time of the learned metric's inference (thesis chapter 4), with and without the in-place
pooled metric.

Run from the repository root (``make learned-bench`` runs it)::

    python benchmarks/learned_timing.py [--model DIR] [--mesh PATH] [--repeats 5] [--page-only]

Two measurements, each for both ways of building the pooled metric M_dot (the element-wise
max over scale steps of squared embedding distances): ``autograd``, one new (N, N) matrix a
step, as training builds it, and ``in place``, two (N, N) buffers, as inference builds it
(``learned.model.pooled_distances_in_place``):

1. one draw's M_dot from (16, N, h) embeddings, for N in ``POINTS`` (median of the repeats);
2. ``LearnedMetric.saliency`` of a whole shape, 2 sweeps of draws of 4,000 to 20,000
   points (``SALIENCY_RUNS``): raw inputs, every draw's metric and eigenvector,
   interpolation; each in a fresh process, with its peak resident memory.

The network is ``--model`` when given, else the reported model's architecture (SH + height,
normal, visibility, openness; hidden 128) with seeded random weights: time does not depend
on the weights beyond the eigensolver's iterations. Results go to
``docs/results/learned-timing.json`` and ``.md`` (``_bench.pages``; ``--page-only``
re-renders the page from the JSON).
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
PAGE = pages.PAGES["learned-timing"]
DEFAULT_MESH = REPO / ".." / "shared" / "data" / "meshes" / "cgal" / "armadillo.off"
BUNDLED = REPO / "src" / "shapemetric" / "data" / "bunny.ply"
POINTS = (2000, 4000, 8000)
STEPS = 16
#: (pooled-metric path, points a draw) of the whole-shape runs
SALIENCY_RUNS = (("autograd", 4000), ("in place", 4000), ("in place", 10000), ("in place", 20000))


def _network(model: Path | None):
    import torch

    from shapemetric.learned.features import FeatureSettings
    from shapemetric.learned.recipe import Recipe
    from shapemetric.learned.store import LearnedMetric, NetworkSettings, build_network, load_model

    if model is not None:
        return load_model(model), str(model)
    recipe = Recipe()  # the recommended recipe's inputs and width
    features = FeatureSettings(extra=recipe.extra)
    network = NetworkSettings(hidden=recipe.hidden, embedding=recipe.embedding)
    torch.manual_seed(0)
    net = build_network(features, network).eval()
    return LearnedMetric(features, network, net), "random weights, reported architecture"


def _median_seconds(run, repeats: int) -> float:
    run()  # warm-up: first-call allocations
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def _paths():
    from shapemetric.learned import model

    return {"autograd": model.pooled_distances, "in place": model.pooled_distances_in_place}


def time_pooled(repeats: int) -> list[dict]:
    """Median seconds of one draw's M_dot from random (16, N, hidden) embeddings, both paths
    (hidden: the recommended recipe's)."""
    import torch

    from shapemetric.learned.recipe import Recipe

    rows = []
    for n in POINTS:
        generator = torch.Generator().manual_seed(n)
        features = torch.randn(STEPS, n, Recipe().hidden, generator=generator)
        row = {"points": n}
        with torch.no_grad():
            for name, pooled in _paths().items():
                row[name] = _median_seconds(lambda p=pooled, f=features: p(f), repeats)
        rows.append(row)
        print(f"pooled metric, N = {n}: {row}", file=sys.stderr)
    return rows


def _worker(model: str, mesh: str, path: str, points: int, repeats: int) -> None:
    """In a fresh process: median seconds and peak memory of ``saliency`` with one path."""
    from shapemetric.learned import model as m
    from shapemetric.mesh.io import load_shape

    learned, _ = _network(Path(model) if model else None)
    m.pooled_distances_in_place = _paths()[path]
    learned.saliency(load_shape(BUNDLED), points=1000)  # warm-up: first-use compilation
    shape = load_shape(mesh)
    # the draws that cover every vertex, which this page measures (``store.LAYOUTS``)
    seconds = _median_seconds(
        lambda: learned.saliency(shape, points=points, layout="cover"), repeats - 1
    )
    draws = len(learned.draws(shape, points, learned.inference_sweeps, layout="cover"))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"seconds": seconds, "peak_mib": peak, "draws": draws}))


def time_saliency(model: Path | None, mesh: Path, repeats: int) -> list[dict]:
    """Whole-shape saliency for each (path, points per draw) of ``SALIENCY_RUNS``, each in a
    fresh process (its peak resident memory its own)."""
    from shapemetric.mesh.io import load_shape

    vertices = int(len(load_shape(mesh).vertices))
    rows = []
    for path, points in SALIENCY_RUNS:
        command = [sys.executable, __file__, "--worker", str(model or ""), str(mesh), path]
        output = subprocess.run(
            [*command, str(points), str(repeats)], check=True, capture_output=True, text=True
        ).stdout
        row = {"mesh": mesh.name, "vertices": vertices, "path": path, "points": points}
        rows.append({**row, **json.loads(output.strip().splitlines()[-1])})
        print(f"saliency: {rows[-1]}", file=sys.stderr)
    return rows


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/learned-timing.md.j2``)."""
    return pages.render_template(
        "learned-timing",
        report=report,
        steps=STEPS,
        hidden=report.get("hidden", 128),  # (reports before "hidden" timed 128)
    )


def main(argv=None) -> int:
    import torch

    parser = pages.parser(__doc__)
    parser.add_argument("--model", type=Path, help="a model folder (default: random weights)")
    parser.add_argument("--mesh", type=Path, help="shape for whole-shape saliency")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--saliency-repeats", type=int, default=3, help="whole-shape runs, the first a warm-up"
    )
    parser.add_argument("--worker", nargs=5, help=argparse.SUPPRESS)
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    if args.worker:
        model, mesh, path, points, repeats = args.worker
        _worker(model, mesh, path, int(points), int(repeats))
        return 0
    from shapemetric.learned.recipe import Recipe

    record = pages.provenance(PAGE, argv)
    mesh = args.mesh or (DEFAULT_MESH if DEFAULT_MESH.exists() else BUNDLED)
    _, network = _network(args.model)
    torch.set_num_threads(min(2, os.cpu_count() or 1))
    report = {
        "provenance": record,
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "network": network,
        "hidden": Recipe().hidden,
        "repeats": args.repeats,
        "pooled": time_pooled(args.repeats),
        "saliency_repeats": args.saliency_repeats,
        "saliency": time_saliency(args.model, mesh, args.saliency_repeats),
    }
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
