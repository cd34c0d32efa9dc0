"""The spectral matching baseline on FAUST (BCICP's 5k re-meshing), by the Princeton protocol.

Run from the repository root (``make learned-bench`` runs it)::

    python benchmarks/matching_faust.py [--data ../shared/data/correspondence/bcicp/Dataset/FAUST]
                                        [--pairs FILE] [--limit N] [--workers 2] [--page-only]

For each pair of ``test_pairs.txt`` (first name the source, second the target) it embeds both
shapes (``mesh_embedding``: the m = 30 cotangent-Laplacian eigenvectors, the theta = 0 case of
thesis eq. 4.2), matches them twice (``matching.match``: sign hypotheses, WKS hypothesis,
ZoomOut to m; *intrinsic*, and *oriented*: also given the two meshes, so that it tells maps
from their mirror images) and scores each target-to-source map on the source with heat-method
geodesics (``evaluate.matching``), with and without the left-right symmetry. Writes
``docs/results/matching-faust.json`` and ``.md`` and the curves
``docs/results/matching-faust/curves.png`` (``_bench.pages``; ``--page-only``
re-renders the page from the JSON), and every pair's scores to
``benchmarks/out/matching-faust/pairs.json``; prints the mean errors and the times. Nothing is
tuned on these pairs: the matcher's settings were chosen on 8 random pairs that are not in
``test_pairs.txt``, and its orientation step on pairs of FAUST people 0-6 listed there
(``benchmarks/learned_metric.py`` uses only people 7-9 for its report).
"""

from __future__ import annotations

import platform
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from _bench import machine, pages
from shapemetric.datasets.faust import ground_truth_points, read_faust_shape, read_pairs
from shapemetric.evaluate.matching import (
    THRESHOLDS,
    GeodesicDistances,
    MatchingCase,
    evaluate_case,
    markdown_table,
    summarise,
    surface_area,
    write_curve_plot,
    write_json,
)
from shapemetric.matching.correspond import match
from shapemetric.matching.embedding import DEFAULT_DIMENSION, mesh_embedding
from shapemetric.matching.orientation import surface
from shapemetric.progress import progress_bar

REPO = Path(__file__).resolve().parent.parent
DATA = REPO / ".." / "shared" / "data" / "correspondence" / "bcicp" / "Dataset" / "FAUST"
PAGE = pages.PAGES["matching-faust"]
#: the two matchers compared: without and with the meshes' orientation
VARIANTS = ("intrinsic", "oriented")


def _embedded(data: Path, name: str, m: int):
    shape = read_faust_shape(data, name)
    start = time.perf_counter()
    embedding = mesh_embedding(shape.vertices, shape.faces, m=m)
    return shape, embedding, time.perf_counter() - start


def _run_source(job) -> list[tuple[int, dict, float]]:
    """Match and score every pair of one source: [(pair index, {variant: result}, embed
    seconds)]."""
    from threadpoolctl import threadpool_limits

    data, m, source_name, items = job
    with threadpool_limits(1):
        source, source_embedding, source_seconds = _embedded(data, source_name, m)
        distances = GeodesicDistances(source.vertices, source.faces, "heat")
        area = surface_area(source.vertices, source.faces)
        out = []
        for index, target_name in items:
            target, target_embedding, target_seconds = _embedded(data, target_name, m)
            target_points, source_points = ground_truth_points(source, target)
            mirror = ground_truth_points(source, target, symmetric=True)[1]
            surfaces = {
                "source_surface": surface(source.vertices, source.faces),
                "target_surface": surface(target.vertices, target.faces),
            }
            results = {}
            for variant in VARIANTS:
                start = time.perf_counter()
                options = surfaces if variant == "oriented" else {}
                predicted = match(source_embedding, target_embedding, **options)
                seconds = time.perf_counter() - start
                case = MatchingCase(
                    source_name,
                    target_name,
                    predicted,
                    target_points,
                    source_points,
                    mirror,
                    seconds,
                )
                start = time.perf_counter()
                result = evaluate_case(case, distances, area)
                result["evaluation_seconds"] = time.perf_counter() - start
                result["embedding_seconds"] = target_seconds
                results[variant] = result
            out.append((index, results, source_seconds))
            source_seconds = 0.0  # count the source's embedding once
    return out


def _subject(name: str) -> str:
    """FAUST's person of a shape: tr_reg_XYZ shows person XY (10 people, 10 poses each)."""
    digits = name.rsplit("_", 1)[-1]
    return digits[:-1] if digits.isdigit() else name


def _platform() -> str:
    load = machine.load_average()
    return (
        f"{platform.platform()}; Python {platform.python_version()}, "
        f"numpy {np.__version__}; load average at start {load}"
    )


