"""Best views against human gaze: is more fixation seen from the most salient view?

Run from the repository root (``make viewpoint-report``)::

    python benchmarks/viewpoint.py [--data ../shared/data/saliency/vr_gaze] [--limit N]
        [--page-only]

On every shape of the VR eye-tracking set that has a mesh (19 of 42; the others are point
clouds, which ``best_views`` refuses), it picks the best view (``saliency.best_views``, n = 1,
library defaults) of the chapter-3 map (``ours``, default settings, seed 0), of the bundled
learned map (``learned``, its defaults, seed 0) and, as a control, of a map of ones (the view
that shows the most surface). The learned metric was trained on the fixations of 34 of the 42
gaze shapes (``learned.data.gaze_split``), so its row is also given over the validation
shapes alone. The measure is the share of
the people's fixation time on the gaze points visible from a view
(``saliency.viewpoint.visible_vertices``); each chosen view is ranked among 100 random
directions (uniform on the sphere, seed 0, the same for every shape): its percentile is the
share of random views it beats (ties count half). The best of 256 evenly spread directions by
the fixation itself is shown beside them: what any choice could reach. Nothing is tuned on
this data. The saliency maps are kept in ``benchmarks/out/viewpoint/`` and reused by a rerun
with the same settings (delete them after changing a method or the bundled model).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from _bench import machine, pages
from shapemetric.datasets.vr_gaze import read_vr_gaze
from shapemetric.mesh import validate_shape
from shapemetric.mesh.visibility import sphere_directions
from shapemetric.saliency import SaliencyParameters, best_views, saliency_map
from shapemetric.saliency.viewpoint import visible_vertices

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["viewpoint"]
DATA = REPO / ".." / "shared" / "data" / "saliency" / "vr_gaze"
#: random views each chosen view is ranked among, and their seed
RANDOM_VIEWS = 100
SEED = 0
#: directions the fixation's own best view is taken from (the reachable ceiling)
CEILING_DIRECTIONS = 256
#: the target of the task: the chosen view at or above this percentile (median over shapes)
TARGET = 75.0
#: the rows of the page: key -> label
CHOICES = {
    "saliency": "most visible saliency (`ours`)",
    "learned": "most visible saliency (`learned`)",
    "area": "most visible area (control)",
    "fixation": "most visible fixation (ceiling, of 256 directions)",
}


def random_directions(count: int, seed: int) -> np.ndarray:
    """(count, 3) unit directions, uniform on the sphere."""
    d = np.random.default_rng(seed).normal(size=(count, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def fixation_seen(shape, fixation: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """(k,) the share of the fixation time on the points visible from each direction."""
    total = fixation.sum()
    return np.array([fixation[visible_vertices(shape, None, d)].sum() / total for d in directions])


def percentile(value: float, others: np.ndarray) -> float:
    """The share of ``others`` below ``value`` (ties count half), in percent."""
    return float(100.0 * (np.sum(others < value) + 0.5 * np.sum(others == value)) / len(others))


def _map(shape, name: str, method: str, folder: Path, model) -> tuple[np.ndarray, float | None]:
    """A shape's map by ``method`` (``ours`` or ``learned``) and its seconds (None: read from an
    earlier run's copy, kept by name, method and vertex count)."""
    path = folder / f"{name}_{method}.npy"
    if path.is_file():
        values = np.load(path)
        if values.shape == (len(shape.vertices),):
            return values.astype(np.float64), None
    result = saliency_map(
        shape, method, SaliencyParameters(seed=SEED), model=model if method == "learned" else None
    )
    np.save(path, result.values)
    return result.values, result.seconds


def evaluate_shape(gaze, folder: Path, random: np.ndarray, model) -> dict:
    shape = validate_shape(gaze.points, gaze.faces)
    values, saliency_seconds = _map(shape, gaze.name, "ours", folder, model)
    learned, learned_seconds = _map(shape, gaze.name, "learned", folder, model)
    start = time.perf_counter()
    chosen = {
        "saliency": best_views(shape, None, values).views[0].direction,
        "learned": best_views(shape, None, learned).views[0].direction,
        "area": best_views(shape, None, np.ones(len(shape.vertices))).views[0].direction,
    }
    view_seconds = (time.perf_counter() - start) / 3
    spread = sphere_directions(CEILING_DIRECTIONS)
    ceiling = fixation_seen(shape, gaze.fixation_time, spread)
    chosen["fixation"] = spread[int(np.argmax(ceiling))]
    at_random = fixation_seen(shape, gaze.fixation_time, random)
    row = {
        "vertices": len(shape.vertices),
        "faces": len(shape.faces),
        "alignment_error": gaze.alignment_error,
        "random_share_median": float(np.median(at_random)),
        "saliency_seconds": saliency_seconds,
        "learned_seconds": learned_seconds,
        "view_seconds": view_seconds,
    }
    for key, direction in chosen.items():
        share = float(fixation_seen(shape, gaze.fixation_time, direction[None])[0])
        row[key] = {
            "direction": [round(float(x), 4) for x in direction],
            "share": share,
            "percentile": percentile(share, at_random),
        }
    return row


