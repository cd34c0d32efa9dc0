"""Correspondence accuracy by the Princeton protocol (Kim, Lipman & Funkhouser 2011, §7).

For a map from a target shape to a source shape and ground-truth point pairs
``(t_i on the target, s_i on the source)``, the error of point i is the **geodesic distance on
the source** (the shape the map lands on) between the predicted ``map[t_i]`` and the true
``s_i``, divided by the square root of the source's surface area. The cumulative curve gives,
for each threshold in [0, 0.25], the fraction of points with error at most the threshold; the
summary is the mean error and the mean curve over pairs. Kim et al. also score each map
against the ground truth's mirror image (an intrinsic method cannot tell a person from their
mirror image) and keep the better of the two: the ``symmetric`` entries here, where the data
have mirror ground truth, choose per pair the truth with the lower mean error.

Geodesic distances come from potpourri3d: the heat method (Crane et al. 2013) by default, one
distance field per vertex of one side of the pairs (the predicted or the true vertices,
whichever needs fewer new fields), cached for all pairs of one source; or exact polyhedral
geodesics (edge flips, Sharp & Crane 2020) pair by pair, for small sets and tests. On a FAUST
shape the heat method is within 1.3 % of the exact distance (median; 100 random pairs) and
symmetric to 0.7 % (median; 3.4 % at the 95th percentile).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.files import atomic_path
from shapemetric.mesh.area import surface_area

#: largest normalised error on the cumulative curve (Kim et al. 2011 plot up to 0.25)
MAX_THRESHOLD = 0.25
#: thresholds of the cumulative curve: 0, 0.0025, ..., 0.25
THRESHOLDS = np.linspace(0.0, MAX_THRESHOLD, 101)
GEODESIC_METHODS = ("heat", "exact")


class GeodesicDistances:
    """Geodesic distances between vertex pairs of one triangle mesh (potpourri3d).

    ``method="heat"``: heat-method distance fields (float32, n values each), cached by source
    vertex; ``between(a, b)`` takes the fields of whichever side needs fewer new ones (the
    heat method is symmetric only approximately, see the module notes). ``method="exact"``:
    shortest polyhedral paths by edge flips, one per distinct pair, cached.
    """

    def __init__(self, vertices, faces, method: str = "heat"):
        import potpourri3d as pp3d

        if method not in GEODESIC_METHODS:
            raise InvalidInputError(
                f"geodesic method should be one of {', '.join(GEODESIC_METHODS)}, got {method!r}"
            )
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        if self.faces.ndim != 2 or self.faces.shape[1] != 3 or len(self.faces) == 0:
            raise InvalidInputError("geodesic distances need a triangle mesh (F, 3)")
        self.method = method
        self.n = len(self.vertices)
        if method == "heat":
            self._solver = pp3d.MeshHeatMethodDistanceSolver(self.vertices, self.faces)
        else:
            self._solver = pp3d.EdgeFlipGeodesicSolver(self.vertices, self.faces)
        self._cache: dict = {}

    def _field(self, vertex: int) -> np.ndarray:
        field = self._cache.get(vertex)
        if field is None:
            field = np.asarray(self._solver.compute_distance(int(vertex)), dtype=np.float32)
            self._cache[vertex] = field
        return field

    def _path_length(self, a: int, b: int) -> float:
        key = (min(a, b), max(a, b))
        length = self._cache.get(key)
        if length is None:
            path = np.asarray(self._solver.find_geodesic_path(int(key[0]), int(key[1])))
            length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            self._cache[key] = length
        return length

    def between(self, a, b) -> np.ndarray:
        """(P,) float64 distances between vertices ``a[i]`` and ``b[i]``; 0 where equal."""
        a = np.asarray(a, dtype=np.int64)
        b = np.asarray(b, dtype=np.int64)
        if a.shape != b.shape or a.ndim != 1:
            raise InvalidInputError(
                f"vertex lists should be (P,) and equal, are {a.shape}, {b.shape}"
            )
        for ids in (a, b):
            if ids.size and (ids.min() < 0 or ids.max() >= self.n):
                raise InvalidInputError(f"vertex ids should lie in [0, {self.n})")
        distances = np.zeros(len(a))
        differ = np.flatnonzero(a != b)
        if self.method == "exact":
            for i in differ:
                distances[i] = self._path_length(a[i], b[i])
            return distances
        if self._new_fields(a[differ]) < self._new_fields(b[differ]):
            a, b = b, a  # fields from the side that needs fewer new ones
        order = differ[np.argsort(b[differ], kind="stable")]
        for chunk in np.split(order, np.flatnonzero(np.diff(b[order])) + 1):
            if chunk.size:
                distances[chunk] = self._field(b[chunk[0]])[a[chunk]]
        return distances

    def _new_fields(self, vertices: np.ndarray) -> int:
        return sum(int(v) not in self._cache for v in np.unique(vertices))


@dataclass(frozen=True)
class MatchingCase:
    """One predicted map with its ground truth.

    Attributes
    ----------
    source, target : str
        Names.
    predicted : (n_target,) int
        Source vertex predicted for each target vertex.
    target_points, source_points : (P,) int
        Ground truth: target vertex ``target_points[i]`` corresponds to source vertex
        ``source_points[i]``.
    symmetric_source_points : (P,) int or None
        The source vertex of each point's mirror image, for the symmetric score.
    seconds : float or None
        Time the prediction took, reported as given.
    """

    source: str
    target: str
    predicted: np.ndarray
    target_points: np.ndarray
    source_points: np.ndarray
    symmetric_source_points: np.ndarray | None = None
    seconds: float | None = None


def _ids(values, n: int, what: str) -> np.ndarray:
    values = np.asarray(values)
    if values.ndim != 1 or not np.issubdtype(values.dtype, np.integer):
        raise InvalidInputError(f"{what} should be a (P,) integer array")
    if values.size and (values.min() < 0 or values.max() >= n):
        raise InvalidInputError(f"{what} should hold vertex ids in [0, {n})")
    return values.astype(np.int64)


def geodesic_errors(
    predicted, target_points, source_points, distances: GeodesicDistances, area: float
) -> np.ndarray:
    """(P,) errors ``d_source(predicted[t_i], s_i) / sqrt(area)`` (dimensionless)."""
    predicted = np.asarray(predicted)
    target_points = _ids(target_points, len(predicted), "target points")
    source_points = _ids(source_points, distances.n, "source points")
    if len(target_points) != len(source_points):
        raise InvalidInputError(
            f"{len(target_points)} target points but {len(source_points)} source points"
        )
    if not area > 0:
        raise InvalidInputError(f"the source's area should be > 0, got {area}")
    mapped = _ids(predicted, distances.n, "the predicted map")[target_points]
    return distances.between(mapped, source_points) / np.sqrt(area)


def cumulative_curve(errors, thresholds=THRESHOLDS) -> np.ndarray:
    """(T,) fraction of ``errors`` at most each threshold (non-decreasing, in [0, 1])."""
    errors = np.sort(np.asarray(errors, dtype=np.float64).ravel())
    if errors.size == 0:
        raise InvalidInputError("no errors to summarise")
    return np.searchsorted(errors, np.asarray(thresholds), side="right") / errors.size


def _curve_area(curve: np.ndarray, thresholds: np.ndarray) -> float:
    """Area under a cumulative curve over the thresholds' span, in [0, 1] (trapezoids)."""
    widths = np.diff(thresholds)
    return float(((curve[1:] + curve[:-1]) / 2) @ widths / (thresholds[-1] - thresholds[0]))


