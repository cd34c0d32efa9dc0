"""The up axis of the learned metric, measured (exploratory; writes no result page).

Run from the repository root::

    python benchmarks/up_axis.py [--model DIR] [--gaze DIR]

1. How often ``learned.up.auto_up`` picks the right axis on the training gaze shapes (all
   y-up; never the validation ones), and how often the right axis up to its sign. The cue
   moves with the axes under a signed permutation, so a turned copy of a shape is judged as
   the shape is (``tests/learned/test_up.py``).
2. The bundled bunny's learned map against that of a copy turned to z-up (a quarter turn
   about x, as z-up exporters write it), read with ``--up z`` and without (the model's
   default, y), and with ``--up auto``: LCC over the vertices.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
GAZE = REPO / ".." / "shared" / "data" / "saliency" / "vr_gaze"
BUNNY = REPO / "src" / "shapemetric" / "data" / "bunny.ply"


def auto_accuracy(gaze: Path) -> dict:
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.learned.data import gaze_split
    from shapemetric.learned.up import auto_up
    from shapemetric.mesh.validate import validate_shape

    records = read_vr_gaze(gaze)
    training, _ = gaze_split([r.name for r in records])
    picks = {
        r.name: auto_up(validate_shape(r.points, r.faces)) for r in records if r.name in training
    }
    return {
        "shapes": len(picks),
        "right": sum(p == "y" for p in picks.values()),
        "right_axis": sum(p.lstrip("-") == "y" for p in picks.values()),
        "picks": picks,
    }


def bunny_lcc(model: Path | None) -> dict:
    from shapemetric import models
    from shapemetric.learned.store import load_model
    from shapemetric.learned.up import reoriented
    from shapemetric.measures.maps import lcc
    from shapemetric.mesh.io import load_shape

    learned = load_model(model or models.bundled("learned-metric"))
    shape = load_shape(BUNNY)
    turned = reoriented(shape, "y", "z")
    original = learned.saliency(shape).values
    return {
        "given": lcc(original, learned.saliency(turned, up="z").values),
        "not_given": lcc(original, learned.saliency(turned).values),
        "auto": lcc(original, learned.saliency(turned, up="auto").values),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", type=Path, help="a model folder (default: the bundled one)")
    parser.add_argument("--gaze", type=Path, default=GAZE)
    args = parser.parse_args(argv)
    report = {"auto": auto_accuracy(args.gaze), "bunny_lcc": bunny_lcc(args.model)}
    print(json.dumps(report, indent=1))
    a = report["auto"]
    print(
        f"auto: +y on {a['right']} of {a['shapes']} training shapes, the y axis on "
        f"{a['right_axis']}; bunny LCC with its z-up copy: "
        + ", ".join(f"{k} {v:.3f}" for k, v in report["bunny_lcc"].items())
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
