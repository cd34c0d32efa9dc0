"""The learned metric of chapter 4: train, validate saliency, match FAUST, ablate (Fig. 4.9-4.11).

Run from the repository root (``make learned-report``)::

    python benchmarks/learned_metric.py [--steps 1500] [--ablation-steps 300] [--no-ablations]
        [--skip-training] [--stages saliency,interpolation,selection,matching,alone,control,...]
        [--page-only]

1. ``learned.training.train_model`` with the recommended recipe (``learned.recipe.Recipe()``,
   as ``shapemetric learn train`` with its defaults) on the VR gaze training split and FAUST
   people 0-6 (the model goes to ``--model``, default ``benchmarks/out/learned-metric/model``).
2. ``evaluate.saliency_benchmark.evaluate_dataset`` on the validation split (as ``shapemetric
   evaluate saliency --split validation``) with ``learned`` beside the chapter-3
   method and the references: AUC, LCC, NSS on the 8 validation shapes.
   Then the inference settings on every other training gaze shape (``INFERENCE_SPECS``:
   4,000 points a draw, the old default, against 20,000, plain and scaled as a training
   draw), to check the library's setting without looking at validation.
3. theta of A = (1 - theta) C + theta S (``_bench.learned.THETAS``) and the weight of the
   learned embeddings beside the spectral ones (``WEIGHTS``, ``matching.joint``) chosen on
   FAUST pairs of training people 0-6 only (``_bench.learned.select_theta_weight``); then
   ``evaluate.matching.evaluate_faust`` (as ``shapemetric evaluate matching --model --theta
   --weight``): spectral, learned alone, and spectral + learned on the ``test_pairs.txt``
   pairs whose two shapes are both of held-out people 7-9. The matcher tells maps from their
   mirror images by the surfaces' orientation. The untrained control (the embeddings of an
   all-zero metric) goes through the same choice and the same held-out pairs.
4. Ablations on the validation split with a smaller network (``--ablation-hidden``, default
   64) and fewer steps, all else the recommended recipe (``Recipe.with_``): the RNN against
   the three MLPs of Fig. 4.7, each with and without the soft threshold (saliency fitting
   only); the training target (fixation times, salient labels, smoothed fixation maps; scored
   by AUC and LCC, as each fitting loss is against its own target); the loss weights (alpha,
   beta, gamma) of Fig. 4.11, scored also by consistency on held-out FAUST pairs. Each row is the
   mean of the last three validation measurements.

``--stages`` reruns some stages only (with ``--skip-training``, on the same model: the report
keeps a digest of the model's weights and refuses to carry over another model's sections);
the others are carried over from the last report and marked with the date they were measured.

Writes ``docs/results/learned-metric.json`` and ``.md`` (``_bench.pages``;
``--page-only`` re-renders the page from the JSON), and every stage's own outputs, the
ablation models among them, under ``benchmarks/out/learned-metric/``.
"""

from __future__ import annotations

import datetime
import json
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from _bench import pages
from _bench.learned import (
    CACHE,
    FAUST,
    GAZE,
    MODEL,
    M,
    last_validation,
    model_fingerprint,
    pairs_of,
    saliency_report,
    score_draws,
    select_theta_weight,
    untrained,
)
from _bench.machine import cores, cpu_model
from shapemetric.learned.recipe import EMBEDDINGS, TARGETS, Recipe

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["learned-metric"]

BUNNY = REPO / "src" / "shapemetric" / "data" / "bunny.ply"
LOSS_WEIGHTS = ((1.0, 0.0, 0.0), (1.0, 0.02, 0.0), (1.0, 0.0, 0.02), (1.0, 0.02, 0.02))
CONSISTENCY_PAIRS = 20
#: inference settings compared on training gaze shapes (``_bench.learned.score_draws`` specs):
#: points a draw, "c" for each draw scaled as a training draw (``store.SCALE_AS_TRAINING``)
INFERENCE_SPECS = ("4000", "20000", "20000c")
#: every N-th training gaze shape is scored there
INFERENCE_EVERY = 2
#: settings whose AUC + LCC are this close to the best one's are reported as tied with it
SETTING_TIE = 0.002
#: the report's stages (``--stages``) and the report keys each one writes
STAGES = {
    "saliency": ("saliency", "rotation_lcc"),
    "interpolation": ("interpolation",),
    "selection": ("selection",),
    "matching": ("matching",),
    "alone": ("matching_alone",),
    "control": ("untrained_control",),
    "ablations": ("ablations",),
}
#: report keys that do not depend on the trained model (the control's embeddings are an
#: all-zero metric's; the ablations train their own models)
MODEL_FREE = {"untrained_control", "ablations"}


