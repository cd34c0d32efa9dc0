"""Our matcher against pyFM (``pyfmaps``) on held-out FAUST people, side by side.

Run from the repository root (``make matching-peers`` runs it)::

    python benchmarks/matching_peers.py [--data DIR] [--pairs 12] [--page-only]

Pairs: the ``test_pairs.txt`` pairs of two different people, both held out of the learned
metric's training (people 7-9, ``learned.data.faust_split``), in file order, the first
``--pairs`` (12). Each pair is matched by

* **ours**: ``matching.meshes.match_meshes`` with its defaults (exact cotangent spectrum of
  120 eigenfunctions, sign, WKS and oriented WKS hypotheses, the orientation test, ZoomOut to
  120 on a spread sample, the map carried to every vertex), on the machine's two cores
  (``cores``: small products on one BLAS thread);
* **pyFM**: its README recipe (``TriMesh(area_normalize=True, center=True)``,
  ``preprocess(descr_type="WKS", subsample_step=2)`` with its default 200 eigenpairs,
  ``fit(K=35, w_descr=1, w_lap=0.1, w_dcomm=1, w_orient=1)``, ``zoomout_refine(nit=16,
  step=5)`` to 115, ``get_p2p``), with its default threads;

one pair after the other in one process, each timed from the loaded arrays to the map (the
embeddings included). Both maps are scored by the same code: the Princeton protocol
(``evaluate.matching.evaluate_case``: heat-method geodesic error on the source over
sqrt(source area)), also against the mirror-image truth (a pair counts as *flipped* when the
map is closer to the mirror image). Nothing here was tuned on these pairs: the matcher's
settings were chosen on FAUST pairs of people 0-6.
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np

from _bench import machine, pages
from _bench.peers import DATA, held_out_pairs, ours, pyfm, summary_line
from _bench.peers import summary as _summary
from shapemetric.datasets.faust import ground_truth_points, read_faust_shape
from shapemetric.evaluate.matching import (
    GeodesicDistances,
    MatchingCase,
    evaluate_case,
    surface_area,
)

PAGE = pages.PAGES["matching-peers"]
METHODS = ("ours", "pyFM")


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/matching-peers.md.j2``)."""
    pairs = list(zip(report["pairs"]["ours"], report["pairs"]["pyFM"], strict=True))
    return pages.render_template(
        "matching-peers",
        report=report,
        methods=METHODS,
        pairs=pairs,
        better=sum(a["mean_error"] < b["mean_error"] for a, b in pairs),
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--data", type=Path, default=DATA, help="the FAUST folder")
    parser.add_argument("--pairs", type=int, default=12, help="pairs (default 12)")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    import importlib.metadata

    record = pages.provenance(PAGE, argv)
    load_start = machine.load_average()
    data = args.data.resolve()
    pairs = held_out_pairs(data, args.pairs)
    results = {name: [] for name in METHODS}
    for source_name, target_name in pairs:
        source = read_faust_shape(data, source_name)
        target = read_faust_shape(data, target_name)
        distances = GeodesicDistances(source.vertices, source.faces, "heat")
        area = surface_area(source.vertices, source.faces)
        target_points, source_points = ground_truth_points(source, target)
        mirror = ground_truth_points(source, target, symmetric=True)[1]
        for name, method in zip(METHODS, (ours, pyfm), strict=True):
            start = time.perf_counter()
            predicted, extra = method(source, target)
            seconds = time.perf_counter() - start
            case = MatchingCase(
                source_name, target_name, predicted, target_points, source_points, mirror, seconds
            )
            result = evaluate_case(case, distances, area)
            result.update(extra)
            results[name].append(result)
            print(
                f"{source_name} {target_name} {name}: {result['mean_error']:.4f} ({seconds:.2f} s)",
                flush=True,
            )
    report = {
        "provenance": record,
        "dataset": "FAUST, BCICP 5k re-meshing (Ren et al. 2018)",
        "platform": f"{platform.platform()}; Python {platform.python_version()}, numpy "
        f"{np.__version__}",
        "pyfm_version": importlib.metadata.version("pyfmaps"),
        "pairs_run": len(pairs),
        "load_start": load_start,
        "load_end": machine.load_average(),
        "summary": {name: _summary(rows) for name, rows in results.items()},
        "pairs": results,
    }
    pages.write(PAGE, report, markdown(report), args.results)
    for name in METHODS:
        print(summary_line(name, report["summary"][name]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
