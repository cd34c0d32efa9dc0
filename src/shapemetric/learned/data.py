"""Training data of the learned metric (thesis §4.4.1).

* Saliency: the VR gaze set, one ``PointPool`` per shape: raw inputs at a fixed random pool of
  its gaze points, and a target per point, one of ``TARGETS``: ``fixation`` (the stored
  fixation times, seconds; hits on 10-45 % of the points, the rest exactly 0), ``salient``
  (the stored binary salient labels, about 5 % of the points) or ``smoothed`` (the times
  summed under a Gaussian of ``TARGET_SIGMA``, normalised units). Shapes without a mesh are
  point sets. The target is computed after the inputs, so a cache of inputs serves every
  target.
* Matching: FAUST. A pool of template points is chosen once; each shape's pool holds its
  vertex of each of those points (the ``.vts`` ground truth), so pool row i of any two shapes
  is the same body point and a training pair samples the same rows on both.

Splits are by shape and fixed by name, independent of the training seed, so that no
validation shape is ever seen in training: gaze shapes at positions 2, 7, 12, ... of the
sorted names are validation (8 of 42); FAUST people 0-6 (``tr_reg_000``-``069``) train and
people 7-9 are held out for the matching evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.learned.features import FeatureSettings, channel_parameters, raw_features
from shapemetric.learned.recipe import TARGETS
from shapemetric.learned.up import axis_name, reoriented
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import validate_shape
from shapemetric.progress import progress_bar

#: every VALIDATION_EVERY-th gaze shape (from VALIDATION_OFFSET) is held out
VALIDATION_EVERY = 5
VALIDATION_OFFSET = 2
#: FAUST shapes below this index (people 0-6) are for training
FAUST_TRAIN_SHAPES = 70
#: width of the Gaussian of the ``smoothed`` target, normalised units
TARGET_SIGMA = 0.03
#: BLAS threads while the pools' inputs are computed: the SH projections' float32 sums round
#: differently with another count (up to 1.4e-6 between 1 and 2 threads), which a training
#: carries into other weights; one thread is the same on any machine, and no slower beside
#: numba's threads (docs/decisions/reproducible-training.md)
POOL_BLAS_THREADS = 1


@dataclass(frozen=True)
class PointPool:
    """Raw inputs at a pool of one shape's points.

    Attributes
    ----------
    name : str
    vertices : (P,) int64, the pool's vertex ids in the shape.
    raw : (P, d) float32, ``features.raw_features`` at those vertices.
    target : (P,) float64 or None, the training target (saliency pools only).
    """

    name: str
    vertices: np.ndarray
    raw: np.ndarray
    target: np.ndarray | None = None


def fixation_map(shape, fixation_time: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """(len(ids),) the fixation times smoothed by ``TARGET_SIGMA`` over the shape, at ids.

    Each point's value is the Gaussian-weighted sum (not mean) of the fixation times near it,
    so that regions looked at long and often stand out."""
    from scipy.spatial import cKDTree

    points = normalising_frame(shape).apply(shape.vertices)
    hit = np.flatnonzero(fixation_time > 0)
    pairs = cKDTree(points[ids]).sparse_distance_matrix(
        cKDTree(points[hit]), 3.0 * TARGET_SIGMA, output_type="coo_matrix"
    )
    weights = np.exp(-(pairs.data**2) / (2 * TARGET_SIGMA**2)) * fixation_time[hit][pairs.col]
    return np.bincount(pairs.row, weights=weights, minlength=len(ids))


def gaze_target(shape_data, ids: np.ndarray, kind: str = TARGETS[0]) -> np.ndarray:
    """(len(ids),) float64 target of kind ``kind`` (one of ``TARGETS``) at vertices ids of
    a gaze shape (``datasets.vr_gaze`` record)."""
    if kind not in TARGETS:
        raise InvalidInputError(f"unknown target {kind!r}; choose from {', '.join(TARGETS)}")
    if kind == "fixation":
        return np.asarray(shape_data.fixation_time, dtype=np.float64)[ids]
    if kind == "salient":
        return np.asarray(shape_data.salient, dtype=np.float64)[ids]
    shape = validate_shape(shape_data.points, shape_data.faces)
    return fixation_map(shape, np.asarray(shape_data.fixation_time, dtype=np.float64), ids)


def with_targets(pools: list[PointPool], directory, kind: str = TARGETS[0]) -> list[PointPool]:
    """The gaze pools with their targets set to kind ``kind``."""
    from shapemetric.datasets.vr_gaze import read_vr_gaze

    shapes = {s.name: s for s in read_vr_gaze(directory)}
    return [
        PointPool(p.name, p.vertices, p.raw, gaze_target(shapes[p.name], p.vertices, kind))
        for p in pools
    ]


def gaze_split(names: list[str]) -> tuple[list[str], list[str]]:
    """(training, validation) names of the gaze shapes, fixed by sorted position."""
    ordered = sorted(names)
    validation = ordered[VALIDATION_OFFSET::VALIDATION_EVERY]
    return [n for n in ordered if n not in validation], validation


def gaze_folds(names: list[str], k: int = VALIDATION_EVERY) -> list[list[str]]:
    """``k`` folds of the gaze shapes for cross-validation by shape, fixed by sorted name.

    Fold j holds the shapes at positions j, j + k, j + 2k, ... of the sorted names, so that
    the folds depend on the names alone (not on their order, nor on any seed), their sizes
    differ by at most 1, and with the default ``k`` fold ``VALIDATION_OFFSET`` is exactly the
    validation split of ``gaze_split``."""
    ordered = sorted(names)
    if len(set(ordered)) != len(ordered):
        raise InvalidInputError("gaze folds: the shape names should be distinct")
    if not 2 <= k <= len(ordered):
        raise InvalidInputError(f"gaze folds: k should be 2 to {len(ordered)} (the shapes), is {k}")
    return [ordered[j::k] for j in range(k)]


def faust_split(names: list[str]) -> tuple[list[str], list[str]]:
    """(training, held-out) FAUST shape names: people 0-6 train, 7-9 held out."""
    index = {n: int(n.rsplit("_", 1)[-1]) for n in names}
    return (
        sorted(n for n in names if index[n] < FAUST_TRAIN_SHAPES),
        sorted(n for n in names if index[n] >= FAUST_TRAIN_SHAPES),
    )


def _pool_threads():
    """BLAS on ``POOL_BLAS_THREADS`` threads inside the block."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=POOL_BLAS_THREADS, user_api="blas")