def _train(out: Path, cache: Path, recipe: Recipe) -> float:
    """Train ``recipe`` into a new ``out`` (an old one is removed); the seconds it took."""
    from shapemetric.learned.training import train_model

    if out.exists():
        shutil.rmtree(out)
    print(f"training {out}: {recipe}", file=sys.stderr)
    started = time.perf_counter()
    train_model(out, GAZE, FAUST, recipe, cache=cache, progress=False)
    return time.perf_counter() - started


def _model_and_pools(kind: str, model: Path, cache: Path, names=None):
    """The model and the pools of a data set with the model's input settings (cached)."""
    from shapemetric.learned.data import cached_pools
    from shapemetric.learned.store import load_model

    learned = load_model(model)
    config = learned.config
    folder = GAZE if kind == "vr-gaze" else FAUST
    seed = config["training"]["seed"]
    # models from before the --target option were trained on the smoothed maps
    target = config["data"]["saliency"].get("target", "smoothed") if kind == "vr-gaze" else None
    pools = cached_pools(
        kind,
        folder,
        learned.features,
        config["data"]["pool"],
        seed,
        names=names,
        cache=cache,
        target=target,
    )
    return learned, pools


def _target_gini(cache: Path, model: Path) -> float:
    """Mean Gini index of the validation targets at the points the trainer validates on."""
    from shapemetric.measures.gini import gini_index

    learned, pools = _model_and_pools("vr-gaze", model, cache)
    config = learned.config
    names = config["data"]["saliency"]["validation"]
    ginis = []
    for k, pool in enumerate(p for p in pools if p.name in names):
        rng = np.random.default_rng([config["training"]["seed"], k])
        size = len(pool.vertices)
        rows = np.sort(rng.choice(size, min(config["training"]["points"], size), replace=False))
        ginis.append(gini_index(pool.target[rows]))
    return float(np.mean(ginis))


def _consistency(cache: Path, model: Path) -> dict:
    """Saliency, metric and 'other' consistency errors on held-out FAUST pairs (Fig. 4.11)."""
    import torch

    from shapemetric.datasets.faust import faust_shapes
    from shapemetric.learned import model as m
    from shapemetric.learned.data import faust_split
    from shapemetric.learned.features import scale_steps

    held_out = faust_split(faust_shapes(FAUST))[1]
    learned, pools = _model_and_pools("faust", model, cache, held_out)
    rng = np.random.default_rng(0)
    errors = {"saliency": [], "metric": [], "other": []}
    with torch.no_grad():
        for _ in range(CONSISTENCY_PAIRS):
            a, b = rng.choice(len(pools), 2, replace=False)
            rows = np.sort(rng.choice(len(pools[a].vertices), 500, replace=False))
            metrics, vectors = [], []
            for pool in (pools[a], pools[b]):
                M = learned.net(scale_steps(torch.from_numpy(pool.raw[rows]), learned.features))
                v = m.principal_vector(M)
                metrics.append(M)
                vectors.append(v)
            errors["saliency"].append(float(m.saliency_consistency(*vectors)))
            errors["metric"].append(float(m.metric_consistency(*metrics)))
            others = [
                M - (v @ M @ v) * torch.outer(v, v) for M, v in zip(metrics, vectors, strict=True)
            ]
            errors["other"].append(float(m.metric_consistency(*others)))
    return {f"{k}_consistency_error": float(np.mean(v)) for k, v in errors.items()}


def _held_out_pairs(out: Path) -> Path:
    path = out / "held_out_pairs.txt"
    path.write_text("".join(f"{a}\t{b}\n" for a, b in pairs_of("held-out")))
    return path


