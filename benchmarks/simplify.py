"""Saliency-weighted simplification on the VR gaze shapes: do the places people look at keep
their detail, and at what cost to the rest of the surface?

Run from the repository root (``make simplify-report``)::

    python benchmarks/simplify.py [--data ../shared/data/saliency/vr_gaze] [--page-only]

Every gaze shape with a mesh (19) is simplified to ``SHARE`` (10 %) of its faces by
``shapemetric.saliency.simplify_shape``, once with no saliency (plain quadric-error
decimation) and once with each map (chapter 3 ``ours``, Lee et al.'s ``ms``, mean curvature
``mc``, the bundled ``learned`` metric), each at its published settings and Lee et al.'s
weights (lambda 100 at or above the 30th percentile): nothing is tuned on these shapes.
fast-simplification's decimator at the same face count is a reference for the plain one.

Measured, in units of each shape's bounding-box diagonal:

- **gaze points**: the mean distance from the points people looked at to the simplified
  surface. Those points are the set's own ``salient_binary`` (its most-fixated points, about
  5 % of each shape), taken from the gaze data alone, never from a saliency map;
- **mean**: the two-sided mean surface distance, half the mean distance from 20,000
  area-weighted samples of the input to the simplified surface plus half the same the other
  way round;
- **Hausdorff**: the larger of the two largest distances (over those samples and the vertices).

The headline ratio of a map against plain decimation is the geometric mean over shapes of the
per-shape ratios (each shape counts once, whatever its scale of error); the targets are
<= 0.8 at the gaze points and <= 1.3 for the mean and Hausdorff distances. The bundled
learned metric was trained on 34 of the 42 gaze shapes (``learned.data.gaze_split``), so its
row is given over all meshes and over the validation shapes alone. Raw per-shape numbers go to
``benchmarks/out/simplify/``; the page is ``docs/results/simplify.md`` (``--page-only``
re-renders it from its JSON).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from _bench import pages
from shapemetric import validate_shape
from shapemetric.datasets.vr_gaze import read_vr_gaze
from shapemetric.mesh.closest import point_surface_distances
from shapemetric.mesh.sampling import sample_surface
from shapemetric.saliency.parameters import ALPHA_PERCENTILE, AMPLIFICATION, METHODS
from shapemetric.saliency.simplify import face_target, simplify_shape

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["simplify"]
DATA = REPO / ".." / "shared" / "data" / "saliency" / "vr_gaze"
#: the share of the faces every simplification keeps
SHARE = 0.1
#: plain decimation first, then each map
VARIANTS = ("none", "ours", "ms", "mc", "learned")
#: area-weighted samples of each surface for the two-sided distances
SAMPLES = 20000
SEED = 0
MEASURES = ("gaze", "mean", "hausdorff")
TARGETS = {"gaze": 0.8, "mean": 1.3, "hausdorff": 1.3}
LABELS = {
    "none": "plain (no saliency)",
    "fast-simplification": "fast-simplification (reference)",
}


def _surface_measures(shape, salient, vertices, faces, samples) -> dict:
    """The three distances of one simplified surface, in units of the input's diagonal."""
    diagonal = float(np.linalg.norm(np.ptp(shape.surface_vertices, axis=0)))
    gaze = point_surface_distances(shape.vertices[salient], vertices, faces)
    forward = point_surface_distances(samples, vertices, faces)
    forward_v = point_surface_distances(shape.surface_vertices, vertices, faces)
    back_samples = sample_surface(vertices, faces, SAMPLES, SEED)
    backward = point_surface_distances(back_samples, shape.vertices, shape.faces)
    backward_v = point_surface_distances(vertices, shape.vertices, shape.faces)
    return {
        "gaze": float(gaze.mean()) / diagonal,
        "mean": 0.5 * float(forward.mean() + backward.mean()) / diagonal,
        "hausdorff": max(forward.max(), forward_v.max(), backward.max(), backward_v.max())
        / diagonal,
    }


