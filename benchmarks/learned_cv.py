"""Cross-validation by shape of the learned metric on the 42 VR gaze shapes, beside the others.

Run from the repository root (``make learned-cv``)::

    python benchmarks/learned_cv.py [--steps 200] [--stages learned,baselines,...]
        [--page-only]

The gaze shapes are cut into ``K`` folds fixed by sorted name (``learned.data.gaze_folds``;
fold 2 is exactly the fixed validation split of ``learned.data.gaze_split``). For each fold:

1. ``learned``: the recommended recipe (``learned.recipe.Recipe()``) with ``--steps`` steps
   trained on the other folds' gaze shapes and FAUST people 0-6 (as ``learn train`` does,
   only the gaze split differs), then scored on the held-out fold by
   ``evaluate.saliency_benchmark.evaluate_dataset`` with the library's inference defaults.
   The held-out fold is not even measured during training (no validation set).
2. ``baselines``: chapter 3 (``ours``) and the other methods of the saliency report (``mc``,
   ``ms``, ``si``), and the two references (``height``, ``uniform-random``), scored on the
   same held-out shapes with their published settings (nothing of theirs is trained).
3. ``per-point`` and ``per-point-dense``: the per-point gradient-boosting learner of
   ``benchmarks/per_point_baseline.py`` (``_bench.per_point``: fixation target, the learned
   metric's inputs, 300 trees, learning rate 0.05, all fixed in advance) refitted on the
   other folds' pool points, predicted at the held-out shapes' pool points and carried to
   every point, or predicted at every point.
4. ``bundled``: the bundled model (the full recipe) on the fold that was its validation
   split, to show what the reduced steps cost.

Nothing is chosen on a held-out fold: every setting is the library's or the recipe's default,
fixed in advance. Each fold's results are cached under ``benchmarks/out/learned-cv/`` (a
fold's model, with its checkpoint, and one JSON per stage), so that a run cut off redoes no
finished fold and continues a training run from its last checkpoint.

Runs on one thread (the BLAS, OpenMP, numba and torch thread counts are set to 1 unless set).
Writes ``docs/results/learned-cv.json`` and ``.md`` (``_bench.pages``; ``--page-only``
re-renders the page from the JSON).
"""

from __future__ import annotations

import os

if __name__ == "__main__":
    # one thread everywhere when run, set before numpy, numba or torch are imported
    for _variable in (
        "OMP_NUM_THREADS",
        "MKL_NUM_THREADS",
        "OPENBLAS_NUM_THREADS",
        "NUMBA_NUM_THREADS",
    ):
        os.environ.setdefault(_variable, "1")

import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from _bench import pages  # noqa: E402
from shapemetric.learned.data import VALIDATION_EVERY, VALIDATION_OFFSET  # noqa: E402
from shapemetric.learned.recipe import Recipe  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO / ".." / "shared" / "data"
GAZE = SHARED / "saliency" / "vr_gaze"
FAUST = SHARED / "correspondence" / "bcicp" / "Dataset" / "FAUST"
PAGE = pages.PAGES["learned-cv"]
CACHE = Path(os.environ.get("SHAPEMETRIC_CACHE", Path.home() / ".cache" / "shapemetric"))
#: folds (the fixed validation split is fold VALIDATION_OFFSET of these)
K = VALIDATION_EVERY
#: training steps of each fold's model: the recommended recipe has 1500; five folds of that
#: take over two hours on one core, so the cross-validation trains fewer (``--steps``)
CV_STEPS = 200
THREADS = 1
#: the untrained methods scored on each fold (with the references ``height`` and
#: ``uniform-random`` that ``evaluate_dataset`` adds)
BASELINES = ("ours", "mc", "ms", "si")
#: stages in run order
STAGES = ("learned", "baselines", "per-point", "bundled", "per-point-dense")
MEASURES = ("auc", "lcc", "nss")
#: the table's rows: label -> (stage, method in that stage's results)
ROWS = {
    "learned": ("learned", "learned"),
    "per-point, pool points interpolated": ("per-point", "per-point"),
    "per-point, every point": ("per-point-dense", "per-point"),
    "ours (chapter 3)": ("baselines", "ours"),
    "mc": ("baselines", "mc"),
    "ms": ("baselines", "ms"),
    "si": ("baselines", "si"),
    "height (reference)": ("baselines", "height"),
    "uniform-random (reference)": ("baselines", "uniform-random"),
}


def _folds() -> list[list[str]]:
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.learned.data import gaze_folds

    return gaze_folds([s.name for s in read_vr_gaze(GAZE)], K)


def _stage_path(out: Path, fold: int, stage: str, steps: int) -> Path:
    suffix = f"-steps{steps}" if stage == "learned" else ""
    return out / f"fold-{fold}" / f"{stage}{suffix}.json"