def _matching_report(
    model: Path,
    out: Path,
    limit: int | None,
    theta: float,
    weight: float,
    name: str,
    alone_only: bool = False,
) -> dict:
    """The held-out pairs as ``evaluate matching --model --theta --weight`` matches them:
    spectral, the learned embeddings alone and (unless ``alone_only``) the spectral map
    refined beside them, at ``theta`` and ``weight``; the outputs go to ``out/name``."""
    from shapemetric.evaluate.matching import (
        evaluate_faust,
        write_curve_plot,
        write_json,
        write_markdown,
    )
    from shapemetric.learned.embedding import learned_embedding
    from shapemetric.learned.store import load_model

    pairs = pairs_of("held-out")[:limit]
    _held_out_pairs(out)
    learned = load_model(model)
    computed = {}

    def embed(shape):
        # each shape once for both runs that use it (as ``evaluate matching`` does)
        key = (shape.vertices.tobytes(), shape.faces.tobytes())
        if key not in computed:
            computed[key] = learned_embedding(shape, learned, theta=theta, m=M)
        return computed[key]

    # label: (embedding, second embedding refined beside the spectral one)
    runs = {f"spectral, m = {M}": (None, None), f"learned alone, theta = {theta:g}": (embed, None)}
    if not alone_only:
        runs[f"spectral + learned, theta = {theta:g}, weight = {weight:g}"] = (None, embed)
    started = time.perf_counter()
    results = {
        label: evaluate_faust(FAUST, pairs, m=M, embed=first, extra=extra, extra_weight=weight)
        for label, (first, extra) in runs.items()
    }
    seconds = time.perf_counter() - started
    folder = out / name
    folder.mkdir(parents=True, exist_ok=True)
    write_json({"methods": results}, folder / "matching.json")
    summaries = {label: r["summary"] for label, r in results.items()}
    write_markdown(summaries, folder / "matching.md", title=f"FAUST, {len(pairs)} pairs")
    curves = {}
    for label, s in summaries.items():
        curves[label] = s
        if s.get("symmetric"):
            curves[f"{label}, symmetric"] = s["symmetric"]
    write_curve_plot(curves, folder / "matching.png")
    summary = {}
    for label, s in summaries.items():
        summary[label] = {
            "pairs": s["pairs"],
            "mean_error": s["mean_error"],
            "curve_area": s["curve_area"],
            "mirror_allowed_mean_error": s.get("symmetric", {}).get("mean_error"),
            "flipped_pairs": s.get("symmetric", {}).get("flipped_pairs"),
        }
    summary["seconds"] = seconds
    return summary


def _untrained_report(out: Path, limit: int | None, theta: float, weight: float) -> dict:
    """The untrained control on the held-out pairs, at its own chosen theta and weight, and
    pair by pair against the spectral and spectral + learned maps of ``_matching_report``
    (read back from its ``matching.json``)."""
    from shapemetric.evaluate.matching import evaluate_faust

    pairs = pairs_of("held-out")[: limit or None]
    started = time.perf_counter()
    results = evaluate_faust(FAUST, pairs, extra=untrained(theta), extra_weight=weight)
    seconds = time.perf_counter() - started
    mine = {(p["source"], p["target"]): p["mean_error"] for p in results["pairs"]}
    path = out / "matching_held_out" / "matching.json"
    reported = json.loads(path.read_text())["methods"] if path.is_file() else {}
    compared = {}
    for label, run in reported.items():
        if label.startswith(("spectral, ", "spectral + learned")):
            theirs = {(p["source"], p["target"]): p["mean_error"] for p in run["pairs"]}
            if theirs.keys() == mine.keys():  # the same pairs (not a --matching-limit run)
                difference = np.array([theirs[k] - mine[k] for k in mine])
                compared[label] = {
                    "pairs_below_control": int(np.sum(difference < 0)),
                    "median_difference": float(np.median(difference)),
                }
    s = results["summary"]
    return {
        "theta": theta,
        "weight": weight,
        "pairs": s["pairs"],
        "mean_error": s["mean_error"],
        "curve_area": s["curve_area"],
        "mirror_allowed_mean_error": s.get("symmetric", {}).get("mean_error"),
        "flipped_pairs": s.get("symmetric", {}).get("flipped_pairs"),
        "seconds_per_pair": s.get("seconds_per_pair"),
        "against": compared,
        "seconds": seconds,
    }


