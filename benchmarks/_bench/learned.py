"""The learned metric's steps that more than one script takes (part of the helper ``_bench``).

The shared data's folders, the reported model's folder, a model's weight digest, its last
validation rows, the saliency report on the validation gaze shapes, the choice of theta and
weight on FAUST pairs of training people (``select_theta_weight``), the untrained control, and the
scores of inference settings on a training gaze shape (``score_draws``).
"""

from __future__ import annotations

import csv
import os
import sys
import time
from pathlib import Path

import numpy as np

from shapemetric.matching.embedding import DEFAULT_DIMENSION

from . import pages

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO / ".." / "shared" / "data"
GAZE = SHARED / "saliency" / "vr_gaze"
FAUST = SHARED / "correspondence" / "bcicp" / "Dataset" / "FAUST"
#: the model ``make learned-report`` trains and reports (git-ignored)
MODEL = pages.PAGES["learned-metric"].out / "model"
CACHE = Path(os.environ.get("SHAPEMETRIC_CACHE", Path.home() / ".cache" / "shapemetric"))
#: embedding size of every matching run
M = DEFAULT_DIMENSION
#: theta of A = (1 - theta) C + theta S tried on training people's pairs (the thesis: 0.1)
THETAS = (0.001, 0.003, 0.01, 0.03, 0.1)
#: weights of the learned embeddings beside the spectral ones tried there
WEIGHTS = (0.5, 1.0, 2.0)
#: every N-th training-people pair of test_pairs.txt is used to choose theta
THETA_PAIRS_EVERY = 16
#: points of the training draws, whose metric scale the "c" settings of ``score_draws``
#: reproduce
TRAINING_DRAW = 500


