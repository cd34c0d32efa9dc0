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


def _analysis(results: dict) -> list[str]:
    """Plain statements computed from the numbers: who wins, against chance and height."""
    methods = results["methods"]
    real = [n for n in methods if not methods[n]["reference"]]
    lines = []
    for key, label in (("auc", "peak AUC"), ("lcc", "LCC"), ("nss", "NSS")):
        best = max(methods, key=lambda n: methods[n]["mean"][key])
        ranking = sorted(methods, key=lambda n: -methods[n]["mean"][key])
        lines.append(
            f"- **{label}**: best is `{best}` ({methods[best]['mean'][key]:.3f}); order: "
            + ", ".join(f"{n} {methods[n]['mean'][key]:.3f}" for n in ranking)
            + "."
        )
    chance = methods["uniform-random"]["mean"]["auc"]
    height = methods["height"]["mean"]["auc"]
    lines.append(
        f"- The peak-over-blur AUC of a *random* map is {chance:.3f}, not 0.5: taking the best "
        "of 11 blur scales per shape favours any smooth map. Compare methods with that level, "
        "not 0.5. The plot shows the other view: the mean AUC over shapes at one blur scale "
        "for all, where the random map sits at 0.5 and the best scale of each method is "
        + ", ".join(f"{n} {max(methods[n]['auc_curve']):.3f}" for n in methods)
        + "."
    )
    for name in real:
        per = methods[name]["per_shape"]
        below = sorted(
            s for s in per if per[s]["auc"] < methods["uniform-random"]["per_shape"][s]["auc"]
        )
        beaten = sum(per[s]["auc"] < methods["height"]["per_shape"][s]["auc"] for s in per)
        lines.append(
            f"- `{name}`: mean AUC {methods[name]['mean']['auc']:.3f} against {height:.3f} for "
            f"height; height beats it on {beaten} of {len(per)} shapes; below the random map "
            f"on {len(below)}" + (f" ({', '.join(below)})" if below else "") + "."
        )
    human = results["human"]["mean"]
    ours = methods["ours"]["mean"]

    def compare(a: float, b: float) -> str:
        return "about the same as" if abs(a - b) < 0.03 else ("above" if a > b else "below")

    lines.append(
        f"- Where people look: their salient points sit at relative height "
        f"{human['top_height']:.2f} (0 lowest, 1 highest) and relative distance from the "
        f"centre {human['top_extremity']:.2f}; the top 5 % of `ours` sit at "
        f"{ours['top_height']:.2f} ({compare(ours['top_height'], human['top_height'])} "
        f"the people's) and {ours['top_extremity']:.2f} "
        f"({compare(ours['top_extremity'], human['top_extremity'])} theirs)."
    )
    if ours["auc"] <= chance + 0.02:
        lines.append(
            "- `ours` is at the level of a random map on this data: geometric rarity alone "
            "does not predict where these viewers looked. That is the gap the learned metric "
            "of chapter 4 has to close."
        )
    modes = {}
    for row in methods["ours"]["per_shape"].values():
        modes.setdefault(row["mode"], []).append(row["auc"])
    lines.append(
        "- By input kind, `ours` scores "
        + "; ".join(f"{np.mean(v):.3f} on {len(v)} {k} shapes" for k, v in sorted(modes.items()))
        + "."
    )
    return lines


def markdown(report: dict) -> str:
    """The page's body from its JSON (the gaze results, the robustness results, minutes)."""
    results, robustness = report["results"], report["robustness"]
    per_shape = report_markdown(results).split("## Per shape (peak AUC / LCC)", 1)[1]
    per_shape, where = per_shape.split("## Where each map looks", 1)
    minutes = report.get("minutes") or {}
    timing = ", ".join(f"{value:.1f} min for {key}" for key, value in minutes.items())
    carried = [
        f"The {'gaze' if key == 'results' else key} results are carried over from an earlier run."
        for key in report.get("carried_over", {})
    ]
    text = [
        (f"The run took {timing} " if timing else "")
        + "(`--only gaze|robustness` redoes one part). "
        + "".join(f"{line} " for line in carried)
        + "Data: the VR eye-tracking set (32 viewers, 42 shapes, 20,000 points each, 19 with "
        "a mesh; see `../shared/data/README.md`). Shapes with a mesh run as meshes, the others "
        "as point clouds. All methods use their published settings; nothing was tuned on this "
        "data.",
        "",
        "Measures: **AUC**, the peak over Gaussian blur scales 0-0.2 (normalised units) of the "
        "AUC of the human salient points (top ~5 % fixation time) against all points, as "
        "thesis Fig. 3.7; **LCC**, Pearson correlation with the fixation time; **NSS**, the "
        "mean z-scored map at the salient points. `height` (the data's up coordinate, y) and "
        "`uniform-random` are reference predictors, not methods.",
        "",
        "| method | AUC | LCC | NSS | Gini |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, m in results["methods"].items():
        label = f"{name} (reference)" if m["reference"] else name
        mean = m["mean"]
        text.append(
            f"| {label} | {mean['auc']:.3f} | {mean['lcc']:.3f} | {mean['nss']:.3f} | "
            f"{mean['gini']:.2f} |"
        )
    text += ["", "## What the numbers say", "", *_analysis(results), ""]
    text += ["## Where each map looks", where.strip(), ""]
    text += ["## Robustness (thesis §3.4.4, Fig. 3.8)", "", robustness_markdown(robustness)]
    pictures = [Path(p) for p in PAGE.pictures]
    text += [
        "## Plots",
        "",
        f"![AUC against blur]({pictures[0].as_posix()})",
        f"![Lorenz curves]({pictures[1].as_posix()})",
        "",
        "## Per shape (peak AUC / LCC)",
        per_shape.rstrip(),
        "",
        "Raw numbers: `results` and `robustness` in `saliency-vr-gaze.json` beside this page.",
    ]
    return "\n".join(text) + "\n"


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