def _save_json(path: Path, data: dict) -> None:
    from shapemetric.files import atomic_path

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(data, indent=1))


def _per_shape(results: dict) -> dict:
    """method -> shape -> {auc, lcc, nss} from ``evaluate_dataset``'s results."""
    return {
        name: {
            shape: {k: float(s[k]) for k in MEASURES} for shape, s in method["per_shape"].items()
        }
        for name, method in results["methods"].items()
    }


def _recipe(steps: int) -> Recipe:
    return Recipe(steps=steps)


def _train_fold(model: Path, held_out: list[str], recipe: Recipe) -> float:
    """Train ``recipe`` on every gaze shape not in ``held_out`` and FAUST people 0-6 into
    ``model`` (continued from its checkpoint where one is there); the seconds it took. No
    shape validates: the held-out fold is not looked at until it is scored."""
    from shapemetric.learned.training import CHECKPOINT, train_model

    resume = (model / CHECKPOINT).is_file()
    print(f"training {model} ({'resumed' if resume else 'new'}): {recipe}", file=sys.stderr)
    started = time.perf_counter()
    train_model(
        model, GAZE, FAUST, recipe, cache=CACHE / "learned", resume=resume,
        held_out=held_out, threads=THREADS,
    )  # fmt: skip
    return time.perf_counter() - started


def _learned_stage(out: Path, fold: int, held_out: list[str], steps: int, shapes) -> dict:
    from shapemetric.evaluate.saliency_benchmark import evaluate_dataset
    from shapemetric.learned.store import load_model

    model = out / f"fold-{fold}" / f"model-steps{steps}"
    seconds = _train_fold(model, held_out, _recipe(steps))
    started = time.perf_counter()
    results = evaluate_dataset(shapes, ["learned"], "vr-gaze", model=load_model(model))
    return {
        "steps": steps,
        "train_seconds": seconds,
        "score_seconds": time.perf_counter() - started,
        "per_shape": {"learned": _per_shape(results)["learned"]},
    }


def _baselines_stage(shapes) -> dict:
    from shapemetric.evaluate.saliency_benchmark import evaluate_dataset

    started = time.perf_counter()
    results = evaluate_dataset(shapes, list(BASELINES), "vr-gaze")
    return {"score_seconds": time.perf_counter() - started, "per_shape": _per_shape(results)}


def _per_point_stage(held_out: list[str], dense: bool) -> dict:
    """The per-point learner fitted on the other folds' pool points, scored on held_out."""
    from _bench import per_point as pp
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.learned.data import cached_pools

    records = {r.name: r for r in read_vr_gaze(GAZE)}
    target = Recipe().target
    pools = cached_pools(
        "vr-gaze", GAZE, pp.FEATURES, pp.POOL, pp.SEED, cache=CACHE / "learned", target=target
    )
    train = [p for p in pools if p.name not in set(held_out)]
    test = [p for p in pools if p.name in set(held_out)]
    extra = pp.FEATURES.extra
    model, fit = pp.fit(train, extra)
    started = time.perf_counter()
    every = pp.every_point_raw(sorted(held_out), records) if dense else None
    scores = pp.scores(model, test, extra, records, every)
    return {
        "target": target,
        "fit_seconds": fit,
        "score_seconds": time.perf_counter() - started,
        "per_shape": {"per-point": scores["per_shape"]},
    }


def _bundled_stage(shapes) -> dict:
    from shapemetric.evaluate.saliency_benchmark import evaluate_dataset
    from shapemetric.learned.store import load_model
    from shapemetric.models import bundled

    folder = bundled("learned-metric")
    model = load_model(folder)
    started = time.perf_counter()
    results = evaluate_dataset(shapes, ["learned"], "vr-gaze", model=model)
    return {
        "steps": model.config["training"]["steps"],
        "score_seconds": time.perf_counter() - started,
        "per_shape": {"learned": _per_shape(results)["learned"]},
    }


def run_stages(out: Path, stages: list[str], steps: int) -> dict:
    """Every fold's results of ``stages``, computed or read from the cache under ``out``:
    stage -> fold -> that stage's JSON (``bundled``: the validation fold only)."""
    import torch

    from shapemetric.datasets.vr_gaze import read_vr_gaze

    torch.set_num_threads(THREADS)
    folds = _folds()
    records = {r.name: r for r in read_vr_gaze(GAZE)}
    done: dict[str, dict[int, dict]] = {}
    for stage in stages:
        done[stage] = {}
        for j, held_out in enumerate(folds):
            if stage == "bundled" and j != VALIDATION_OFFSET:
                continue
            path = _stage_path(out, j, stage, steps)
            if path.is_file():
                done[stage][j] = json.loads(path.read_text())
                continue
            shapes = [records[n] for n in held_out]
            print(f"{stage}: fold {j} ({len(held_out)} shapes)", file=sys.stderr, flush=True)
            if stage == "learned":
                result = _learned_stage(out, j, held_out, steps, shapes)
            elif stage == "baselines":
                result = _baselines_stage(shapes)
            elif stage in ("per-point", "per-point-dense"):
                result = _per_point_stage(held_out, dense=stage == "per-point-dense")
            else:
                result = _bundled_stage(shapes)
            result["held_out"] = held_out
            _save_json(path, result)
            done[stage][j] = result
            means = {
                name: {k: round(float(np.mean([s[k] for s in per.values()])), 3) for k in MEASURES}
                for name, per in result["per_shape"].items()
            }
            print(f"{stage}: fold {j} done: {json.dumps(means)}", file=sys.stderr, flush=True)
    return done