def model_fingerprint(model: Path) -> str:
    """A digest of the model's weights, so that a report never mixes two models' sections."""
    import hashlib

    import torch

    state = torch.load(model / "model.pt", map_location="cpu", weights_only=True)
    digest = hashlib.sha256()
    for name in sorted(state):
        digest.update(name.encode())
        digest.update(state[name].detach().contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


def last_validation(model: Path) -> dict:
    """The mean of the last three validation rows of ``losses.csv`` (fitting, Gini), and the
    last threshold and training seconds."""
    with open(model / "losses.csv") as handle:
        rows = [r for r in csv.DictReader(handle) if r["validation_fitting"]]
    last = rows[-3:]
    return {
        "validation_fitting": float(np.mean([float(r["validation_fitting"]) for r in last])),
        "validation_gini": float(np.mean([float(r["validation_gini"]) for r in last])),
        "threshold": float(last[-1]["threshold"]),
        "seconds": float(rows[-1]["seconds"]),
    }


def saliency_report(
    model: Path, out: Path, name: str = "saliency_validation", methods=("learned", "ours")
) -> dict:
    """The methods on the validation gaze shapes, as ``evaluate saliency --split validation``
    scores them; its outputs go to ``out/name``; the mean scores of each method."""
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.evaluate.saliency_benchmark import evaluate_dataset, write_report
    from shapemetric.learned.data import gaze_split
    from shapemetric.learned.store import load_model

    shapes = read_vr_gaze(GAZE)
    validation = set(gaze_split([s.name for s in shapes])[1])
    shapes = [s for s in shapes if s.name in validation]
    learned = load_model(model) if "learned" in methods else None
    results = evaluate_dataset(shapes, list(methods), "vr-gaze", model=learned)
    results["split"] = "validation"
    folder = out / name
    folder.mkdir(parents=True, exist_ok=True)
    write_report(results, folder)
    return {name: method["mean"] for name, method in results["methods"].items()}


def pairs_of(people: str) -> list[tuple[str, str]]:
    """The ``test_pairs.txt`` pairs whose two shapes are both of ``people`` ("training" 0-6 or
    "held-out" 7-9, ``learned.data.faust_split``), in file order."""
    from shapemetric.datasets.faust import read_pairs
    from shapemetric.learned.data import faust_split

    pairs = read_pairs(FAUST)
    training, held_out = faust_split(sorted({name for pair in pairs for name in pair}))
    group = set(training if people == "training" else held_out)
    return [p for p in pairs if p[0] in group and p[1] in group]


def select_theta_weight(
    model: Path | None, thetas=THETAS, every: int = THETA_PAIRS_EVERY, weights=WEIGHTS
) -> dict:
    """theta and the second embeddings' weight, chosen on FAUST pairs of training people 0-6.

    Every ``every``-th ``test_pairs.txt`` pair whose two shapes are both of
    training people. Per pair: the spectral map (orientation test on); the same map after
    the joint rounds with weight 0 (more ZoomOut, nothing learned); then, for each of
    ``thetas``, the spectral map refined beside the second embeddings with each of
    ``weights`` (``matching.joint``), and with a model also those embeddings alone through
    the matcher. The second embeddings are ``model``'s, or with ``model`` None those of the
    untrained control (``untrained``). A shape's metric is computed once for all theta.
    Held-out people are never looked at here.
    """
    from shapemetric.datasets.faust import ground_truth_points, read_faust_shape
    from shapemetric.evaluate.matching import MatchingCase, evaluate_pairs, summarise
    from shapemetric.learned.embedding import learned_embedding
    from shapemetric.learned.store import load_model
    from shapemetric.matching.correspond import match
    from shapemetric.matching.embedding import mesh_embedding
    from shapemetric.matching.joint import joint_refine
    from shapemetric.matching.orientation import surface
    from shapemetric.mesh.validate import validate_shape

    started = time.perf_counter()
    pairs = pairs_of("training")[::every]
    learned = None if model is None else load_model(model)
    shapes, spectral, surfaces, embeddings = {}, {}, {}, {}
    for name in dict.fromkeys(n for pair in pairs for n in pair):
        shapes[name] = read_faust_shape(FAUST, name)
        shape = validate_shape(shapes[name].vertices, shapes[name].faces)
        spectral[name] = mesh_embedding(shape.vertices, shape.faces, m=M)
        surfaces[name] = surface(shape.vertices, shape.faces)
        metric = full_metric(learned, shape)
        for theta in thetas:
            embeddings[name, theta] = learned_embedding(shape, learned, theta, metric=metric)
        print(f"embedded {name}", file=sys.stderr)
    # (theta, weight): theta 0 is spectral; weight None the second embeddings alone
    maps: dict[tuple, list] = {}
    for a, b in pairs:
        oriented = {"source_surface": surfaces[a], "target_surface": surfaces[b]}
        base = match(spectral[a], spectral[b], **oriented)
        maps.setdefault((0.0, None), []).append(base)
        control = joint_refine(spectral[a], spectral[b], base, spectral[a], spectral[b], 0.0)
        maps.setdefault((0.0, 0.0), []).append(control)
        for theta in thetas:
            source, target = embeddings[a, theta], embeddings[b, theta]
            if learned is not None:
                maps.setdefault((theta, None), []).append(match(source, target, **oriented))
            for weight in weights:
                refined = joint_refine(spectral[a], spectral[b], base, source, target, weight)
                maps.setdefault((theta, weight), []).append(refined)
        print(f"matched {a} {b}", file=sys.stderr)
    cases = []
    for predicted in maps.values():
        for (a, b), p2p in zip(pairs, predicted, strict=True):
            target_points, source_points = ground_truth_points(shapes[a], shapes[b])
            mirror = ground_truth_points(shapes[a], shapes[b], symmetric=True)[1]
            cases.append(MatchingCase(a, b, p2p, target_points, source_points, mirror))
    scored = evaluate_pairs(cases, lambda n: (shapes[n].vertices, shapes[n].faces))["pairs"]
    rows = []
    for i, (theta, weight) in enumerate(maps):
        s = summarise(scored[i * len(pairs) : (i + 1) * len(pairs)])
        rows.append(
            {
                "theta": theta,
                "weight": weight,
                "mean_error": s["mean_error"],
                "mirror_allowed_mean_error": s["symmetric"]["mean_error"],
                "flipped_pairs": s["symmetric"]["flipped_pairs"],
            }
        )
        print(f"theta {theta:g}, weight {weight}: {s['mean_error']:.4f}", file=sys.stderr)
    joint = min((r for r in rows if r["theta"] > 0 and r["weight"]), key=_error)
    chosen = {
        "pairs": [list(p) for p in pairs],
        "rows": rows,
        "chosen": {"theta": joint["theta"], "weight": joint["weight"]},
        "seconds": time.perf_counter() - started,
    }
    if learned is not None:
        alone = min((r for r in rows if r["theta"] > 0 and r["weight"] is None), key=_error)
        chosen["chosen_alone"] = {"theta": alone["theta"]}
    return chosen


def full_metric(learned, shape) -> np.ndarray:
    """(n, n) metric over every vertex: ``learned``'s, or with ``learned`` None the untrained
    control's, all zeros (S = 1 off the diagonal, balanced as usual)."""
    n = len(shape.vertices)
    return np.zeros((n, n)) if learned is None else learned.metric_at(shape, np.arange(n))


def untrained(theta: float):
    """shape -> the untrained control's embeddings (``full_metric`` with no model)."""
    from shapemetric.learned.embedding import learned_embedding

    def embed(shape):
        return learned_embedding(shape, None, theta, metric=full_metric(None, shape))

    return embed


def _error(row: dict) -> float:
    return row["mean_error"]


def score_draws(learned, record, specs: list[str]) -> dict:
    """Inference settings of the learned saliency scored on one gaze shape (``record``).

    The raw inputs are computed once on all the shape's vertices; then, for each entry of
    ``specs`` (points a draw, "c" at the end for each draw's pooled metric scaled as a
    ``TRAINING_DRAW``-point draw's, ``store.SCALE_AS_TRAINING``), the library's 2 sweeps of
    draws of that many points (``LearnedMetric.draws``, layout "cover"), each draw's metric
    and principal eigenvector (float64), and the map of the first sweep and of both, carried
    at the model's interpolation width and scored as ``evaluate saliency`` scores: the row
    holds ``{spec}x{sweeps}`` = [peak AUC over blurs, LCC], ``{spec}_s`` (seconds of both
    sweeps' metrics and eigenvectors), ``{spec}_draws``, ``vertices`` and ``raw_s``."""
    from shapemetric.evaluate.saliency_benchmark import BLUR_SCALES
    from shapemetric.learned.features import raw_features
    from shapemetric.learned.store import _candidates, carry_draws
    from shapemetric.measures.maps import auc_blur_curves, lcc
    from shapemetric.mesh.normalise import normalising_frame
    from shapemetric.mesh.validate import validate_shape
    from shapemetric.metric.truncated_power import principal_eigenpair

    shape = validate_shape(record.points, record.faces)
    candidates = _candidates(shape)
    started = time.perf_counter()
    raw = raw_features(shape, candidates, learned.features)
    row = {"vertices": int(len(candidates)), "raw_s": time.perf_counter() - started}
    points = normalising_frame(shape).apply(shape.vertices)
    salient = np.asarray(record.salient, dtype=bool)
    for spec in specs:
        size = int(spec.rstrip("c"))
        chosen = learned.draws(shape, size, 2, 0, layout="cover")
        started = time.perf_counter()
        vectors = []
        for ids in chosen:
            draw = raw[np.searchsorted(candidates, ids)]
            metric = learned.metric_of(draw, TRAINING_DRAW if spec.endswith("c") else None)
            vectors.append(np.clip(principal_eigenpair(metric).vector, 0.0, None))
        row[f"{spec}_s"] = time.perf_counter() - started
        row[f"{spec}_draws"] = len(chosen)
        per_sweep = len(chosen) // 2 if len(chosen) > 1 else 1
        for sweeps in (1, 2):
            k = per_sweep * sweeps if len(chosen) > 1 else 1
            values = carry_draws(points, chosen[:k], vectors[:k], learned.interpolation_width)
            curve = auc_blur_curves(points, values[:, None], salient, np.asarray(BLUR_SCALES))[0]
            row[f"{spec}x{sweeps}"] = [float(curve.peak_auc), lcc(values, record.fixation_time)]
    return row