def _scores(errors: np.ndarray, thresholds) -> dict:
    curve = cumulative_curve(errors, thresholds)
    return {
        "mean_error": float(errors.mean()),
        "median_error": float(np.median(errors)),
        "curve_area": _curve_area(curve, thresholds),
        "curve": [round(float(c), 6) for c in curve],
    }


def evaluate_case(
    case: MatchingCase, distances: GeodesicDistances, area: float, thresholds=THRESHOLDS
) -> dict:
    """Scores of one case: mean/median error, curve, and the symmetric variant (JSON-able)."""
    thresholds = np.asarray(thresholds, dtype=np.float64)
    errors = geodesic_errors(
        case.predicted, case.target_points, case.source_points, distances, area
    )
    result = {"source": case.source, "target": case.target, "points": int(len(errors))}
    result.update(_scores(errors, thresholds))
    if case.symmetric_source_points is not None:
        mirrored = geodesic_errors(
            case.predicted, case.target_points, case.symmetric_source_points, distances, area
        )
        flipped = bool(mirrored.mean() < errors.mean())
        result["symmetric"] = {
            "flipped": flipped,
            **_scores(mirrored if flipped else errors, thresholds),
        }
    if case.seconds is not None:
        result["seconds"] = float(case.seconds)
    return result


def summarise(pair_results: list[dict], thresholds=THRESHOLDS) -> dict:
    """Mean over pairs of the per-pair scores (``evaluate_case`` outputs), JSON-able."""
    if not pair_results:
        raise InvalidInputError("no pairs to summarise")
    thresholds = np.asarray(thresholds, dtype=np.float64)

    def block(items: list[dict]) -> dict:
        errors = np.array([r["mean_error"] for r in items])
        curve = np.mean([r["curve"] for r in items], axis=0)
        return {
            "mean_error": float(errors.mean()),
            "median_pair_error": float(np.median(errors)),
            "worst_pair_error": float(errors.max()),
            "curve_area": _curve_area(curve, thresholds),
            "curve": [round(float(c), 6) for c in curve],
        }

    summary = {"pairs": len(pair_results), **block(pair_results)}
    symmetric = [r["symmetric"] for r in pair_results if "symmetric" in r]
    if len(symmetric) == len(pair_results):
        summary["symmetric"] = {
            "flipped_pairs": int(sum(s["flipped"] for s in symmetric)),
            **block(symmetric),
        }
    times = [r["seconds"] for r in pair_results if "seconds" in r]
    if times:
        summary["seconds_per_pair"] = float(np.mean(times))
    return summary


