"""The saliency report: every method on the shared VR eye-tracking set, plus robustness.

Run from the repository root (``make report``)::

    python benchmarks/saliency_vr_gaze.py [--data ../shared/data/saliency/vr_gaze]
        [--only gaze|robustness] [--page-only]

It runs ``shapemetric.evaluate`` exactly as ``shapemetric evaluate saliency --dataset vr-gaze``
and ``shapemetric evaluate robustness`` do, writes their outputs (``results.json``,
``report.md``, ``robustness.json``, ...) to ``benchmarks/out/saliency-vr-gaze/`` and composes
``docs/results/saliency-vr-gaze.md`` from ``docs/results/saliency-vr-gaze.json`` (both
results): the mean scores, who wins where, where each map looks, the robustness table and the
plots (``docs/results/saliency-vr-gaze/``). ``--only`` redoes one part and keeps the other
from the last page's JSON; ``--page-only`` re-renders the page from the JSON.
Nothing is tuned on this data: every method runs with its published settings.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from _bench import pages
from shapemetric import load_shape
from shapemetric.datasets.vr_gaze import read_vr_gaze
from shapemetric.evaluate.robustness import (
    evaluate_robustness,
    robustness_markdown,
    write_robustness,
)
from shapemetric.evaluate.saliency_benchmark import (
    evaluate_dataset,
    report_markdown,
    write_plots,
    write_report,
)

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["saliency-vr-gaze"]
DATA = REPO / ".." / "shared" / "data"
METHODS = ["ours", "mc", "ms", "si"]
ROBUSTNESS_MESHES = {
    "armadillo": DATA / "meshes" / "cgal" / "armadillo.off",
    "bunny00": DATA / "meshes" / "cgal" / "bunny00.off",
}


def _analysis(results: dict) -> dict:
    """The numbers the page's statements are made of: each measure's ranking, and each
    method against the random map and height."""
    methods = results["methods"]
    rankings = [
        {
            "key": key,
            "label": label,
            "best": max(methods, key=lambda n: methods[n]["mean"][key]),
            "order": sorted(methods, key=lambda n: -methods[n]["mean"][key]),
        }
        for key, label in (("auc", "peak AUC"), ("lcc", "LCC"), ("nss", "NSS"))
    ]
    against = []
    for name in (n for n in methods if not methods[n]["reference"]):
        per = methods[name]["per_shape"]
        below = sorted(
            s for s in per if per[s]["auc"] < methods["uniform-random"]["per_shape"][s]["auc"]
        )
        beaten = sum(per[s]["auc"] < methods["height"]["per_shape"][s]["auc"] for s in per)
        against.append({"name": name, "below": below, "beaten": beaten, "shapes": len(per)})
    modes = {}
    for row in methods["ours"]["per_shape"].values():
        modes.setdefault(row["mode"], []).append(row["auc"])
    return {
        "rankings": rankings,
        "chance": methods["uniform-random"]["mean"]["auc"],
        "height": methods["height"]["mean"]["auc"],
        "against": against,
        "modes": [(kind, np.mean(v), len(v)) for kind, v in sorted(modes.items())],
    }


def markdown(report: dict) -> str:
    """The page's body from its JSON (the gaze results, the robustness results, minutes;
    ``templates/saliency-vr-gaze.md.j2``, with the library's own tables)."""
    results = report["results"]
    per_shape = report_markdown(results).split("## Per shape (peak AUC / LCC)", 1)[1]
    per_shape, where = per_shape.split("## Where each map looks", 1)
    return pages.render_template(
        "saliency-vr-gaze",
        results=results,
        minutes=report.get("minutes") or {},
        carried=list(report.get("carried_over", {})),
        **_analysis(results),
        where=where.strip(),
        robustness=robustness_markdown(report["robustness"]),
        pictures=[Path(p).as_posix() for p in PAGE.pictures],
        per_shape=per_shape.rstrip(),
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--data", type=Path, default=DATA / "saliency" / "vr_gaze")
    parser.add_argument("--limit", type=int, default=None, help="first N shapes only")
    parser.add_argument(
        "--only",
        choices=("gaze", "robustness"),
        help="recompute one part; the other is kept from the page's JSON",
    )
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0

    report = {"provenance": pages.provenance(PAGE, argv), "minutes": {}}
    if args.only:
        previous = pages.read(PAGE, args.results)
        kept = "robustness" if args.only == "gaze" else "results"
        report[kept] = previous[kept]
        report["carried_over"] = {kept: previous["provenance"]}
    folder = PAGE.out_for(args.results)
    folder.mkdir(parents=True, exist_ok=True)
    if args.only in (None, "gaze"):
        start = time.perf_counter()
        shapes = read_vr_gaze(args.data)[: args.limit]
        results = evaluate_dataset(shapes, METHODS, "vr-gaze", progress=True)
        write_report(results, folder)
        report["results"] = results
        report["minutes"]["gaze"] = (time.perf_counter() - start) / 60
        write_plots(results, PAGE.picture("lorenz.png", args.results).parent)
    if args.only in (None, "robustness"):
        paths = ROBUSTNESS_MESHES.items()
        meshes = {name: load_shape(path) for name, path in paths if path.exists()}
        start = time.perf_counter()
        robustness = evaluate_robustness(meshes, METHODS, progress=True)
        write_robustness(robustness, folder)
        report["robustness"] = robustness
        report["minutes"]["robustness"] = (time.perf_counter() - start) / 60
    report = {
        key: report[key]
        for key in ("provenance", "minutes", "results", "robustness", "carried_over")
        if key in report
    }
    pages.write(PAGE, report, markdown(report), args.results)
    print(json.dumps({"minutes": report["minutes"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