def _interpolation(model: Path) -> dict:
    """Points a draw, sweeps and the scaling of each draw as a training draw, compared on
    every ``INFERENCE_EVERY``-th training gaze shape (never a validation one) at the model's
    interpolation width, scored as ``evaluate saliency`` does (``_bench.learned.score_draws``:
    each shape's raw inputs once, then each of ``INFERENCE_SPECS``)."""
    from shapemetric.datasets.vr_gaze import read_vr_gaze
    from shapemetric.learned.data import gaze_split
    from shapemetric.learned.store import load_model

    started = time.perf_counter()
    learned = load_model(model)
    records = read_vr_gaze(GAZE)
    training, _ = gaze_split([r.name for r in records])
    names = training[::INFERENCE_EVERY]
    shapes = {}
    for record in records:
        if record.name in names:
            shapes[record.name] = score_draws(learned, record, list(INFERENCE_SPECS))
            print(f"scored the inference settings on {record.name}", file=sys.stderr)
    rows = []
    for spec in INFERENCE_SPECS:
        for sweeps in (1, 2):
            scores = np.array([s[f"{spec}x{sweeps}"] for s in shapes.values()])
            # seconds of a shape's draws (both sweeps' in score_draws), for this many sweeps
            share = [1.0 if s[f"{spec}_draws"] == 1 else sweeps / 2 for s in shapes.values()]
            seconds = [s[f"{spec}_s"] * f for s, f in zip(shapes.values(), share, strict=True)]
            rows.append(
                {
                    "points": int(spec.rstrip("c")),
                    "sweeps": sweeps,
                    "scaled": spec.endswith("c"),
                    "auc": float(scores[:, 0].mean()),
                    "lcc": float(scores[:, 1].mean()),
                    "median_seconds": float(np.median(seconds)),
                }
            )
    return {
        "shapes": list(shapes),
        "width": learned.interpolation_width,
        "library": {
            "points": learned.draw_points,
            "sweeps": learned.inference_sweeps,
            "scaled": learned.scale_as_training,
        },
        "rows": rows,
        "per_shape": shapes,
        "seconds": time.perf_counter() - started,
    }


def _rotation_lcc(model: Path, out: Path) -> float:
    """LCC between the learned map of the bundled bunny and of a rotated copy, carried back
    (as ``evaluate robustness --methods learned``; its outputs go to ``out/rotation_NAME``)."""
    from shapemetric.evaluate.robustness import evaluate_robustness, write_robustness
    from shapemetric.learned.store import load_model
    from shapemetric.mesh import load_shape

    results = evaluate_robustness(
        {BUNNY.stem: load_shape(BUNNY)}, ["learned"], model=load_model(model)
    )
    folder = out / f"rotation_{model.name}"
    folder.mkdir(parents=True, exist_ok=True)
    write_robustness(results, folder)
    return float(results["mean"]["learned"]["rotation"])


def _ablations(cache: Path, out: Path, steps: int, hidden: int) -> dict:
    """The ablation studies, each a recipe changed from ``base`` (the recommended recipe at
    the ablation size, saliency fitting only); a recipe equal to one already trained reuses
    its model."""
    base = Recipe(steps=steps, hidden=hidden, beta=0.0, gamma=0.0)
    folder = out / "ablation"
    rows = []
    for recipe in (base, base.with_(extra=())):
        name = "rnn" if recipe.extra else "rnn-no-extra"
        model = folder / name
        _train(model, cache, recipe)
        saliency = saliency_report(model, out, f"saliency_{name}", ("learned",))["learned"]
        rows.append(
            {
                "study": "inputs",
                "extra": ",".join(recipe.extra),
                **saliency,
                "rotation_lcc": _rotation_lcc(model, out),
                **last_validation(model),
            }
        )
        print(rows[-1], file=sys.stderr)
    for target in TARGETS:
        recipe = base.with_(target=target)
        model = folder / ("rnn" if recipe == base else f"target-{target}")
        if recipe != base:  # (the base recipe's target is the inputs' run)
            _train(model, cache, recipe)
        saliency = saliency_report(model, out, f"saliency_target_{target}", ("learned",))
        rows.append(
            {"study": "target", "target": target, **saliency["learned"], **last_validation(model)}
        )
        print(rows[-1], file=sys.stderr)
    for embedding in EMBEDDINGS:
        for threshold in (True, False):
            recipe = base.with_(embedding=embedding, threshold=threshold)
            model = folder / f"{embedding}{'' if threshold else '-no-threshold'}"
            if recipe != base:  # (the RNN with threshold is the inputs' run)
                _train(model, cache, recipe)
            rows.append(
                {
                    "study": "embedding",
                    "embedding": embedding,
                    "with_threshold": threshold,  # "threshold" is the learned value
                    **last_validation(model),
                }
            )
            print(rows[-1], file=sys.stderr)
    target_gini = _target_gini(cache, folder / "rnn")
    for alpha, beta, gamma in LOSS_WEIGHTS:
        recipe = base.with_(alpha=alpha, beta=beta, gamma=gamma)
        model = folder / f"weights-{alpha:g}-{beta:g}-{gamma:g}"
        if recipe == base:
            model = folder / "rnn"  # the same run as the embedding study's
        else:
            _train(model, cache, recipe)
        rows.append(
            {
                "study": "loss weights",
                "weights": [alpha, beta, gamma],
                **last_validation(model),
                **_consistency(cache, model),
            }
        )
        print(rows[-1], file=sys.stderr)
    return {
        "target_gini": target_gini,
        "steps": steps,
        "hidden": hidden,
        "recipe": base.to_json(),
        "rows": rows,
    }