def evaluate_pairs(
    cases,
    meshes,
    thresholds=THRESHOLDS,
    method: str = "heat",
) -> dict:
    """Score every case; ``{"thresholds", "pairs": [...], "summary": {...}}``, JSON-able.

    Parameters
    ----------
    cases : iterable of MatchingCase
    meshes : mapping or callable
        ``meshes[name]`` or ``meshes(name)``: the source's ``(vertices, faces)``.
    thresholds : (T,) float
        Of the cumulative curves; default 0..0.25 in 101 steps.
    method : "heat" or "exact"
        Geodesic distances (``GeodesicDistances``).

    Notes
    -----
    Cases are scored grouped by source, so each source's distance fields are computed once
    and then dropped; the output keeps the input order.
    """
    cases = list(cases)
    if not cases:
        raise InvalidInputError("no pairs to evaluate")
    thresholds = np.asarray(thresholds, dtype=np.float64)
    if thresholds.ndim != 1 or thresholds.size < 2 or np.any(np.diff(thresholds) <= 0):
        raise InvalidInputError("thresholds should be an increasing (T,) array, T >= 2")
    lookup = meshes if callable(meshes) else meshes.__getitem__
    results: list[dict | None] = [None] * len(cases)
    for source in dict.fromkeys(c.source for c in cases):
        vertices, faces = lookup(source)
        distances = GeodesicDistances(vertices, faces, method)
        area = surface_area(vertices, faces)
        for i, case in enumerate(cases):
            if case.source == source:
                results[i] = evaluate_case(case, distances, area, thresholds)
    return {
        "protocol": "Kim et al. 2011: geodesic error on the source / sqrt(source area)",
        "geodesics": method,
        "thresholds": [round(float(t), 6) for t in thresholds],
        "pairs": results,
        "summary": summarise(results, thresholds),
    }


def write_json(results: dict, path: str | os.PathLike) -> Path:
    """Write ``results`` as indented JSON, atomically."""
    path = Path(path)
    with atomic_path(path) as temporary:
        temporary.write_text(json.dumps(results, indent=1) + "\n")
    return path


