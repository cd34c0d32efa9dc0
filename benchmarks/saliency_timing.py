"""Timing and peak memory of the mesh-saliency pipeline (thesis Table 3.3).

Run from the repository root (``make bench`` runs the first line)::

    python benchmarks/saliency_timing.py
    python benchmarks/saliency_timing.py --dragon437k /path/to/dragon_vrip.ply
    python benchmarks/saliency_timing.py --quick --results /tmp/benchout

Every configuration runs in a fresh Python process, so its peak resident memory is its own:
the worker loads the mesh once, does one untimed warm-up run (numba compiles on first use),
then the timed repeats. Reported are the medians of stages A (descriptors), B (saliency) and
C (interpolation) and of the total, with the total's min and max.

Two sets are measured: each mesh at thesis settings (N = 5000, grid 256), and a scale curve
on bunny00 over N. Meshes not found (the shared data lives outside the repository) are
skipped with a note. Results go to ``docs/results/saliency-timing.json`` and ``.md``
(``_bench.pages``; ``--page-only`` re-renders the page from the JSON).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import importlib
import importlib.metadata
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _bench import pages
from _bench.machine import cpu_model

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["saliency-timing"]

# (name, path relative to the repository root); dragon_res2.ply is the 100k-vertex dragon.
MESHES = [
    ("bunny00", "../shared/data/meshes/cgal/bunny00.off"),
    ("armadillo", "../shared/data/meshes/cgal/armadillo.off"),
    ("dragon 100k", "../shared/data/meshes/stanford_dragon/dragon_res2.ply"),
]
SCALE_MESH = MESHES[0]

THESIS_N, THESIS_GRID = 5000, 256
THESIS_TOTAL_S = 45.0  # Table 3.3 total, shown for reference
SCALE_N = (5000, 10000, 20000, 50000)
QUICK_SCALE_N = (5000, 10000)
STAGES = ("descriptors", "saliency", "interpolation", "total")

# Targets from the issue: per mesh at thesis settings on a 2-core machine; N = 50k.
TARGET_MESH_S = 2.0
TARGET_LARGE_N, TARGET_LARGE_S, TARGET_LARGE_MIB = 50000, 60.0, 4096.0


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far, MiB (ru_maxrss is KiB on Linux)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0**2 if sys.platform == "darwin" else 1024.0)


def run_worker(path: str, n_samples: int, grid: int, repeats: int) -> dict:
    """Load one mesh, warm up, time ``repeats`` runs; return the statistics."""
    from shapemetric import compute_saliency, load_shape

    importlib.import_module("trimesh")  # so load_s times the parsing, not this import
    rss_after_import = peak_rss_mib()

    start = time.perf_counter()
    shape = load_shape(path)
    load_s = time.perf_counter() - start

    warmup = compute_saliency(shape, n_samples=n_samples, grid=grid)
    runs = [compute_saliency(shape, n_samples=n_samples, grid=grid) for _ in range(repeats)]
    totals = [r.timings["total"] for r in runs]
    last = runs[-1]
    return {
        "n_vertices": len(shape.vertices),
        "n_samples": n_samples,
        "grid": grid,
        "repeats": repeats,
        "load_s": load_s,
        "warmup_total_s": warmup.timings["total"],
        "median_s": {k: statistics.median(r.timings[k] for r in runs) for k in STAGES},
        "total_min_s": min(totals),
        "total_max_s": max(totals),
        "totals_s": totals,
        "iterations": last.iterations,
        "converged": last.converged,
        "gini": last.gini,
        "rss_after_import_mib": rss_after_import,
        "peak_rss_mib": peak_rss_mib(),
        "parameters": dataclasses.asdict(last.parameters),
    }


def measure(path: Path, n_samples: int, repeats: int) -> dict:
    """Run one configuration in a fresh interpreter; the result, or ``{"error": ...}``."""
    command = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--worker",
        str(path),
        "--n-samples",
        str(n_samples),
        "--grid",
        str(THESIS_GRID),
        "--repeats",
        str(repeats),
    ]
    done = subprocess.run(command, stdout=subprocess.PIPE, text=True, check=False)
    if done.returncode != 0:
        return {"n_samples": n_samples, "error": f"worker exited with status {done.returncode}"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def machine_info() -> dict:
    """Platform, CPU, library versions, load and date of this benchmark run."""
    versions = {
        name: importlib.metadata.version(name)
        for name in ("shapemetric", "numpy", "scipy", "numba")
    }
    return {
        "platform": platform.platform(),
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "load_average_at_start": list(os.getloadavg()),
        "python": platform.python_version(),
        **versions,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def seconds(value: float) -> str:
    """Seconds for a table cell."""
    return f"{value:.3f}" if value < 10 else f"{value:.1f}"


def verdict(ok: bool) -> str:
    """Table cell for a target check."""
    return "yes" if ok else "**no**"


def markdown(report: dict) -> str:
    """The page's body: the two result tables with the platform and the protocol
    (``templates/saliency-timing.md.j2``)."""
    return pages.render_template(
        "saliency-timing",
        report=report,
        seconds=seconds,
        verdict=verdict,
        thesis_n=THESIS_N,
        thesis_grid=THESIS_GRID,
        thesis_total_s=THESIS_TOTAL_S,
        scale_mesh=SCALE_MESH[0],
        target_mesh_s=TARGET_MESH_S,
        target_large_n=TARGET_LARGE_N,
        target_large_s=TARGET_LARGE_S,
        target_large_mib=TARGET_LARGE_MIB,
    )


def find_meshes(dragon437k: str | None) -> tuple[list[tuple[str, str, Path]], list[dict]]:
    """The meshes present as (name, path as given, file), and those missing."""
    candidates = [(name, path, REPO / path) for name, path in MESHES]
    if dragon437k is not None:
        candidates.append(("dragon 437k", dragon437k, Path(dragon437k)))
    found, skipped = [], []
    for name, path, full in candidates:
        if full.is_file():
            found.append((name, path, full))
        else:
            print(f"note: skipping {name}: {path} not found")
            skipped.append({"name": name, "path": path})
    return found, skipped


def run_benchmark(
    repeats: int, scale_repeats: int, scale_n, dragon437k, results: Path, argv=None
) -> dict:
    """Measure every mesh found and the scale curve; write the page and return the report."""
    found, skipped = find_meshes(dragon437k)
    report = {
        "provenance": pages.provenance(PAGE, argv),
        "machine": machine_info(),
        "settings": {
            "n_samples": THESIS_N,
            "grid": THESIS_GRID,
            "repeats": repeats,
            "scale_repeats": scale_repeats,
            "scale_n": list(scale_n),
        },
        "targets": {
            "mesh_total_s": TARGET_MESH_S,
            "large_n": TARGET_LARGE_N,
            "large_n_total_s": TARGET_LARGE_S,
            "large_n_peak_rss_mib": TARGET_LARGE_MIB,
        },
        "meshes": [],
        "scale_curve": [],
        "skipped": skipped,
    }

    for name, path, full in found:
        print(f"{name}: N = {THESIS_N}, {repeats} repeats ...", flush=True)
        row = {"name": name, "path": path, **measure(full, THESIS_N, repeats)}
        if "error" not in row:
            row["meets_target"] = row["median_s"]["total"] <= TARGET_MESH_S
        report["meshes"].append(row)

    for name, path, full in found:
        if name != SCALE_MESH[0]:
            continue
        for n in scale_n:
            print(f"scale curve {name}: N = {n}, {scale_repeats} repeats ...", flush=True)
            row = {"name": name, "path": path, **measure(full, n, scale_repeats)}
            if "error" not in row:
                row["meets_target"] = (
                    row["median_s"]["total"] <= TARGET_LARGE_S
                    and row["peak_rss_mib"] <= TARGET_LARGE_MIB
                    if n == TARGET_LARGE_N
                    else None
                )
            report["scale_curve"].append(row)

    pages.write(PAGE, report, markdown(report), results)
    return report


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"should be >= 1, is {value}")
    return value


def main(argv=None) -> int:
    """Command line: the benchmark, or (``--worker``) one configuration."""
    parser = pages.parser(__doc__)
    parser.add_argument(
        "--repeats",
        type=positive_int,
        help="timed runs per configuration (default 5, 3 on the scale curve, 1 with --quick)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="smoke test: 1 repeat, scale curve N = 5000, 10000 only",
    )
    parser.add_argument("--dragon437k", metavar="PATH", help="the 437k-vertex Stanford dragon")
    parser.add_argument("--worker", metavar="MESH", help=argparse.SUPPRESS)
    parser.add_argument("--n-samples", type=positive_int, default=THESIS_N, help=argparse.SUPPRESS)
    parser.add_argument("--grid", type=positive_int, default=THESIS_GRID, help=argparse.SUPPRESS)
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    if args.worker is not None:
        result = run_worker(args.worker, args.n_samples, args.grid, args.repeats or 1)
        print(json.dumps(result))
        return 0

    repeats = args.repeats or (1 if args.quick else 5)
    scale_repeats = args.repeats or (1 if args.quick else 3)
    scale_n = QUICK_SCALE_N if args.quick else SCALE_N
    report = run_benchmark(repeats, scale_repeats, scale_n, args.dragon437k, args.results, argv)
    print()
    print(markdown(report))
    print(f"wrote {PAGE.markdown_path(args.results)} and {PAGE.json_path(args.results)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