def _earlier(report: dict) -> set[str]:
    """The sections carried over from an earlier run (the page notes each)."""
    found = set()
    for key in {*report, *report.get("carried_over", {})}:
        date = report.get("carried_over", {}).get(key)
        value = report.get(key)
        if date is None and isinstance(value, dict):
            date = value.get("date")  # ablations of reports before "carried_over"
        if date:
            found.add(key)
    return found


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/learned-metric.md.j2``)."""
    carried = report.get("carried_over", {})
    commands = report.get("section_commands") or {}
    interpolation = report.get("interpolation")
    if interpolation and "library" not in interpolation:  # reports before the scaling
        interpolation = None
    best = []
    if interpolation:
        top = max(r["auc"] + r["lcc"] for r in interpolation["rows"])
        best = [r for r in interpolation["rows"] if r["auc"] + r["lcc"] >= top - SETTING_TIE]
    matching = report.get("matching")
    rows = []
    if matching:
        rows = [(label, s) for label, s in matching.items() if label != "seconds"]
        alone_date = carried.get("matching_alone")
        rows += [
            (label + (f" (run of {alone_date})" if alone_date else ""), s)
            for label, s in report.get("matching_alone", {}).items()
            if label not in matching
        ]
    ablations = report.get("ablations")
    if ablations:
        # rows of earlier reports lack "with_threshold"; their threshold is 0 without
        ablations = {
            **ablations,
            "rows": [
                {"with_threshold": r["threshold"] > 0, **r} if r["study"] == "embedding" else r
                for r in ablations["rows"]
            ],
        }
    return pages.render_template(
        "learned-metric",
        report={**report, "ablations": ablations} if ablations else report,
        earlier=_earlier(report),
        commands=list(commands.items()),
        unknown=sorted(set(carried) - set(commands)) if commands else [],
        interpolation=interpolation,
        best=best,
        tie=SETTING_TIE,
        matching=rows,
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument(
        "--steps", type=int, default=Recipe().steps, help="training steps of the model"
    )
    parser.add_argument(
        "--model", type=Path, default=MODEL, help="the model folder (default %(default)s)"
    )
    parser.add_argument("--skip-training", action="store_true", help="reuse --model")
    parser.add_argument("--ablation-steps", type=int, default=300)
    parser.add_argument("--ablation-hidden", type=int, default=64)
    parser.add_argument(
        "--no-ablations",
        action="store_true",
        help="skip the ablations; the report keeps the last run's, marked with their date",
    )
    parser.add_argument(
        "--stages",
        default=",".join(STAGES),
        help="stages to run, comma-separated (default all); the others are carried over from "
        "the last report and marked with the date they were measured",
    )
    parser.add_argument("--matching-limit", type=int, default=None)
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    stages = set(pages.chosen_stages(parser, args.stages, STAGES))
    if args.no_ablations:
        stages.discard("ablations")
    # the control and the ablations do not depend on the model: they may be carried over
    model_free = {stage for stage, keys in STAGES.items() if set(keys) <= MODEL_FREE}
    skipped = set(STAGES) - stages - model_free
    if skipped and not args.skip_training:
        parser.error(
            f"--stages without {', '.join(sorted(skipped))} needs --skip-training: a new "
            "model's results would be mixed with the old model's carried-over ones"
        )
    for folder in (GAZE, FAUST):
        if not folder.is_dir():
            raise SystemExit(f"{folder}: the shared data are needed")
    cache = CACHE / "learned"
    cache.mkdir(parents=True, exist_ok=True)
    out = PAGE.out_for(args.results)
    out.mkdir(parents=True, exist_ok=True)
    model = args.model
    previous_path = PAGE.json_path(args.results)
    previous = json.loads(previous_path.read_text()) if previous_path.exists() else {}
    record = pages.provenance(PAGE, argv)
    report = {
        "provenance": record,
        "date": datetime.date.today().isoformat(),
        "command": record["ran"],
        "machine": {"cpu": cpu_model(), "cores": cores(), "python": platform.python_version()},
    }
    if not args.skip_training:
        model.parent.mkdir(parents=True, exist_ok=True)
        _train(model, cache, Recipe(steps=args.steps))
    config = json.loads((model / "config.json").read_text())
    report["model"] = {"fingerprint": model_fingerprint(model)}
    carried_model = previous.get("model", {}).get("fingerprint")
    mixed = sorted(
        key
        for stage, keys in STAGES.items()
        if stage not in stages
        for key in keys
        if key in previous and key not in MODEL_FREE
    )
    if mixed and carried_model != report["model"]["fingerprint"]:
        raise SystemExit(
            f"{model}: not the model of the last report ("
            + (f"its weights' digest is {carried_model}" if carried_model else "which has none")
            + f"), whose {', '.join(mixed)} would be carried over; run those stages too"
        )
    report["training"] = {"steps": config["training"]["steps"], **last_validation(model)}
    report["inputs"] = (
        "SH amplitudes"
        + (" + " + ", ".join(config["features"]["extra"]) if config["features"]["extra"] else "")
        + f", hidden {config['network']['hidden']}, {config['network']['embedding']}"
    )
    # stages not run are carried over first, so that every intermediate save is whole
    report["carried_over"] = {}
    report["section_commands"] = {}
    report["section_commits"] = {}
    for stage, keys in STAGES.items():
        for key in keys:
            if stage in stages:
                report["section_commands"][key] = report["command"]
                report["section_commits"][key] = record["commit"]
            elif key in previous:
                report[key] = previous[key]
                report["carried_over"][key] = _measured_on(previous, key)
                command = _measured_by(previous, key)
                if command:
                    report["section_commands"][key] = command
                commit = previous.get("section_commits", {}).get(key)
                if commit:
                    report["section_commits"][key] = commit
    if "saliency" in stages:
        report["saliency"] = saliency_report(model, out)
        report["rotation_lcc"] = _rotation_lcc(model, out)
        _save(report, args.results)
    if "interpolation" in stages:
        report["interpolation"] = _interpolation(model)
        _save(report, args.results)
    if "selection" in stages:
        report["selection"] = select_theta_weight(model)
        _save(report, args.results)
    if stages & {"matching", "alone"} and "selection" not in report:
        raise SystemExit("the matching stages need a selection: run --stages selection,...")
    if "matching" in stages:
        chosen = report["selection"]["chosen"]
        report["matching"] = _matching_report(
            model, out, args.matching_limit, chosen["theta"], chosen["weight"], "matching_held_out"
        )
        _save(report, args.results)
    chosen = report.get("selection", {}).get("chosen", {})
    alone = report.get("selection", {}).get("chosen_alone", {}).get("theta")
    if "alone" in stages and alone != chosen.get("theta"):
        # the learned embeddings alone at their own best theta (at the joint theta the
        # matching stage has them already)
        extra = _matching_report(
            model,
            out,
            args.matching_limit,
            alone,
            chosen["weight"],
            "matching_held_out_alone",
            alone_only=True,
        )
        report["matching_alone"] = {k: v for k, v in extra.items() if "alone" in k}
        _save(report, args.results)
    if "control" in stages:
        selection = select_theta_weight(None)
        chosen = selection["chosen"]
        report["untrained_control"] = {
            "selection": selection,
            "held_out": _untrained_report(
                out, args.matching_limit, chosen["theta"], chosen["weight"]
            ),
        }
        _save(report, args.results)
    if "ablations" in stages:
        report["ablations"] = _ablations(cache, out, args.ablation_steps, args.ablation_hidden)
        _save(report, args.results)
    _save(report, args.results)
    print(markdown(report))
    return 0


def _measured_on(previous: dict, key: str) -> str:
    """The date a stage's result in the last report was measured (it may itself have been
    carried over; ablations of older reports hold their date)."""
    carried = previous.get("carried_over", {}).get(key)
    if carried:
        return carried
    value = previous[key]
    if isinstance(value, dict) and "date" in value:
        return value["date"]
    return previous["date"]


def _measured_by(previous: dict, key: str) -> str | None:
    """The command that measured a stage's result in the last report, where known (reports
    before commit 6a7a41b named only their own command)."""
    commands = previous.get("section_commands", {})
    if key in commands:
        return commands[key]
    if _measured_on(previous, key) == previous["date"] and key not in previous.get(
        "carried_over", {}
    ):
        return previous.get("command")
    return None


def _save(report: dict, results: Path) -> None:
    """Write the page and its JSON (after every stage, so that a run cut off keeps its
    finished stages)."""
    pages.write(PAGE, report, markdown(report), results)


if __name__ == "__main__":
    raise SystemExit(main())