def summarise(done: dict, folds: list[list[str]], steps: int) -> dict:
    """The report: per row, each fold's mean scores, and their mean and standard deviation
    over folds; ``bundled``, the full model and this run's on the validation fold."""
    rows = {}
    for label, (stage, method) in ROWS.items():
        results = done.get(stage, {})
        if len(results) < len(folds):
            continue
        per_fold = []
        for j in range(len(folds)):
            per = results[j]["per_shape"][method]
            if sorted(per) != sorted(folds[j]):
                raise SystemExit(f"{stage}, fold {j}: the cached shapes are not the fold's")
            per_fold.append({k: float(np.mean([s[k] for s in per.values()])) for k in MEASURES})
        rows[label] = {
            "per_fold": per_fold,
            "mean": {k: float(np.mean([f[k] for f in per_fold])) for k in MEASURES},
            "sd": {k: float(np.std([f[k] for f in per_fold], ddof=1)) for k in MEASURES},
            "shapes_mean": {
                k: float(
                    np.mean(
                        [s[k] for j in results for s in results[j]["per_shape"][method].values()]
                    )
                )
                for k in MEASURES
            },
        }
    report = {
        "folds": folds,
        "validation_fold": VALIDATION_OFFSET,
        "steps": steps,
        "recipe": {**_recipe(steps).to_json()},
        "recommended_steps": Recipe().steps,
        "threads": THREADS,
        "rows": rows,
        "seconds": {
            stage: float(
                sum(
                    r.get("train_seconds", 0) + r.get("fit_seconds", 0) + r.get("score_seconds", 0)
                    for r in results.values()
                )
            )
            for stage, results in done.items()
        },
    }
    learned = done.get("learned", {})
    if learned:
        report["train_seconds"] = [learned[j]["train_seconds"] for j in sorted(learned)]
    bundled = done.get("bundled", {}).get(VALIDATION_OFFSET)
    if bundled and VALIDATION_OFFSET in learned:
        report["bundled"] = {
            "steps": bundled["steps"],
            "mean": {
                k: float(np.mean([s[k] for s in bundled["per_shape"]["learned"].values()]))
                for k in MEASURES
            },
        }
    return report


def _folds_above(row: dict, other: dict) -> int:
    """The folds on which ``row``'s AUC is above ``other``'s."""
    return sum(a["auc"] > b["auc"] for a, b in zip(row["per_fold"], other["per_fold"], strict=True))


def markdown(report: dict) -> str:
    """The page's body from its JSON (``templates/learned-cv.md.j2``)."""
    rows = report["rows"]
    learned = rows.get("learned")
    beaten = []
    if learned:
        beaten = [
            (label, _folds_above(learned, row)) for label, row in rows.items() if label != "learned"
        ]
    return pages.render_template(
        "learned-cv",
        report=report,
        folds=report["folds"],
        rows=rows,
        v=report["validation_fold"],
        steps=report["steps"],
        full=report["recommended_steps"],
        bundled=report.get("bundled"),
        learned=learned,
        beaten=beaten,
        missing=[label for label in ROWS if label not in rows],
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument(
        "--steps", type=int, default=CV_STEPS, help="training steps of each fold's model"
    )
    parser.add_argument(
        "--stages",
        default=",".join(STAGES),
        help=f"stages to run, comma-separated, in this order: {', '.join(STAGES)}",
    )
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    stages = pages.chosen_stages(parser, args.stages, STAGES)
    if args.steps < 1:
        parser.error("--steps should be >= 1")
    for folder in (GAZE, FAUST):
        if not folder.is_dir():
            raise SystemExit(f"{folder}: the shared data are needed")
    record = pages.provenance(PAGE, argv)
    out = PAGE.out_for(args.results)
    out.mkdir(parents=True, exist_ok=True)
    done = run_stages(out, stages, args.steps)
    report = {"provenance": record, **summarise(done, _folds(), args.steps)}
    path = pages.write(PAGE, report, markdown(report), args.results)
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
