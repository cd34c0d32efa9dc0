"""How rough learned saliency is, against where people looked.

Run from the repository root (``make learned-smoothness``)::

    python benchmarks/learned_smoothness.py [--data ../shared/data/saliency/vr_gaze]
        [--limit N] [--page-only]

On every shape of the VR gaze set, the roughness (``shapemetric.measures.map_roughness``:
Dirichlet energy over variance, on the shape's 20,000 gaze points as a cloud, normalised
units) of five maps: the people's fixation times, the bundled learned metric's map
(``saliency --method learned``, its defaults), chapter 3's map, a uniform random map (the
salt-and-pepper extreme), and the people's map blurred by a Gaussian of ``PEOPLE_BLUR``
(normalised units: the width at which the thesis carries saliency to vertices; fixation
times are summed per point, so the raw map varies from one point to the next almost as
noise does). The page gives each map's roughness over the people's on the same shape, by
split (the training shapes the settings were chosen on, the validation shapes); a learned
map no rougher than the people's has ratio <= 1. Nothing is chosen here.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from _bench import pages
from shapemetric import models
from shapemetric.datasets.vr_gaze import read_vr_gaze
from shapemetric.learned import load_model
from shapemetric.learned.data import gaze_split
from shapemetric.measures import gaussian_blur, map_roughness
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import validate_shape
from shapemetric.saliency.methods import saliency_map

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["learned-smoothness"]
DATA = REPO / ".." / "shared" / "data" / "saliency" / "vr_gaze"
#: the maps compared with the people's, in the page's order
MAPS = ("learned", "ours", "random", "people blurred")
#: width of the Gaussian of the blurred people's map, normalised units (thesis eq. 3.2)
PEOPLE_BLUR = 0.02


def _row(shape, model, seed: int) -> dict:
    """Roughness of the people's map and of each of ``MAPS`` on one gaze shape."""
    mesh = validate_shape(shape.points, shape.faces)
    points = normalising_frame(mesh).apply(mesh.vertices)
    maps = {
        "people": shape.fixation_time,
        "learned": saliency_map(mesh, "learned", model=model).values,
        "ours": saliency_map(mesh, "ours").values,
        "random": np.random.default_rng(seed).random(len(points)),
        "people blurred": gaussian_blur(points, shape.fixation_time, PEOPLE_BLUR),
    }
    return {name: map_roughness(points, values) for name, values in maps.items()}


def _summary(rows: dict, names: list[str]) -> dict:
    """Per map: median, 90th percentile and largest ratio to the people's, and how many
    shapes have a ratio above 1."""
    out = {"shapes": len(names)}
    for name in MAPS:
        ratios = np.array([rows[n][name] / rows[n]["people"] for n in names])
        out[name] = {
            "median": float(np.median(ratios)),
            "p90": float(np.percentile(ratios, 90)),
            "max": float(ratios.max()),
            "above_people": int(np.sum(ratios > 1.0)),
        }
    out["people_median"] = float(np.median([rows[n]["people"] for n in names]))
    return out


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/learned-smoothness.md.j2``)."""
    rows = report["rows"]
    against = []  # the learned map's roughness over the blurred people's, by split
    for split, names in zip(("training", "validation"), gaze_split(list(rows)), strict=True):
        ratios = [rows[n]["learned"] / rows[n]["people blurred"] for n in names]
        against.append(
            (
                split,
                {
                    "median": np.median(ratios),
                    "min": np.min(ratios),
                    "max": np.max(ratios),
                    "rougher": sum(r > 1 for r in ratios),
                    "shapes": len(ratios),
                },
            )
        )
    return pages.render_template(
        "learned-smoothness", report=report, maps=MAPS, people_blur=PEOPLE_BLUR, against=against
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--limit", type=int, default=None, help="first N shapes only (a trial)")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    record = pages.provenance(PAGE, argv)
    start = time.perf_counter()
    shapes = read_vr_gaze(args.data)[: args.limit]
    training, validation = gaze_split([s.name for s in shapes])
    model = load_model(models.resolve(None, "learned", "the learned model"))
    rows = {}
    for index, shape in enumerate(shapes):
        rows[shape.name] = _row(shape, model, seed=index)
        print(json.dumps({shape.name: rows[shape.name]}), flush=True)
    report = {
        "provenance": record,
        "total": len(shapes),
        "splits": {
            "training": _summary(rows, [n for n in training if n in rows]),
            "validation": _summary(rows, [n for n in validation if n in rows]),
        },
        "rows": rows,
        "minutes": (time.perf_counter() - start) / 60,
    }
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