def gaze_pools(
    directory,
    settings: FeatureSettings,
    pool: int,
    seed: int,
    names=None,
    progress=False,
    target: str = TARGETS[0],
    up: str = "y",
) -> list[PointPool]:
    """Pools of ``pool`` random gaze points per shape (all points when fewer), with targets
    of kind ``target``; the shapes, ``up``-up, turned to the model's up first."""
    from shapemetric.datasets.vr_gaze import read_vr_gaze

    shapes = read_vr_gaze(directory)
    if names is not None:
        shapes = [s for s in shapes if s.name in set(names)]
    pools = []
    with (
        progress_bar(len(shapes), "gaze shapes", progress, unit="shape") as bar,
        _pool_threads(),
    ):
        for k, s in enumerate(shapes):
            shape = reoriented(validate_shape(s.points, s.faces), up, axis_name(settings.up_axis))
            rng = np.random.default_rng([seed, k])
            ids = np.sort(rng.choice(len(s.points), min(pool, len(s.points)), replace=False))
            raw = raw_features(shape, ids, settings)
            pools.append(PointPool(s.name, ids, raw, gaze_target(s, ids, target)))
            bar.update(1)
    return pools


def faust_pools(
    directory,
    settings: FeatureSettings,
    pool: int,
    seed: int,
    names=None,
    progress=False,
    up: str = "y",
) -> list[PointPool]:
    """Pools at the same ``pool`` template points on every FAUST shape named (``up``-up,
    turned to the model's up first)."""
    from shapemetric.datasets.faust import faust_shapes, read_faust_shape

    names = sorted(names) if names is not None else faust_shapes(directory)
    pools, template = [], None
    with progress_bar(len(names), "FAUST shapes", progress, unit="shape") as bar, _pool_threads():
        for name in names:
            s = read_faust_shape(directory, name)
            if template is None:
                rng = np.random.default_rng(seed)
                count = min(pool, len(s.points))
                template = np.sort(rng.choice(len(s.points), count, replace=False))
            ids = s.points[template]
            shape = validate_shape(s.vertices, s.faces)
            raw = raw_features(reoriented(shape, up, axis_name(settings.up_axis)), ids, settings)
            pools.append(PointPool(name, ids, raw))
            bar.update(1)
    return pools


