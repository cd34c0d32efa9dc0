"""Training data of the learned metric (thesis §4.4.1, issue 6 item 3).

* Saliency: the VR gaze set, one ``PointPool`` per shape: raw inputs at a fixed random pool of
  its gaze points and their fixation times (the targets). Shapes without a mesh are point sets.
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
from shapemetric.learned.features import FeatureSettings, raw_features
from shapemetric.mesh.validate import validate_shape
from shapemetric.progress import progress_bar

#: every VALIDATION_EVERY-th gaze shape (from VALIDATION_OFFSET) is held out
VALIDATION_EVERY = 5
VALIDATION_OFFSET = 2
#: FAUST shapes below this index (people 0-6) are for training
FAUST_TRAIN_SHAPES = 70


@dataclass(frozen=True)
class PointPool:
    """Raw inputs at a pool of one shape's points.

    Attributes
    ----------
    name : str
    vertices : (P,) int64, the pool's vertex ids in the shape.
    raw : (P, d) float32, ``features.raw_features`` at those vertices.
    target : (P,) float64 or None, the fixation times (saliency pools only).
    """

    name: str
    vertices: np.ndarray
    raw: np.ndarray
    target: np.ndarray | None = None


def gaze_split(names: list[str]) -> tuple[list[str], list[str]]:
    """(training, validation) names of the gaze shapes, fixed by sorted position."""
    ordered = sorted(names)
    validation = ordered[VALIDATION_OFFSET::VALIDATION_EVERY]
    return [n for n in ordered if n not in validation], validation


def faust_split(names: list[str]) -> tuple[list[str], list[str]]:
    """(training, held-out) FAUST shape names: people 0-6 train, 7-9 held out."""
    index = {n: int(n.rsplit("_", 1)[-1]) for n in names}
    return (
        sorted(n for n in names if index[n] < FAUST_TRAIN_SHAPES),
        sorted(n for n in names if index[n] >= FAUST_TRAIN_SHAPES),
    )


def gaze_pools(
    directory, settings: FeatureSettings, pool: int, seed: int, names=None, progress=False
) -> list[PointPool]:
    """Pools of ``pool`` random gaze points per shape (all points when fewer)."""
    from shapemetric.evaluate.readers.vr_gaze import read_vr_gaze

    shapes = read_vr_gaze(directory)
    if names is not None:
        shapes = [s for s in shapes if s.name in set(names)]
    pools = []
    with progress_bar(len(shapes), "gaze shapes", progress) as bar:
        for k, s in enumerate(shapes):
            shape = validate_shape(s.points, s.faces)
            rng = np.random.default_rng([seed, k])
            ids = np.sort(rng.choice(len(s.points), min(pool, len(s.points)), replace=False))
            raw = raw_features(shape, ids, settings)
            pools.append(PointPool(s.name, ids, raw, s.fixation_time[ids]))
            bar.update(1)
    return pools


def faust_pools(
    directory, settings: FeatureSettings, pool: int, seed: int, names=None, progress=False
) -> list[PointPool]:
    """Pools at the same ``pool`` template points on every FAUST shape named."""
    from shapemetric.evaluate.readers.faust import faust_shapes, read_faust_shape

    names = sorted(names) if names is not None else faust_shapes(directory)
    pools, template = [], None
    with progress_bar(len(names), "FAUST shapes", progress) as bar:
        for name in names:
            s = read_faust_shape(directory, name)
            if template is None:
                rng = np.random.default_rng(seed)
                count = min(pool, len(s.points))
                template = np.sort(rng.choice(len(s.points), count, replace=False))
            ids = s.points[template]
            raw = raw_features(validate_shape(s.vertices, s.faces), ids, settings)
            pools.append(PointPool(name, ids, raw))
            bar.update(1)
    return pools


def check_folder(path, what: str) -> Path:
    folder = Path(path)
    if not folder.is_dir():
        raise InvalidInputError(f"{folder}: no such folder ({what})")
    return folder
