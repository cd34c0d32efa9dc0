"""Spread draws of the learned saliency against the exact map, on training gaze shapes
(exploratory; writes no result page).

Run from the repository root::

    python benchmarks/spread_draws.py [MODEL] [OUT.json] [--specs 3000x2,4000x2,4000x3,8000x1]
        [--widths 0.005,0.01] [--every 4] [--shapes 6]

For every ``--every``-th training gaze shape (never a validation one; the first
``--shapes`` of them) the raw inputs of every vertex and the exact map (one draw of all
20,000 points, as the covering draws give it) are computed once and kept under
``benchmarks/out/spread-draws/`` (git-ignored); then for each ``POINTSxDRAWS`` of
``--specs`` the ``spread`` draws (``LearnedMetric.draws``, seed 0) take their inputs from
those rows (an input depends on its point alone), and the map of the first k draws is
carried at each width and scored: LCC with the exact map, AUC against the salient points and
LCC with the fixation times, as ``benchmarks/build_models.py`` scores. Shapes already in
OUT.json are skipped. Prints the means over the shapes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import pages

REPO = Path(__file__).resolve().parent.parent
GAZE = REPO / ".." / "shared" / "data" / "saliency" / "vr_gaze"
CACHE = pages.OUT / "spread-draws"


def _exact(learned, name: str, shape):
    """(candidates, raw inputs of every candidate, exact map), cached per shape."""
    from shapemetric.learned.features import raw_features
    from shapemetric.learned.store import _candidates

    path = CACHE / f"{name}.npz"
    if path.is_file():
        data = np.load(path)
        return data["candidates"], data["raw"], data["exact"]
    candidates = _candidates(shape)
    raw = raw_features(shape, candidates, learned.features)
    exact = learned.saliency(shape, points=len(candidates)).values
    CACHE.mkdir(parents=True, exist_ok=True)
    np.savez(path, candidates=candidates, raw=raw, exact=exact)
    return candidates, raw, exact


def score_shape(learned, record, specs, widths) -> dict:
    from shapemetric.learned.store import carry_draws, draw_vector
    from shapemetric.measures.maps import lcc
    from shapemetric.measures.roc import roc_auc
    from shapemetric.mesh.normalise import normalising_frame
    from shapemetric.mesh.validate import validate_shape

    shape = validate_shape(record.points, record.faces)
    candidates, raw, exact = _exact(learned, record.name, shape)
    points = normalising_frame(shape).apply(shape.vertices)
    row = {"exact": [1.0, roc_auc(exact, record.salient), lcc(exact, record.fixation_time)]}
    scale_as = learned.training_points if learned.scale_as_training else None
    for size, count in specs:
        chosen = learned.draws(shape, size, count, 0, layout="spread")
        vectors = []
        for ids in chosen:
            metric = learned._metric32(raw[np.searchsorted(candidates, ids)], scale_as)
            vectors.append(np.clip(draw_vector(metric), 0.0, None))
        for k in range(1, count + 1):
            for width in widths:
                values = carry_draws(points, chosen[:k], vectors[:k], width)
                row[f"{size}x{k} w{width:g}"] = [
                    lcc(values, exact),
                    roc_auc(values, record.salient),
                    lcc(values, record.fixation_time),
                ]
    return row


def main(argv=None) -> int:
    from shapemetric import models
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.learned.data import gaze_split
    from shapemetric.learned.store import load_model

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model", type=Path, nargs="?", help="default: the bundled model")
    parser.add_argument("out", type=Path, nargs="?", default=CACHE / "scores.json")
    parser.add_argument("--specs", default="3000x2,4000x2,4000x3,8000x1")
    parser.add_argument("--widths", default="0.005,0.01")
    parser.add_argument("--every", type=int, default=4)
    parser.add_argument("--shapes", type=int, default=6)
    parser.add_argument("--gaze", type=Path, default=GAZE)
    args = parser.parse_args(argv)
    specs = [tuple(int(v) for v in s.split("x")) for s in args.specs.split(",") if s]
    widths = [float(w) for w in args.widths.split(",") if w]
    learned = load_model(args.model or models.bundled("learned-metric"))
    records = read_vr_gaze(args.gaze)
    names = gaze_split([r.name for r in records])[0][:: args.every][: args.shapes]
    results = json.loads(args.out.read_text()) if args.out.exists() else {}
    for record in records:
        if record.name in names and record.name not in results:
            results[record.name] = score_shape(learned, record, specs, widths)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(results, indent=1) + "\n")
    done = [n for n in names if n in results]
    print(f"{len(done)} shapes: {', '.join(done)}; LCC with the exact map, AUC, LCC")
    for key in results[done[0]]:
        means = np.mean([results[n][key] for n in done], axis=0)
        print(f"{key}: " + " / ".join(f"{v:.3f}" for v in means))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
