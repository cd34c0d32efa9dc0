"""The per-point gradient-boosting learner on the learned metric's inputs (part of ``_bench``).

What the per-point baseline page and the cross-validation page share: the reported model's
input settings and pool (``FEATURES``, ``POOL``, ``SEED``), the learner's inputs from a pool's
raw rows (``inputs``), its fit (scikit-learn's ``HistGradientBoostingRegressor``, 300 trees,
learning rate 0.05, seed 0: the ``bench`` extra), and its scores on gaze shapes, as
``evaluate saliency`` scores every method (``scores``).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from shapemetric.evaluate.saliency_benchmark import BLUR_SCALES
from shapemetric.learned.features import EXTRA_CHANNELS, FeatureSettings, raw_features
from shapemetric.learned.recipe import RECOMMENDED_EXTRA, TRAINING_GRID
from shapemetric.measures.maps import auc_blur_curves, lcc, nss
from shapemetric.mesh.interpolate import gaussian_interpolate
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import validate_shape

#: the reported model's input settings and pool (the defaults of ``learned.recipe.Recipe``)
FEATURES = FeatureSettings(grid=TRAINING_GRID, extra=RECOMMENDED_EXTRA)
POOL, SEED = 3000, 0
#: width (normalised units) of the Gaussian carrying pool-point predictions to every point:
#: the learned metric's width when this baseline was first reported (0.01; the learned
#: metric has since moved to 0.005 with sweeps of draws, docs/decisions/interpolation-width.md)
CARRY_WIDTH = 0.01


def inputs(raw: np.ndarray, extra: tuple[str, ...]) -> np.ndarray:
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


def fit(pools, extra: tuple[str, ...]):
    """The learner fitted on every point of ``pools`` (each pool's target scaled to peak 1),
    and the seconds the fit took."""
    from sklearn.ensemble import HistGradientBoostingRegressor

    x = np.concatenate([inputs(p.raw, extra) for p in pools])
    y = np.concatenate([p.target / max(p.target.max(), 1e-12) for p in pools])
    started = time.perf_counter()
    model = HistGradientBoostingRegressor(max_iter=300, learning_rate=0.05, random_state=0)
    model.fit(x, y)
    return model, time.perf_counter() - started


def every_point_raw(names, records) -> dict:
    """name -> (V, width) raw inputs at every point of the shape (the per-point learner needs
    no interpolation: it can be asked at every point, as a dense map)."""
    raw = {}
    for name in names:
        record = records[name]
        shape = validate_shape(record.points, record.faces)
        raw[name] = raw_features(shape, np.arange(len(shape.vertices)), FEATURES)
        print(f"inputs at every point of {name}", file=sys.stderr)
    return raw


def scores(model, pools, extra: tuple[str, ...], records, dense=None) -> dict:
    """Scores of the predictions at the pool points carried to every point (``dense`` None),
    or of the predictions at every point (``dense``: ``every_point_raw``)."""
    per_shape = {}
    for pool in pools:
        record = records[pool.name]
        shape = validate_shape(record.points, record.faces)
        points = normalising_frame(shape).apply(shape.vertices)
        if dense is None:
            predicted = model.predict(inputs(pool.raw, extra))
            values = gaussian_interpolate(
                points[pool.vertices], predicted - predicted.min(), points, CARRY_WIDTH
            )
        else:
            predicted = model.predict(inputs(dense[pool.name], extra))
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