def _cache_key(kind, directory, settings: FeatureSettings, pool, seed, names, up="y") -> str:
    import hashlib
    import json

    turned = [] if up == "y" else [up]  # (keys of y-up data as before the up axis was given)
    text = json.dumps(
        turned
        + [
            kind,
            str(Path(directory).resolve()),
            settings.to_json(),
            channel_parameters(settings.extra),
            pool,
            seed,
            sorted(names) if names is not None else None,
            {"blas_threads": POOL_BLAS_THREADS},
        ]
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def cached_pools(
    kind,
    directory,
    settings,
    pool,
    seed,
    names=None,
    cache=None,
    progress=False,
    target=None,
    up="y",
):
    """``gaze_pools`` (with targets of kind ``target``, default ``TARGETS[0]``) or
    ``faust_pools`` (kind ``vr-gaze`` / ``faust``), their inputs kept as an npz under
    ``cache`` (a folder) when given, so that later runs with the same settings skip the SH
    projections. ``up``: the data's up axis (``learned.up``)."""
    if kind == "vr-gaze":
        target = target or TARGETS[0]
        if target not in TARGETS:
            raise InvalidInputError(f"unknown target {target!r}; choose from {', '.join(TARGETS)}")
        if cache is None:
            return gaze_pools(directory, settings, pool, seed, names, progress, target, up)
        return with_targets(
            _cached(kind, directory, settings, pool, seed, names, cache, progress, up),
            directory,
            target,
        )
    if cache is None:
        return faust_pools(directory, settings, pool, seed, names, progress, up=up)
    return _cached(kind, directory, settings, pool, seed, names, cache, progress, up)


def _cached(kind, directory, settings, pool, seed, names, cache, progress, up="y"):
    """The pools of kind ``kind`` from (or built into) the cache; targets as stored."""
    build = {"vr-gaze": gaze_pools, "faust": faust_pools}[kind]
    path = (
        Path(cache)
        / f"pools_{kind}_{_cache_key(kind, directory, settings, pool, seed, names, up)}.npz"
    )
    if path.is_file():
        data = np.load(path, allow_pickle=False)
        pools = []
        for k, name in enumerate(data["names"]):
            target = data[f"target_{k}"] if f"target_{k}" in data else None
            pools.append(PointPool(str(name), data[f"vertices_{k}"], data[f"raw_{k}"], target))
        return pools
    pools = build(directory, settings, pool, seed, names, progress, up=up)
    arrays = {"names": np.array([p.name for p in pools])}
    for k, p in enumerate(pools):
        arrays[f"vertices_{k}"], arrays[f"raw_{k}"] = p.vertices, p.raw
        if p.target is not None:
            arrays[f"target_{k}"] = p.target
    from shapemetric.files import atomic_path

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            np.savez(handle, **arrays)
    return pools