def _group(rows: list[dict], key: str) -> dict:
    ranks = np.array([row[key]["percentile"] for row in rows])
    return {
        "shapes": len(rows),
        "median_percentile": float(np.median(ranks)),
        "mean_percentile": float(np.mean(ranks)),
        "at_or_above_target": int(np.sum(ranks >= TARGET)),
        "median_share": float(np.median([row[key]["share"] for row in rows])),
    }


def summary(shapes: dict, validation: list[str]) -> dict:
    """Per choice over every shape; the learned one also over the ``validation`` shapes (and
    ``ours`` there, beside it)."""
    out = {key: _group(list(shapes.values()), key) for key in CHOICES}
    held_out = [shapes[n] for n in sorted(shapes) if n in validation]
    if held_out:
        out["learned_validation"] = _group(held_out, "learned")
        out["saliency_validation"] = _group(held_out, "saliency")
    out["random_share_median"] = float(
        np.median([row["random_share_median"] for row in shapes.values()])
    )
    return out


#: a view whose direction's up (y) component is below this looks at the shape from below
BELOW = -0.3


def _from_below(shapes: dict, key: str = "saliency") -> dict:
    """The ``key`` views that look from below (the data are y-up): how many, and the median
    percentile of that view there and on the other shapes."""
    below = [n for n, row in shapes.items() if row[key]["direction"][1] < BELOW]
    others = [n for n in shapes if n not in below]

    def median(names):
        return np.median([shapes[n][key]["percentile"] for n in names]) if names else 0

    return {
        "limit": BELOW,
        "count": len(below),
        "median": median(below),
        "others_median": median(others),
    }


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/viewpoint.md.j2``)."""
    shapes = report["shapes"]
    seconds = [row["view_seconds"] for row in shapes.values()]
    return pages.render_template(
        "viewpoint",
        report=report,
        shapes=shapes,
        total=report["summary"],
        choices=CHOICES,
        target=TARGET,
        below=_from_below(shapes),
        learned_below=_from_below(shapes, "learned"),
        validation=report.get("validation", []),
        view_seconds={"median": np.median(seconds), "max": np.max(seconds)},
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--limit", type=int, default=None, help="first N meshed shapes only")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    report = {
        "provenance": pages.provenance(PAGE, argv),
        "load_average": machine.load_average(),
        "random_views": RANDOM_VIEWS,
        "seed": SEED,
    }
    start = time.perf_counter()
    folder = PAGE.out_for(args.results)
    folder.mkdir(parents=True, exist_ok=True)
    from shapemetric.learned import load_model
    from shapemetric.learned.data import gaze_split

    every = read_vr_gaze(args.data)
    _, validation = gaze_split([g.name for g in every])
    model = load_model()
    meshed = [g for g in every if g.faces is not None][: args.limit]
    random = random_directions(RANDOM_VIEWS, SEED)
    shapes = {}
    for number, gaze in enumerate(meshed, 1):
        shapes[gaze.name] = evaluate_shape(gaze, folder, random, model)
        row = shapes[gaze.name]
        print(
            f"[{number}/{len(meshed)}] {gaze.name}: percentile of the saliency view "
            f"{row['saliency']['percentile']:.0f}, of the learned view "
            f"{row['learned']['percentile']:.0f}, of the area view "
            f"{row['area']['percentile']:.0f}",
            flush=True,
        )
    report["skipped"] = len(every) - len([g for g in every if g.faces is not None])
    report["minutes"] = (time.perf_counter() - start) / 60
    report["validation"] = sorted(set(validation) & set(shapes))
    report["summary"] = summary(shapes, validation)
    report["shapes"] = shapes
    pages.write(PAGE, report, markdown(report), args.results)
    print(json.dumps({"summary": report["summary"], "minutes": report["minutes"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
