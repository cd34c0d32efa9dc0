"""A per-point learner on the learned metric's own inputs: how far do the inputs alone go?

Run from the repository root (part of ``make learned-report``; needs the ``bench`` extra)::

    python benchmarks/per_point_baseline.py [--targets fixation,salient,smoothed] [--page-only]

A gradient-boosted per-point predictor is the bar the learned metric should beat. This script
measures one on exactly the inputs, pools, split and scoring of the learned metric, so that the
two can be compared: scikit-learn's ``HistGradientBoostingRegressor`` (300 trees, learning rate
0.05, seed 0), fitted on every pool point of the 34 training gaze shapes, for each training
target of ``learned.data.TARGETS``, with the SH amplitudes standardised per shape (as the
network's first layer does), with the reported model's extra channels
(``learned.recipe.RECOMMENDED_EXTRA``), with height and normal only, and with none. Its
predictions are scored twice: at the 3,000 pool points of each validation shape, carried to
every point by a Gaussian of width ``_bench.per_point.CARRY_WIDTH`` (one draw, where the
learned metric averages several); and at every point, which a per-point learner can do and
a dense metric cannot, so no interpolation is involved. Both are scored as ``evaluate
saliency`` scores every method: peak AUC over blur, LCC, NSS.

Writes ``docs/results/per-point-baseline.json`` and ``.md`` (``_bench.pages``;
``--page-only`` re-renders the page from the JSON).
"""

from __future__ import annotations

import sys

from _bench import pages
from _bench.learned import CACHE, GAZE
from _bench.per_point import FEATURES, POOL, SEED, every_point_raw, fit, scores
from shapemetric.datasets.vr_gaze import read_vr_gaze
from shapemetric.learned.data import TARGETS, cached_pools, gaze_split

PAGE = pages.PAGES["per-point-baseline"]
#: the extra channels of each input variant compared
VARIANTS = (FEATURES.extra, ("height", "normal"), ())
#: where the predictions are made: at the pool points, carried to every point as the learned
#: metric's are; or at every point
AT = ("pool points, interpolated", "every point")


def _label(extra: tuple[str, ...]) -> str:
    return "SH + " + ", ".join(extra) if extra else "SH only"


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/per-point-baseline.md.j2``)."""
    # rows of reports before "at" were predicted at the pool points
    return pages.render_template("per-point-baseline", report=report, at_default=AT[0])


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--targets", default=",".join(TARGETS), help="training targets")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    targets = [t for t in args.targets.split(",") if t]
    if not targets:
        raise SystemExit("--targets: name at least one target")
    unknown = [t for t in targets if t not in TARGETS]
    if unknown:
        raise SystemExit(f"--targets: unknown {unknown[0]!r}; choose from {', '.join(TARGETS)}")

    if not GAZE.is_dir():
        raise SystemExit(f"{GAZE}: the shared data are needed")
    record = pages.provenance(PAGE, argv)
    records = {r.name: r for r in read_vr_gaze(GAZE)}
    train_names, validation_names = gaze_split(list(records))
    rows, dense = [], None
    for target in targets:
        pools = cached_pools(
            "vr-gaze", GAZE, FEATURES, POOL, SEED, cache=CACHE / "learned", target=target
        )
        train = [p for p in pools if p.name in train_names]
        validation = [p for p in pools if p.name in validation_names]
        for extra in VARIANTS:
            model, seconds = fit(train, extra)
            for at in AT:
                if at == AT[1] and dense is None:
                    dense = every_point_raw(validation_names, records)
                row = {
                    "target": target,
                    "inputs": _label(extra),
                    "at": at,
                    "fit_seconds": seconds,
                    **scores(model, validation, extra, records, dense if at == AT[1] else None),
                }
                rows.append(row)
                print(row["target"], row["inputs"], at, row["mean"], file=sys.stderr)
    report = {
        "provenance": record,
        "training_points": sum(len(p.vertices) for p in train),
        "validation_shapes": validation_names,
        "rows": rows,
    }
    path = pages.write(PAGE, report, markdown(report), args.results)
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
