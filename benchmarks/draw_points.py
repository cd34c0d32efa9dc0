"""Points a draw of the learned saliency, compared on training gaze shapes (exploratory).

Run from the repository root::

    python benchmarks/draw_points.py MODEL [OUT.json] [--points 4000,4000c,6667,10000]
        [--every 2] [--shapes N]

For every ``--every``-th training gaze shape (never a validation one), the raw inputs are
computed once on all its vertices; then, for each entry of ``--points``, the library's 2
sweeps of draws of that many points (``LearnedMetric.draws``), each draw's metric and
principal eigenvector, and the map of the first sweep and of both, carried at the model's
interpolation width and scored as ``evaluate saliency`` scores (peak AUC over blurs, LCC).
An entry ending in ``c`` scales each draw's pooled metric as a 500-point draw's would be
(by the mean largest entry of 500-point diagonal blocks, clipped at 1, ``model.block_scale``)
before the threshold: the training draws' scale, which the library's saliency now takes
(``store.SCALE_AS_TRAINING``); the entries without ``c`` are the metric as it is.
Eigenvectors are float64 (``metric_of``, ``principal_eigenpair``), as when the committed
outputs were computed; the library's saliency now takes the float32
``learned.store.draw_vector``, which agrees to 1e-5 in its test. Shapes already in OUT.json
are skipped, so a run cut off can be continued. Prints the means over the shapes done;
``OUT.md`` gets the table. OUT.json defaults to ``benchmarks/out/draw-points/draws.json``
(git-ignored): an exploratory run writes no result page.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
from pathlib import Path

import numpy as np

import pages
from machine import cpu_model

REPO = Path(__file__).resolve().parent.parent
GAZE = REPO / ".." / "shared" / "data" / "saliency" / "vr_gaze"
#: points of the training draws, whose metric scale the ``c`` entries reproduce
TRAINING_DRAW = 500


def score_shape(learned, record, specs: list[str]) -> dict:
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


def markdown(results: dict, specs: list[str], header: str) -> str:
    shapes = results["shapes"]
    lines = [
        "# Points a draw of the learned saliency, on training gaze shapes",
        "",
        header,
        "",
        *([results["note"], ""] if "note" in results else []),
        f"{len(shapes)} shapes: {', '.join(shapes)}. Width {results['width']}; "
        "peak AUC over blurs and LCC as `evaluate saliency`; seconds: every draw's metric and "
        "eigenvector of one shape, median over the shapes.",
        "",
        "| points a draw | sweeps | AUC | LCC | draws | s a shape |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for spec in specs:
        single = all(s[f"{spec}_draws"] == 1 for s in shapes.values())
        for sweeps in (1,) if single else (1, 2):
            key = f"{spec}x{sweeps}"
            auc = np.mean([s[key][0] for s in shapes.values()])
            corr = np.mean([s[key][1] for s in shapes.values()])
            share = 1 if single else sweeps / 2  # of the two sweeps' draws and seconds
            draws = int(np.median([s[f"{spec}_draws"] for s in shapes.values()]) * share)
            seconds = np.median([s[f"{spec}_s"] for s in shapes.values()]) * share
            label = f"{spec[:-1]} (scaled as 500)" if spec.endswith("c") else spec
            label += " (one draw of every vertex)" if single else ""
            lines.append(
                f"| {label} | {sweeps} | {auc:.3f} | {corr:.3f} | {draws} | {seconds:.0f} |"
            )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.learned.data import gaze_split
    from shapemetric.learned.store import load_model

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model", type=Path)
    parser.add_argument(
        "out",
        type=Path,
        nargs="?",
        default=pages.OUT / "draw-points" / "draws.json",
        help="results JSON, continued if it exists (default %(default)s)",
    )
    parser.add_argument("--points", default="4000,4000c,6667,10000")
    parser.add_argument("--every", type=int, default=2, help="every N-th training shape")
    parser.add_argument("--shapes", type=int, help="only the first N of those")
    parser.add_argument("--gaze", type=Path, default=GAZE)
    args = parser.parse_args(argv)
    specs = [s.strip() for s in args.points.split(",") if s.strip()]
    learned = load_model(args.model)
    records = read_vr_gaze(args.gaze)
    training, _ = gaze_split([r.name for r in records])
    names = training[:: args.every][: args.shapes]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    results = json.loads(args.out.read_text()) if args.out.exists() else {}
    results.setdefault("shapes", {})
    results.update(
        model=str(args.model),
        width=learned.interpolation_width,
        machine=cpu_model(),
        command="python benchmarks/draw_points.py " + " ".join(argv or sys.argv[1:]),
    )
    for record in records:
        if record.name not in names or record.name in results["shapes"]:
            continue
        results["shapes"][record.name] = score_shape(learned, record, specs)
        results["date"] = datetime.date.today().isoformat()
        args.out.write_text(json.dumps(results, indent=1) + "\n")
        print(f"scored {record.name}", file=sys.stderr)
    header = f"{results['date']}, {results['machine']}; command `{results['command']}`."
    args.out.with_suffix(".md").write_text(markdown(results, specs, header))
    print(markdown(results, specs, header))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
