"""One switch over every saliency method: the thesis' and the classic baselines."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.measures.gini import gini_index
from shapemetric.mesh.validate import Shape
from shapemetric.saliency.sparse_metric import SaliencyParameters, compute_saliency

#: name -> (what it is, reference)
METHODS = {
    "ours": "sparse metric-based saliency (Hu 2020, ch. 3)",
    "mc": "Gaussian-smoothed mean curvature (Meyer et al. 2002)",
    "ms": "multi-scale centre-surround mesh saliency (Lee et al. 2005)",
    "si": "spectral irregularity (Song et al. 2014)",
    "learned": "learned unified metric (Hu 2020, ch. 4); needs a trained model (--model)",
}


@dataclass(frozen=True)
class SaliencyMap:
    """A per-vertex map from any method.

    Attributes
    ----------
    values : (V,) float64 in [0, 1], one per input vertex, input order.
    method : str
    seconds : float, wall time of the computation.
    details : dict, JSON-ready numbers: ``SaliencyResult.summary`` for ``ours``; the same
        keys for a baseline, with ``n_samples`` and ``iterations`` None and ``timings`` holding
        ``total`` only.
    """

    values: np.ndarray
    method: str
    seconds: float
    details: dict = field(default_factory=dict)


def check_method(name: str) -> str:
    """Return ``name`` if it is a known method, else raise InvalidInputError."""
    if name not in METHODS:
        raise InvalidInputError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    return name


def saliency_map(
    shape: Shape,
    method: str = "ours",
    parameters: SaliencyParameters | None = None,
    progress: bool = False,
    model=None,
    points: int | None = None,
) -> SaliencyMap:
    """Compute the saliency of a validated shape with the named method.

    Parameters
    ----------
    shape : Shape
    method : one of ``METHODS``.
    parameters : SaliencyParameters, used by ``ours`` only (the baselines take their
        papers' settings).
    progress : bool, a progress bar on a terminal (``ours`` and ``learned``).
    model : ``learned.store.LearnedMetric``, needed by ``learned`` (``load_model(dir)``); its
        metric is built on draws of ``points`` vertices each (None: the model's
        ``draw_points``) in the model's number of sweeps, seeded by ``parameters.seed``.
    points : int or None, ``learned`` only (``ours`` takes ``parameters.n_samples``).
    """
    check_method(method)
    start = time.perf_counter()
    if method == "learned":
        return _learned(shape, parameters or SaliencyParameters(), model, points, start, progress)
    if method == "ours":
        result = compute_saliency(
            shape, parameters=parameters or SaliencyParameters(), progress=progress
        )
        return SaliencyMap(
            result.vertex_saliency, method, time.perf_counter() - start, result.summary()
        )
    if method == "mc":
        from shapemetric.saliency.mean_curvature import mean_curvature_saliency as baseline
    elif method == "ms":
        from shapemetric.saliency.multiscale_contrast import (
            multiscale_contrast_saliency as baseline,
        )
    else:
        from shapemetric.saliency.spectral_irregularity import (
            spectral_irregularity_saliency as baseline,
        )
    values = np.asarray(baseline(shape), dtype=np.float64)
    seconds = time.perf_counter() - start
    details = {
        "n_vertices": int(values.size),
        "n_samples": None,
        "gini": gini_index(values) if values.max() > 0 else 0.0,
        "iterations": None,
        "dropped_faces": shape.dropped_faces,
        "unreferenced_vertices": int(shape.unreferenced.sum()),
        "timings": {"total": seconds},
    }
    return SaliencyMap(values, method, seconds, details)


def _learned(
    shape: Shape,
    parameters: SaliencyParameters,
    model,
    points: int | None,
    start: float,
    progress: bool,
) -> SaliencyMap:
    if model is None:
        raise InvalidInputError("method 'learned' needs a trained model (--model MODEL_DIR)")
    result = model.saliency(shape, points, parameters.seed, progress=progress)
    values = result.values
    point_values = np.concatenate(result.point_values)
    seconds = time.perf_counter() - start
    details = {
        "n_vertices": int(values.size),
        "n_samples": int(result.ids[0].size),
        "draws": len(result.ids),
        "sweeps": result.sweeps,
        "gini": gini_index(values) if values.max() > 0 else 0.0,
        # over the principal eigenvectors of all draws together
        "point_gini": gini_index(point_values) if point_values.max() > 0 else 0.0,
        "iterations": None,
        "dropped_faces": shape.dropped_faces,
        "unreferenced_vertices": int(shape.unreferenced.sum()),
        "timings": {"total": seconds},
    }
    return SaliencyMap(values, "learned", seconds, details)