def markdown_table(summaries: dict[str, dict]) -> str:
    """A markdown table of ``{label: summary}`` (``summarise`` outputs), one row per label."""
    lines = [
        "| Method | Pairs | Mean error | Median pair | Worst pair | Curve area | "
        "Mean error, symmetric | Mirrored pairs |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for label, s in summaries.items():
        sym = s.get("symmetric")
        lines.append(
            f"| {label} | {s['pairs']} | {s['mean_error']:.4f} | {s['median_pair_error']:.4f} | "
            f"{s['worst_pair_error']:.4f} | {s['curve_area']:.3f} | "
            + (f"{sym['mean_error']:.4f} | {sym['flipped_pairs']} |" if sym else "- | - |")
        )
    return "\n".join(lines) + "\n"


def write_markdown(summaries: dict[str, dict], path: str | os.PathLike, title: str = "") -> Path:
    """Write ``markdown_table(summaries)`` (under ``# title`` if given), atomically."""
    path = Path(path)
    text = (f"# {title}\n\n" if title else "") + markdown_table(summaries)
    with atomic_path(path) as temporary:
        temporary.write_text(text)
    return path


def write_curve_plot(
    curves: dict[str, dict], path: str | os.PathLike, thresholds=THRESHOLDS, title: str = ""
) -> Path:
    """PNG of cumulative curves ``{label: summary or {"curve": [...]}}``, atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for label, item in curves.items():
        curve = np.asarray(item["curve"], dtype=np.float64)
        if curve.shape != np.shape(thresholds):
            plt.close(fig)
            raise InvalidInputError(
                f"{label}: the curve has {curve.size} values, not {len(thresholds)}"
            )
        ax.plot(thresholds, curve, label=label)
    ax.set_xlim(0, float(np.max(thresholds)))
    ax.set_ylim(0, 1.01)
    ax.set_xlabel("geodesic error / sqrt(area)")
    ax.set_ylabel("fraction of correspondences")
    ax.set_title(title or "Cumulative geodesic error (Kim et al. 2011)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    try:
        with atomic_path(path) as temporary:
            fig.savefig(temporary, dpi=120)
    finally:
        plt.close(fig)
    return path


def evaluate_faust(
    directory: str | os.PathLike,
    pairs: list[tuple[str, str]],
    m: int = 30,
    method: str = "heat",
    progress: bool = False,
    embed=None,
    orientation: bool = True,
    extra=None,
    extra_weight: float | None = None,
    options: dict | None = None,
) -> dict:
    """Match every (source, target) pair of a FAUST folder and score it by the Princeton
    protocol, also against the mirror truth where the data have it; `evaluate_pairs`'s dict.

    With ``embed`` None, each pair is matched as ``shapemetric match`` matches it
    (``matching.meshes.match_meshes`` with ``m`` eigenfunctions; about 2 s a pair on a 2-core
    CPU). ``embed(shape) -> Embedding`` (a validated ``mesh.Shape``) gives each shape's
    embedding instead (a learned metric's alone), matched by ``correspond.match``.
    ``orientation``: the matcher also gets the surfaces, to tell maps from their mirror
    images; False for intrinsic matching only. ``extra(shape) -> Embedding``: a second
    embedding (a learned metric's), in which each map is refined beside the first with weight
    ``extra_weight`` (None for ``joint.DEFAULT_WEIGHT``). Each shape is read, and embedded by
    ``embed`` and ``extra``, once. ``options``: more keywords of ``match_meshes`` (a learned
    metric: ``learned``, ``learned_only``, ``theta``, ...), with ``embed`` None.
    """
    import time

    from shapemetric.datasets.faust import ground_truth_points, read_faust_shape
    from shapemetric.matching.correspond import match
    from shapemetric.matching.joint import DEFAULT_WEIGHT
    from shapemetric.matching.meshes import match_meshes
    from shapemetric.matching.orientation import surface
    from shapemetric.mesh.validate import validate_shape
    from shapemetric.progress import progress_bar

    weight = DEFAULT_WEIGHT if extra_weight is None else extra_weight
    shapes, embeddings, surfaces, extras, cases = {}, {}, {}, {}, []
    by_vertices = {}  # a matched piece's vertices -> its second embedding

    def second(vertices, faces):
        key = vertices.tobytes()
        if key not in by_vertices:
            by_vertices[key] = extra(validate_shape(vertices, faces))
        return by_vertices[key]

    def spectral(source, target):
        return match_meshes(
            shapes[source].vertices,
            shapes[source].faces,
            shapes[target].vertices,
            shapes[target].faces,
            m=m,
            oriented=orientation,
            second=None if extra is None else second,
            **{"second_weight": weight, **(options or {})},
        ).map

    with progress_bar(len(pairs), "pairs", progress, unit="pair") as bar:
        for source, target in pairs:
            for name in (source, target):
                if name not in shapes:
                    shapes[name] = read_faust_shape(directory, name)
                    if embed is None:
                        continue
                    shape = validate_shape(shapes[name].vertices, shapes[name].faces)
                    embeddings[name] = embed(shape)
                    if extra is not None:
                        extras[name] = extra(shape)
                    if orientation:
                        surfaces[name] = surface(shape.vertices, shape.faces)
            started = time.perf_counter()
            if embed is None:
                predicted = spectral(source, target)
            else:
                options = {}
                if orientation:
                    options = {
                        "source_surface": surfaces[source],
                        "target_surface": surfaces[target],
                    }
                if extra is not None:
                    options["source_extra"] = extras[source]
                    options["target_extra"] = extras[target]
                    options["extra_weight"] = weight
                predicted = match(
                    embeddings[source], embeddings[target], intrinsic=not orientation, **options
                )
            seconds = time.perf_counter() - started
            target_points, source_points = ground_truth_points(shapes[source], shapes[target])
            mirror = None  # the mirror truth, where the data set has it (FAUST: .sym.vts)
            if shapes[source].symmetric_points is not None:
                mirror = ground_truth_points(shapes[source], shapes[target], symmetric=True)[1]
            cases.append(
                MatchingCase(
                    source, target, predicted, target_points, source_points, mirror, seconds
                )
            )
            bar.update(1)
    return evaluate_pairs(
        cases, lambda name: (shapes[name].vertices, shapes[name].faces), method=method
    )
