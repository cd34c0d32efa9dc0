"""One switch over every saliency method: the thesis' and the classic baselines."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.measures.gini import gini_index
from shapemetric.mesh.fragments import main_surface
from shapemetric.mesh.validate import Shape
from shapemetric.saliency.parameters import SaliencyParameters, check_method
from shapemetric.saliency.sparse_metric import compute_saliency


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


def saliency_map(
    shape: Shape,
    method: str = "ours",
    parameters: SaliencyParameters | None = None,
    progress: bool = False,
    model=None,
    points: int | None = None,
    memory_limit: float | None = None,
) -> SaliencyMap:
    """Compute the saliency of a validated shape with the named method.

    Parameters
    ----------
    shape : Shape
    method : one of ``METHODS``.
    parameters : SaliencyParameters, used by ``ours`` only (the baselines take their
        papers' settings).
    progress : bool, a progress bar on a terminal (``ours`` and ``learned``).

    Stray far fragments and outlier points are left out of the computation and take the value
    of their nearest kept vertex (``mesh.fragments``); ``details["warnings"]`` says what was
    found (fragments and their area share, dropped faces, a near-constant map).
    model : ``learned.store.LearnedMetric``, needed by ``learned`` (``load_model(dir)``); its
        metric is built on draws of ``points`` vertices each (None: the model's
        ``draw_points``) in the model's number of sweeps, seeded by ``parameters.seed``.
    points : int or None, ``learned`` only (``ours`` takes ``parameters.n_samples``).
    memory_limit : float or None, ``learned`` only: megabytes the process may hold; work that
        would need more is refused before it starts (``learned.budget``).
    """
    check_method(method)
    main = main_surface(shape)
    found = _compute(main.shape, method, parameters, progress, model, points, memory_limit)
    values = main.extend(found.values, shape.vertices)
    details = dict(found.details)
    details["n_vertices"] = int(values.size)
    details["warnings"] = map_warnings(shape, values) + main.warnings()
    details["stray_fragments"] = main.stray_parts
    details["stray_area_share"] = main.stray_share
    return SaliencyMap(values, method, found.seconds, details)


#: a map whose standard deviation is below this share of its largest value is near-constant
NEAR_CONSTANT = 0.01


def map_warnings(shape: Shape, values: np.ndarray) -> list[str]:
    """What is degenerate about an input or its map, in words (the JSON's ``warnings``).

    Raises
    ------
    InvalidInputError
        A map with no meaning at all: NaN values, or zero everywhere.
    """
    if not np.all(np.isfinite(values)):
        raise InvalidInputError("the saliency map is not finite: nothing meaningful computed")
    top = float(np.max(np.abs(values))) if values.size else 0.0
    if top == 0.0:
        raise InvalidInputError("the saliency map is zero everywhere: nothing meaningful computed")
    found = []
    if float(np.std(values)) < NEAR_CONSTANT * top:
        found.append(
            f"near-constant map (standard deviation {np.std(values) / top:.2g} of its maximum): "
            "check the input for far outliers or a flat shape"
        )
    if shape.dropped_faces:
        found.append(
            f"{shape.dropped_faces} degenerate face(s) dropped (zero area or a repeated vertex)"
        )
    if shape.unreferenced.any():
        found.append(f"{int(shape.unreferenced.sum())} vertices used by no face")
    return found


def _compute(
    shape: Shape,
    method: str,
    parameters: SaliencyParameters | None,
    progress: bool,
    model,
    points: int | None,
    memory_limit: float | None = None,
) -> SaliencyMap:
    start = time.perf_counter()
    if method == "learned":
        return _learned(
            shape, parameters or SaliencyParameters(), model, points, start, progress, memory_limit
        )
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
    memory_limit: float | None = None,
) -> SaliencyMap:
    if model is None:
        raise InvalidInputError("method 'learned' needs a trained model (--model MODEL_DIR)")
    result = model.saliency(
        shape, points, parameters.seed, progress=progress, memory_limit=memory_limit
    )
    values = result.values
    point_values = np.concatenate(result.point_values)
    seconds = time.perf_counter() - start
    details = {
        "n_vertices": int(values.size),
        "n_samples": int(result.ids[0].size),
        "draws": len(result.ids),
        "sweeps": result.sweeps,
        "up": result.up,  # the up axis the inputs were computed with (--up auto: its pick)
        "gini": gini_index(values) if values.max() > 0 else 0.0,
        # over the principal eigenvectors of all draws together
        "point_gini": gini_index(point_values) if point_values.max() > 0 else 0.0,
        "iterations": None,
        "dropped_faces": shape.dropped_faces,
        "unreferenced_vertices": int(shape.unreferenced.sum()),
        "timings": {"total": seconds},
    }
    return SaliencyMap(values, "learned", seconds, details)
