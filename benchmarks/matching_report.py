"""Matching on FAUST_r's test protocol: every ordered pair of test shapes 80-99, ours and pyFM.

Run from the repository root (``make matching-report`` runs it)::

    python benchmarks/matching_report.py [--data DIR] [--limit N] [--page-only]

The field's protocol for FAUST_r (the BCICP re-meshing of FAUST to about 5,000 vertices,
Ren et al. 2018), as the learned methods report it: train on shapes 0-79, test on **every
ordered pair of different shapes among 80-99** (the last two people, ten poses each: 380
pairs, same person and different people alike), the mean geodesic error over sqrt(area)
of every target vertex with ground truth (``evaluate.matching.evaluate_case``, heat-method
geodesics on the source), the Princeton cumulative curve, the worst pairs, flipped maps
(closer to the mirror-image truth) and seconds a pair. No pair is left out and nothing here
was tuned on these shapes: the matcher's settings were chosen on pairs of people 0-6 (shapes
0-69).

Both methods run on the same pairs, one pair after the other in one process, each timed from
the loaded arrays to the map: **ours** (``matching.match_meshes`` with its defaults, on the
machine's two cores) and **pyFM** (``pyfmaps``, its README recipe; ``_bench.peers.pyfm``). Each map
also gets its trust (``matching.mesh_map_trust``, the same measure for both), and the page gives
how well trust tells the failed maps (mean error > 0.1) from the others (AUROC), over the
maps of both methods. ``--limit N`` runs the first N pairs into ``benchmarks/out/`` only: a
page is written from the full protocol alone. Scored pairs are kept under
``benchmarks/out/matching-protocol/`` (by a digest of the matcher's code) and a rerun of
the same code continues from them.

**As a user runs it**: ``shapemetric match`` of the first pair's two ``.off`` files in a new
process (Python's start, the imports, reading both meshes and the bundled descriptor
network, the match, writing the map), ``--repeats`` times; the page gives the median wall
seconds beside the command's own ``seconds``. ``--as-a-user-only`` measures this alone and
adds it to the page's existing JSON (the protocol's pairs are left as they are).
"""

from __future__ import annotations

import functools
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _bench import machine, pages, peers, runs
from shapemetric.datasets.faust import ground_truth_points, read_faust_shape
from shapemetric.evaluate.matching import (
    GeodesicDistances,
    MatchingCase,
    evaluate_case,
    surface_area,
)

REPO = Path(__file__).resolve().parent.parent
DATA = peers.DATA
PAGE = pages.PAGES["matching-protocol"]
METHODS = {"ours": peers.ours, "pyFM": peers.pyfm}
#: FAUST_r's test shapes
TEST_SHAPES = tuple(f"tr_reg_{i:03d}" for i in range(80, 100))
#: published mean geodesic errors (x100) on FAUST_r in this protocol, as tabulated by the
#: learned methods' papers; (method, x100 error, kind, source)
PUBLISHED = (
    ("ZoomOut", 6.1, "axiomatic", "Melzi et al. 2019, as tabulated by Cao et al. 2023"),
    ("Smooth Shells", 2.5, "axiomatic", "Eisenberger et al. 2020, as tabulated by Cao et al. 2023"),
    ("DiffZO", 1.9, "learned", "Magnet and Ovsjanikov 2024"),
    ("ULRSSM", 1.6, "learned (GPU)", "Cao et al. 2023"),
    ("Hybrid ULRSSM", 1.5, "learned (GPU)", "Bastian et al. 2024"),
)


def protocol_pairs() -> list[tuple[str, str]]:
    """Every ordered pair of different test shapes: (source, target), 380 of them."""
    return [(a, b) for a in TEST_SHAPES for b in TEST_SHAPES if a != b]


@functools.cache
def _shape(data: Path, name: str):
    return read_faust_shape(data, name)


@functools.cache
def _geodesics(data: Path, name: str) -> tuple:
    """(heat-method distances, area) on a source shape, prefactored once."""
    shape = _shape(data, name)
    return GeodesicDistances(shape.vertices, shape.faces, "heat"), surface_area(
        shape.vertices, shape.faces
    )


def _score(data: Path, source_name: str, target_name: str, cache: Path) -> dict:
    """Both methods on one pair: {method: scored row with its map's trust}. Each method's map
    and scores are kept under ``cache`` (ours by the digest of its code, the peer's once) and
    read back when there; trust is measured again each run."""
    source, target = _shape(data, source_name), _shape(data, target_name)
    scored = None
    rows = {}
    for name, method in METHODS.items():
        folder = cache / (f"{name}-{_code_digest()}" if name == "ours" else name)
        path = folder / f"{source_name}--{target_name}.json"
        kept = path.with_suffix(".npy")
        if path.is_file() and kept.is_file():
            result, predicted = json.loads(path.read_text()), np.load(kept)
        else:
            if scored is None:
                scored = (
                    *_geodesics(data, source_name),
                    *ground_truth_points(source, target),
                    ground_truth_points(source, target, symmetric=True)[1],
                )
            distances, area, target_points, source_points, mirror = scored
            start = time.perf_counter()
            predicted, extra = method(source, target)
            seconds = time.perf_counter() - start
            case = MatchingCase(
                source_name, target_name, predicted, target_points, source_points, mirror, seconds
            )
            result = evaluate_case(case, distances, area)
            result.update({k: v for k, v in extra.items() if k in ("orientation", "stages")})
            folder.mkdir(parents=True, exist_ok=True)
            np.save(kept, predicted)
            path.write_text(json.dumps(result))
        # every map's trust measured the same way, whoever found it
        rows[name] = {**result, **peers.trust_of(source, target, predicted)}
    return rows


