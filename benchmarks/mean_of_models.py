"""Exploratory: does averaging the saliency maps of several trained models score higher?

Run from the repository root::

    python benchmarks/mean_of_models.py MODEL_DIR MODEL_DIR [...] [--out OUT] [--split validation]

Each model computes its map of every gaze shape with its own inference settings, exactly as
``shapemetric saliency --method learned`` does (each map has peak 1); the maps are averaged
and scaled to peak 1 again, and the mean map is scored as ``evaluate saliency`` scores any
method (peak AUC over blur, LCC, NSS; the references beside it). A model ensemble is a
standard way to cut the variance between training runs; this measures whether it helps here.
The models' own scores come from ``evaluate saliency --model`` with one model each.

Writes ``OUT/results.json``, ``OUT/report.md`` and the plots of ``evaluate saliency``, with
the models' folders and weight digests (``learned_metric.model_fingerprint``) in
``results["models"]``. OUT defaults to ``benchmarks/out/mean-of-models/`` (git-ignored): an
exploratory run writes no result page.
"""

from __future__ import annotations

import argparse
import datetime
import platform
import sys
import time
from pathlib import Path

import numpy as np

import pages
from learned_metric import model_fingerprint
from machine import cpu_model
from shapemetric.datasets.vr_gaze import read_vr_gaze
from shapemetric.evaluate.saliency_benchmark import evaluate_dataset, write_report
from shapemetric.files import atomic_path
from shapemetric.learned.data import gaze_split
from shapemetric.learned.store import LearnedSaliency, load_model

REPO = Path(__file__).resolve().parent.parent
GAZE = REPO / ".." / "shared" / "data" / "saliency" / "vr_gaze"


class MeanOfModels:
    """Stands in for one ``LearnedMetric`` in ``saliency_map``: the mean of the models' maps."""

    def __init__(self, models: list):
        self.models = models

    def saliency(self, shape, points=None, seed=0, sweeps=None, progress=False):
        parts = [model.saliency(shape, points, seed, sweeps) for model in self.models]
        values = np.mean([part.values for part in parts], axis=0)
        peak = values.max()
        values = values / peak if peak > 0 else values
        # the draws reported are the first model's (the details only count them)
        first = parts[0]
        return LearnedSaliency(values, first.ids, first.point_values, first.sweeps)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", type=Path, help="model folders (learn train)")
    parser.add_argument(
        "--out",
        type=Path,
        default=pages.OUT / "mean-of-models",
        help="output folder (default %(default)s)",
    )
    parser.add_argument("--split", choices=("validation", "training"), default="validation")
    parser.add_argument("--gaze", type=Path, default=GAZE)
    args = parser.parse_args(argv)
    if len(args.models) < 2:
        parser.error("give two model folders or more")
    models = [load_model(folder) for folder in args.models]
    shapes = read_vr_gaze(args.gaze)
    keep = set(gaze_split([s.name for s in shapes])[args.split == "validation"])
    shapes = [s for s in shapes if s.name in keep]
    started = time.perf_counter()
    results = evaluate_dataset(shapes, ["learned"], "vr-gaze", model=MeanOfModels(models))
    results["split"] = args.split
    results["models"] = [
        {"folder": str(folder), "fingerprint": model_fingerprint(folder)} for folder in args.models
    ]
    results["seconds"] = round(time.perf_counter() - started, 1)
    results["date"] = datetime.date.today().isoformat()
    results["machine"] = f"{cpu_model()}, {platform.machine()}"
    results["command"] = "python benchmarks/mean_of_models.py " + " ".join(sys.argv[1:])
    args.out.mkdir(parents=True, exist_ok=True)
    write_report(results, args.out)
    report = args.out / "report.md"
    title, _, rest = report.read_text().partition("\n\n")
    note = (
        f"`learned` here is the mean of the maps of {len(models)} models, each at its own "
        "inference defaults; see `results.json` (`models`, `command`)."
    )
    with atomic_path(report) as temporary:
        temporary.write_text(f"{title}\n\n{note}\n\n{rest}")
    mean = results["methods"]["learned"]["mean"]
    print(f"mean of {len(models)} models: AUC {mean['auc']:.3f}, LCC {mean['lcc']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
