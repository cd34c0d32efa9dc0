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
every point by a Gaussian of width ``CARRY_WIDTH`` (one draw, where the learned metric averages
several); and at every point, which a per-point learner can do and a dense metric cannot, so no
interpolation is involved. Both are scored as ``evaluate saliency`` scores every method: peak
AUC over blur, LCC, NSS.

Writes ``docs/results/per-point-baseline.json`` and ``.md`` (``benchmarks/pages.py``;
``--page-only`` re-renders the page from the JSON).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import pages
from shapemetric.datasets.vr_gaze import read_vr_gaze
from shapemetric.evaluate.saliency_benchmark import BLUR_SCALES
from shapemetric.learned.data import TARGETS, cached_pools, gaze_split
from shapemetric.learned.features import EXTRA_CHANNELS, FeatureSettings, raw_features
from shapemetric.learned.recipe import RECOMMENDED_EXTRA, TRAINING_GRID
from shapemetric.measures.maps import auc_blur_curves, lcc, nss
from shapemetric.mesh.interpolate import gaussian_interpolate
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import validate_shape

REPO = Path(__file__).resolve().parent.parent
GAZE = REPO / ".." / "shared" / "data" / "saliency" / "vr_gaze"
PAGE = pages.PAGES["per-point-baseline"]
CACHE = Path(os.environ.get("SHAPEMETRIC_CACHE", Path.home() / ".cache" / "shapemetric"))
#: the reported model's input settings and pool (the defaults of ``learned.recipe.Recipe``)
FEATURES = FeatureSettings(grid=TRAINING_GRID, extra=RECOMMENDED_EXTRA)
POOL, SEED = 3000, 0
#: the extra channels of each input variant compared
VARIANTS = (FEATURES.extra, ("height", "normal"), ())
#: where the predictions are made: at the pool points, carried to every point as the learned
#: metric's are; or at every point
AT = ("pool points, interpolated", "every point")
#: width (normalised units) of the Gaussian carrying pool-point predictions to every point:
#: the learned metric's width when this baseline was first reported (0.01; the learned
#: metric has since moved to 0.005 with sweeps of draws, docs/decisions/interpolation-width.md)
CARRY_WIDTH = 0.01


def _inputs(raw: np.ndarray, extra: tuple[str, ...]) -> np.ndarray:
    """The per-shape standardised SH amplitudes and the chosen extra channels of raw rows."""
    width = FEATURES.shells * FEATURES.bands
    sh = raw[:, :width]
    columns = [(sh - sh.mean(axis=0)) / (sh.std(axis=0) + 1e-5)]
    start = width
    for name in FEATURES.extra:
        if name in extra:
            columns.append(raw[:, start : start + EXTRA_CHANNELS[name]])
        start += EXTRA_CHANNELS[name]
    return np.concatenate(columns, axis=1)


def _label(extra: tuple[str, ...]) -> str:
    return "SH + " + ", ".join(extra) if extra else "SH only"


def _every_point_raw(names, records) -> dict:
    """name -> (V, width) raw inputs at every point of the shape (the per-point learner needs
    no interpolation: it can be asked at every point, as a dense map)."""
    raw = {}
    for name in names:
        record = records[name]
        shape = validate_shape(record.points, record.faces)
        raw[name] = raw_features(shape, np.arange(len(shape.vertices)), FEATURES)
        print(f"inputs at every point of {name}", file=sys.stderr)
    return raw


def _scores(model, pools, extra: tuple[str, ...], records, dense=None) -> dict:
    """Scores of the predictions at the pool points carried to every point (``dense`` None),
    or of the predictions at every point (``dense``: ``_every_point_raw``)."""
    per_shape = {}
    for pool in pools:
        record = records[pool.name]
        shape = validate_shape(record.points, record.faces)
        points = normalising_frame(shape).apply(shape.vertices)
        if dense is None:
            predicted = model.predict(_inputs(pool.raw, extra))
            values = gaussian_interpolate(
                points[pool.vertices], predicted - predicted.min(), points, CARRY_WIDTH
            )
        else:
            predicted = model.predict(_inputs(dense[pool.name], extra))
            values = predicted - predicted.min()
        salient = np.asarray(record.salient, dtype=bool)
        curve = auc_blur_curves(points, values[:, None], salient, np.asarray(BLUR_SCALES))[0]
        per_shape[pool.name] = {
            "auc": float(curve.peak_auc),
            "lcc": lcc(values, record.fixation_time),
            "nss": nss(values, salient),
        }
    mean = {k: float(np.mean([s[k] for s in per_shape.values()])) for k in ("auc", "lcc", "nss")}
    return {"mean": mean, "per_shape": per_shape}


def markdown(report: dict) -> str:
    """The page's body from the report."""
    lines = [
        f"Trained on {report['training_points']} pool points of the 34 training gaze shapes; "
        "scored on the 8 validation shapes as `evaluate saliency` scores every method.",
        "",
        "| target | inputs | predicted at | AUC | LCC | NSS | fit s |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for r in report["rows"]:
        m = r["mean"]
        lines.append(
            f"| {r['target']} | {r['inputs']} | {r.get('at', AT[0])} | {m['auc']:.3f} | "
            f"{m['lcc']:.3f} | {m['nss']:.3f} | {r['fit_seconds']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--targets", default=",".join(TARGETS), help="training targets")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    from sklearn.ensemble import HistGradientBoostingRegressor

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
            x = np.concatenate([_inputs(p.raw, extra) for p in train])
            y = np.concatenate([p.target / max(p.target.max(), 1e-12) for p in train])
            started = time.perf_counter()
            model = HistGradientBoostingRegressor(
                max_iter=300, learning_rate=0.05, random_state=0
            ).fit(x, y)
            seconds = time.perf_counter() - started
            for at in AT:
                if at == AT[1] and dense is None:
                    dense = _every_point_raw(validation_names, records)
                row = {
                    "target": target,
                    "inputs": _label(extra),
                    "at": at,
                    "fit_seconds": seconds,
                    **_scores(model, validation, extra, records, dense if at == AT[1] else None),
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