@functools.cache
def _code_digest() -> str:
    """A digest of the matcher's code and of its bundled descriptor network, so that kept
    pairs are reused only for the same code and weights."""
    import hashlib

    digest = hashlib.sha256()
    for path in sorted((REPO / "src" / "shapemetric" / "matching").glob("*.py")):
        if path.name != "trust.py":  # trust is measured again each run
            digest.update(path.read_bytes())
    for path in sorted(
        (REPO / "src" / "shapemetric" / "models" / "matching-descriptors").glob("*")
    ):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/matching-protocol.md.j2``)."""
    pairs = list(zip(report["pairs"]["ours"], report["pairs"]["pyFM"], strict=True))
    pairs.sort(key=lambda ab: -ab[0]["mean_error"])
    return pages.render_template(
        "matching-protocol",
        report=report,
        methods=list(METHODS),
        published=PUBLISHED,
        worst=pairs[:10],
    )


def as_a_user(data: Path, source_name: str, target_name: str, repeats: int) -> dict:
    """Whole-process seconds of ``shapemetric match`` on one pair (module notes)."""
    from shapemetric.datasets.faust import MESH_FOLDER

    folder = data / MESH_FOLDER if (data / MESH_FOLDER).is_dir() else data
    paths = [str(folder / f"{name}.off") for name in (source_name, target_name)]
    timings = []
    with tempfile.TemporaryDirectory() as work:
        command = [sys.executable, "-m", "shapemetric", "match", *paths, "-o"]
        for _ in range(repeats):
            wall, out = runs.timed([*command, str(Path(work) / "map.txt"), "--json", "--quiet"])
            timings.append({"wall": wall, "inside": json.loads(out)["seconds"]})
    return {
        "pair": [source_name, target_name],
        "command": f"shapemetric match {source_name}.off {target_name}.off -o map.txt",
        "median_wall": statistics.median(r["wall"] for r in timings),
        "median_inside": statistics.median(r["inside"] for r in timings),
        "runs": timings,
    }


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--data", type=Path, default=DATA, help="the FAUST folder")
    parser.add_argument(
        "--limit", type=int, default=None, help="only the first N pairs, into benchmarks/out/"
    )
    parser.add_argument("--repeats", type=int, default=5, help="runs of the command (5)")
    parser.add_argument(
        "--as-a-user-only",
        action="store_true",
        help="only the command's whole-process time, added to the existing page",
    )
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    first = protocol_pairs()[0]
    if args.as_a_user_only:
        report = pages.read(PAGE, args.results)
        report["as_a_user"] = as_a_user(args.data.resolve(), *first, args.repeats)
        pages.write(PAGE, report, markdown(report), args.results)
        return 0
    import importlib.metadata

    record = pages.provenance(PAGE, argv)
    load_start = machine.load_average()
    data = args.data.resolve()
    pairs = protocol_pairs()[: args.limit]
    cache = pages.OUT / PAGE.name / "pairs"
    results = {name: [] for name in METHODS}
    for number, (source_name, target_name) in enumerate(pairs, 1):
        rows = _score(data, source_name, target_name, cache)
        for name in METHODS:
            results[name].append(rows[name])
        print(
            f"{number}/{len(pairs)} {source_name} {target_name}: "
            + ", ".join(
                f"{name} {rows[name]['mean_error']:.4f} ({rows[name]['seconds']:.2f} s, "
                f"trust {rows[name]['trust']:.2f})"
                for name in METHODS
            ),
            flush=True,
        )
    report = {
        "provenance": record,
        "dataset": "FAUST_r: FAUST, BCICP 5k re-meshing (Ren et al. 2018), shapes 80-99",
        "platform": f"{platform.platform()}; Python {platform.python_version()}, numpy "
        f"{np.__version__}",
        "pyfm_version": importlib.metadata.version("pyfmaps"),
        "pairs_run": len(pairs),
        "load_start": load_start,
        "load_end": machine.load_average(),
        "summary": {name: peers.summary(rows) for name, rows in results.items()},
        "trust": peers.trust_check([r for name in METHODS for r in results[name]]),
        "published": [
            dict(zip(("method", "x100", "kind", "source"), p, strict=True)) for p in PUBLISHED
        ],
        "pairs": results,
        "as_a_user": as_a_user(data, *first, args.repeats),
    }
    folder = args.results if args.limit is None else pages.OUT / PAGE.name / "partial"
    pages.write(PAGE, report, markdown(report), folder)
    for name in METHODS:
        r = report["summary"][name]
        print(
            f"{name}: mean {r['mean_error']:.4f} ± {r['std_error']:.4f}, worst "
            f"{r['worst_pair_error']:.4f}, {r['flipped_pairs']} flipped, median "
            f"{r['median_seconds']:.2f} s; trust AUROC {report['trust']['auroc']}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