def _table(report: dict) -> dict:
    """label -> summary: each variant's pairs, then its same-person and other-person pairs."""
    label = f"spectral, m = {report['m']}"
    table = {}
    for variant in VARIANTS:
        table[f"{label}, {variant}: all pairs"] = report["summary"][variant]
        for group in ("same person, other pose", "other person"):
            key = f"{label}, {variant}: {group}"
            if key in report["groups"]:
                table[key] = report["groups"][key]
    return table


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/matching-faust.md.j2``)."""
    listed, run = report["pairs_listed"], report["pairs_run"]
    return pages.render_template(
        "matching-faust",
        report=report,
        variants=VARIANTS,
        pairs_file=Path(report["pairs_file"]).name,
        # the whole list's wall time at this run's pace
        full_minutes=report["wall_seconds"] * listed / max(run, 1) / 60,
        table=markdown_table(_table(report)).rstrip(),
        picture=Path(PAGE.pictures[0]).as_posix(),
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--data", type=Path, default=DATA, help="the FAUST folder")
    parser.add_argument("--pairs", type=Path, default=None, help="default: DATA/test_pairs.txt")
    parser.add_argument(
        "--every", type=int, default=3, help="every N-th pair, from the first (default 3)"
    )
    parser.add_argument("--limit", type=int, default=None, help="at most N pairs")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--m", type=int, default=DEFAULT_DIMENSION, help="embedding size")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0

    record = pages.provenance(PAGE, argv)
    data = args.data.resolve()
    pairs_file = args.pairs or data / "test_pairs.txt"
    pairs = read_pairs(pairs_file)
    total_listed = len(pairs)
    pairs = pairs[:: max(args.every, 1)][: args.limit]
    platform_line = _platform()
    groups: dict[str, list[tuple[int, str]]] = {}
    for index, (source, target) in enumerate(pairs):
        groups.setdefault(source, []).append((index, target))
    jobs = sorted(
        ((data, args.m, s, items) for s, items in groups.items()), key=lambda j: -len(j[3])
    )
    print(f"{len(pairs)} of {total_listed} pairs, {len(groups)} sources, {args.workers} workers")
    start = time.perf_counter()
    results: list[dict | None] = [None] * len(pairs)
    embed_seconds = []
    with (
        ProcessPoolExecutor(max_workers=args.workers) as pool,
        progress_bar(len(pairs), "pairs", True) as bar,
    ):
        for chunk in pool.map(_run_source, jobs):
            for index, result, source_seconds in chunk:
                results[index] = result
                embed_seconds.append(result[VARIANTS[0]]["embedding_seconds"])
                if source_seconds:
                    embed_seconds.append(source_seconds)
            bar.update(len(chunk))
    wall = time.perf_counter() - start

    label = f"spectral, m = {args.m}"
    summaries, groups, per_pair = {}, {}, {}
    for variant in VARIANTS:
        runs = [r[variant] for r in results]
        summaries[variant] = summarise(runs)
        same = [r for r in runs if _subject(r["source"]) == _subject(r["target"])]
        other = [r for r in runs if _subject(r["source"]) != _subject(r["target"])]
        if same and other:
            groups[f"{label}, {variant}: same person, other pose"] = summarise(same)
            groups[f"{label}, {variant}: other person"] = summarise(other)
        per_pair[variant] = {
            "match_seconds": float(np.mean([r["seconds"] for r in runs])),
            "evaluation_seconds": float(np.mean([r["evaluation_seconds"] for r in runs])),
        }
    report = {
        "provenance": record,
        "dataset": "FAUST, BCICP 5k re-meshing (Ren et al. 2018)",
        "pairs_file": str(pairs_file),
        "pairs_listed": total_listed,
        "pairs_run": len(pairs),
        "every": args.every,
        "limit": args.limit,
        "m": args.m,
        "method": f"spectral embedding (m = {args.m}, theta = 0) + sign hypotheses + ZoomOut; "
        "intrinsic, and oriented (the meshes' orientation tells mirror images)",
        "platform": platform_line,
        "workers": args.workers,
        "wall_seconds": wall,
        "times": {"embedding_seconds_per_shape": float(np.mean(embed_seconds)), **per_pair},
        "thresholds": [round(float(t), 6) for t in THRESHOLDS],
        "summary": summaries,
        "groups": groups,
    }
    out = PAGE.out_for(args.results)
    out.mkdir(parents=True, exist_ok=True)
    write_json({"pairs": results}, out / "pairs.json")
    curves = {f"{label}, {v}": summaries[v] for v in VARIANTS}
    curves[f"{label}, intrinsic, symmetric"] = summaries["intrinsic"]["symmetric"]
    write_curve_plot(
        curves,
        PAGE.picture("curves.png", args.results),
        title=f"FAUST, {len(pairs)} pairs: spectral baseline",
    )
    pages.write(PAGE, report, markdown(report), args.results)
    intrinsic, oriented = summaries["intrinsic"], summaries["oriented"]
    sym = intrinsic["symmetric"]
    print(
        f"intrinsic {intrinsic['mean_error']:.4f} (symmetric {sym['mean_error']:.4f}, "
        f"{sym['flipped_pairs']} mirrored); oriented {oriented['mean_error']:.4f} "
        f"({oriented['symmetric']['flipped_pairs']} mirrored); wall {wall:.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