def measure_shape(gaze, model) -> dict:
    """Every variant on one gaze shape."""
    import fast_simplification

    from shapemetric.saliency.methods import saliency_map

    shape = validate_shape(gaze.points, gaze.faces)
    salient = gaze.salient & ~shape.unreferenced
    target = face_target(shape, SHARE)
    samples = sample_surface(shape.vertices, shape.faces, SAMPLES, SEED)
    row = {
        "vertices": int((~shape.unreferenced).sum()),
        "faces": int(len(shape.faces)),
        "target": target,
        "gaze_points": int(salient.sum()),
        "variants": {},
    }
    for variant in VARIANTS:
        start = time.perf_counter()
        values = None
        if variant != "none":
            values = saliency_map(shape, variant, model=model if variant == "learned" else None)
            values = values.values
        saliency_s = time.perf_counter() - start
        result = simplify_shape(shape, target, values)
        row["variants"][variant] = {
            **_surface_measures(shape, salient, result.vertices, result.faces, samples),
            "faces": int(len(result.faces)),
            "reached": bool(result.reached),
            "gaze_vertices_kept": int(salient[result.source].sum()),
            "saliency_s": round(saliency_s, 3),
            "simplify_s": round(result.seconds, 3),
        }
    start = time.perf_counter()
    v, f = fast_simplification.simplify(shape.vertices, shape.faces, target_count=target)
    row["variants"]["fast-simplification"] = {
        **_surface_measures(shape, salient, v, f, samples),
        "faces": int(len(f)),
        "reached": bool(len(f) <= target),
        "simplify_s": round(time.perf_counter() - start, 3),
    }
    return row


def _ratios(shapes: dict, variant: str, measure: str, names=None) -> list[float]:
    names = sorted(shapes) if names is None else names
    return [
        shapes[n]["variants"][variant][measure] / shapes[n]["variants"]["none"][measure]
        for n in names
    ]


def summarise(shapes: dict, validation: list[str]) -> dict:
    """Per variant (and the learned one on the validation shapes): the mean of each measure
    over shapes, the geometric mean and median of the per-shape ratios to plain decimation,
    and the shapes where the map does better."""
    groups = {v: sorted(shapes) for v in (*VARIANTS, "fast-simplification")}
    groups["learned (validation shapes)"] = [n for n in sorted(shapes) if n in validation]
    summary = {}
    for label, names in groups.items():
        variant = label.split(" (")[0]
        entry = {"shapes": len(names)}
        for measure in MEASURES:
            values = [shapes[n]["variants"][variant][measure] for n in names]
            ratios = np.array(_ratios(shapes, variant, measure, names))
            entry[measure] = {
                "mean": float(np.mean(values)),
                "ratio": float(np.exp(np.log(ratios).mean())),
                "median_ratio": float(np.median(ratios)),
                "better": int((ratios < 1).sum()),
            }
        summary[label] = entry
    return summary


def _cell(x: float) -> str:
    return f"{1000 * x:.2f}"


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/simplify.md.j2``)."""
    shapes = report["shapes"]
    times = {
        x: float(np.median([s["variants"][x]["simplify_s"] for s in shapes.values()]))
        for x in ("none", "ours")
    }
    return pages.render_template(
        "simplify",
        report=report,
        summary=report["summary"],
        shapes=shapes,
        times=times,
        labels=LABELS,
        measures=MEASURES,
        variants=VARIANTS,
        targets=TARGETS,
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--data", type=Path, default=DATA, help="the VR gaze set's folder")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:
        return 0
    from shapemetric.learned import load_model
    from shapemetric.learned.data import gaze_split

    provenance = pages.provenance(PAGE, argv)
    gazes = [g for g in read_vr_gaze(args.data) if g.faces is not None]
    _, validation = gaze_split([g.name for g in read_vr_gaze(args.data)])
    model = load_model()
    out = PAGE.out_for(args.results)
    out.mkdir(parents=True, exist_ok=True)
    shapes = {}
    for gaze in gazes:
        start = time.perf_counter()
        shapes[gaze.name] = measure_shape(gaze, model)
        (out / f"{gaze.name}.json").write_text(json.dumps(shapes[gaze.name], indent=1) + "\n")
        v = shapes[gaze.name]["variants"]
        print(
            f"{gaze.name}: gaze plain {_cell(v['none']['gaze'])}, ours {_cell(v['ours']['gaze'])}, "
            f"learned {_cell(v['learned']['gaze'])} ({time.perf_counter() - start:.0f} s)",
            flush=True,
        )
    report = {
        "provenance": provenance,
        "share": SHARE,
        "amplification": AMPLIFICATION,
        "alpha_percentile": ALPHA_PERCENTILE,
        "methods": {v: METHODS.get(v, "plain quadric-error decimation") for v in VARIANTS},
        "validation": sorted(set(validation) & set(shapes)),
        "summary": summarise(shapes, validation),
        "shapes": shapes,
    }
    path = pages.write(PAGE, report, markdown(report), args.results)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
