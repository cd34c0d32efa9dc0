"""A metric that learns to match (thesis §4.3-4.4): the matching term, on held-out FAUST people.

Run from the repository root (``make learned-matching``)::

    python benchmarks/learned_matching.py [--steps 200] [--delta 5] [--pairs 12]
        [--stages held_out_base,saliency_base,train,selection,held_out,saliency,term]
        [--page-only]

1. ``train``: the bundled learned metric (``src/shapemetric/models/learned-metric``, the
   recommended recipe) fine-tuned for ``--steps`` steps with the matching term
   (``learned.model.matching_loss``, weight ``--delta``) added to the recipe's loss
   (``learned.training.train_model`` with ``initial``): the same gaze training shapes and
   FAUST people 0-6 as the recipe, so that the saliency terms keep being trained; the
   ground distances are geodesics between the pool's points on ``tr_reg_000``. Rate
   ``FINE_TUNE_RATE``, once divided by 10 halfway.
2. ``selection``: theta and the weight of the fine-tuned model's embeddings beside the
   spectral ones, and theta alone, chosen on FAUST pairs of training people only:
   ``_bench.learned.select_theta_weight`` on every ``SELECTION_EVERY``-th training pair, over
   ``SELECTION_THETAS`` (the library's two defaults and theta = 1, the metric's own affinity
   alone, which is what the matching term trains).
3. ``held_out_base`` and ``held_out``: the first ``--pairs`` test pairs of two different
   held-out people (7-9, ``_bench.peers.held_out_pairs``), each method through
   ``evaluate.matching.evaluate_faust`` (Princeton protocol, orientation test on, one scorer
   for all; the spectral map is ``shapemetric match``'s, ``matching.meshes.match_meshes``
   with its 120 eigenfunctions, and a learned metric's embeddings refine it as
   ``match --model`` does): spectral alone; spectral + the untrained control (all-zero
   metric) at its theta and weight (chosen on training pairs by the learned-metric
   benchmark: the library defaults); spectral + the bundled model at the library defaults;
   spectral + the fine-tuned model at its chosen setting; each learned metric's embeddings
   alone. Run
   once; nothing is chosen here. ``held_out_base`` holds the methods that do not depend on
   the fine-tuned model (it is kept when ``train`` reruns), ``held_out`` the fine-tuned
   model's.
4. ``saliency_base`` and ``saliency``: AUC (and LCC, NSS) on the 8 validation gaze shapes
   (``learned.data.gaze_split``, never trained on), for the bundled and the fine-tuned
   model (``_bench.learned.saliency_report``).
5. ``term``: the matching term itself on random pairs of held-out people (500 shared pool
   points), for the bundled model, the fine-tuned one and an all-zero metric: whether what
   was trained carries over to people never trained on, before any mesh embedding.

Each stage's result is kept as JSON under ``benchmarks/out/learned-matching/``; the page
(``docs/results/learned-matching.md`` and ``.json``, ``_bench.pages``) is written once
every stage has a result. ``--page-only`` re-renders it from its JSON. One thread throughout.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

from _bench import learned as lm  # noqa: E402
from _bench import machine, pages  # noqa: E402
from _bench.peers import held_out_pairs  # noqa: E402
from shapemetric.learned.embedding import ALONE_THETA, LEARNED_THETA  # noqa: E402
from shapemetric.learned.recipe import Recipe  # noqa: E402
from shapemetric.matching.embedding import ZOOMOUT_DIMENSION  # noqa: E402
from shapemetric.matching.joint import DEFAULT_WEIGHT  # noqa: E402

PAGE = pages.PAGES["learned-matching"]
REPO = Path(__file__).resolve().parent.parent
BUNDLED = REPO / "src" / "shapemetric" / "models" / "learned-metric"
STAGES = ("held_out_base", "saliency_base", "train", "selection", "held_out", "saliency", "term")
#: stages whose results do not depend on the fine-tuned model
MODEL_FREE = ("held_out_base", "saliency_base")
#: fine-tuning rate of the weights and the threshold: the recipe's first. At 3e-4 with
#: delta = 1 the matching term barely moved on the training pairs (0.406 in the first 20
#: steps, 0.388 in the last 20 of 200); with the matching term alone at 1e-3 it fell from
#: 0.44 to 0.17 in 12 steps on one training pair
FINE_TUNE_RATE = 1e-3
#: every this many-th training-people pair for the selection (the learned-metric report's is 16; 4
#: pairs here, what one shared CPU core affords)
SELECTION_EVERY = 48
SELECTION_THETAS = (0.001, 0.01, 1.0)
STEPS, DELTA, PAIRS = 200, 5.0, 12
#: random pairs of held-out people and points per shape for the matching term itself
TERM_PAIRS, TERM_POINTS = 20, 500
#: the held-out methods, in the page's order
METHODS = (
    "spectral",
    "spectral + untrained control",
    "spectral + bundled",
    "spectral + fine-tuned",
    "bundled alone",
    "fine-tuned alone",
)


def _stage_path(out: Path, stage: str) -> Path:
    return out / f"{stage}.json"


def _save_stage(out: Path, stage: str, result: dict) -> None:
    _stage_path(out, stage).write_text(json.dumps(result, indent=1) + "\n")


def _load_stage(out: Path, stage: str) -> dict | None:
    path = _stage_path(out, stage)
    return json.loads(path.read_text()) if path.is_file() else None


def _train(out: Path, steps: int, delta: float) -> dict:
    import shutil

    from shapemetric.learned.training import train_model

    model = out / "model"
    if model.exists():
        shutil.rmtree(model)
    recipe = Recipe(delta=delta, steps=steps, learning_rate=FINE_TUNE_RATE)
    cache = lm.CACHE / "learned"
    load_start, started = machine.load_average(), time.perf_counter()
    train_model(model, lm.GAZE, lm.FAUST, recipe, cache=cache, threads=1, initial=BUNDLED)
    seconds = time.perf_counter() - started
    rows = list(_losses(model))
    first, last = rows[: max(1, len(rows) // 10)], rows[-max(1, len(rows) // 10) :]

    def mean(block, key):
        return float(np.mean([float(r[key]) for r in block]))

    return {
        "model": str(model),
        "fingerprint": lm.model_fingerprint(model),
        "recipe": recipe.to_json(),
        "seconds": seconds,
        "load_start": load_start,
        "load_end": machine.load_average(),
        "first_tenth": {k: mean(first, k) for k in ("fitting", "matching", "loss")},
        "last_tenth": {k: mean(last, k) for k in ("fitting", "matching", "loss")},
        "validation": lm.last_validation(model),
        "bundled_validation": lm.last_validation(BUNDLED),
    }


def _losses(model: Path):
    import csv

    with open(model / "losses.csv") as handle:
        yield from csv.DictReader(handle)


def _selection(out: Path, model: Path) -> dict:
    """``_bench.learned.select_theta_weight`` on fewer pairs and with theta = 1 added."""
    result = lm.select_theta_weight(model, SELECTION_THETAS, SELECTION_EVERY)
    result["load_end"] = machine.load_average()
    return result


class _Embeddings:
    """shape -> embedding at one theta, per model; each shape's metric computed once for
    every theta asked of that model (then dropped: a 5k metric is 200 MB)."""

    def __init__(self, model, thetas):
        self.model, self.thetas, self.done = model, tuple(thetas), {}

    def at(self, theta: float):
        from shapemetric.learned.embedding import learned_embedding

        def embed(shape):
            key = (shape.vertices.tobytes(), shape.faces.tobytes())
            if key not in self.done:
                metric = lm.full_metric(self.model, shape)
                self.done[key] = {
                    t: learned_embedding(shape, self.model, t, metric=metric) for t in self.thetas
                }
            return self.done[key][theta]

        return embed


def _held_out(pairs: list, model: Path | None, chosen: dict | None) -> dict:
    """The held-out pairs: with ``model`` None the methods that do not depend on the
    fine-tuned model (``held_out_base``), else the fine-tuned model's at ``chosen``."""
    from shapemetric.evaluate.matching import evaluate_faust
    from shapemetric.learned.store import load_model

    # label: (first embedding, second embedding beside the spectral one, its weight, setting)
    if model is None:
        bundled = _Embeddings(load_model(BUNDLED), {LEARNED_THETA, ALONE_THETA})
        beside = {"theta": LEARNED_THETA, "weight": DEFAULT_WEIGHT}
        runs = {
            "spectral": (None, None, None, {}),
            "spectral + untrained control": (
                None,
                lm.untrained(LEARNED_THETA),
                DEFAULT_WEIGHT,
                beside,
            ),
            "spectral + bundled": (None, bundled.at(LEARNED_THETA), DEFAULT_WEIGHT, beside),
            "bundled alone": (bundled.at(ALONE_THETA), None, None, {"theta": ALONE_THETA}),
        }
    else:
        theta, weight = chosen["chosen"]["theta"], chosen["chosen"]["weight"]
        alone = chosen["chosen_alone"]["theta"]
        tuned = _Embeddings(load_model(model), {theta, alone})
        runs = {
            "spectral + fine-tuned": (
                None,
                tuned.at(theta),
                weight,
                {"theta": theta, "weight": weight},
            ),
            "fine-tuned alone": (tuned.at(alone), None, None, {"theta": alone}),
        }
    load_start, started = machine.load_average(), time.perf_counter()
    methods = {}
    for label, (first, extra, w, setting) in runs.items():
        result = evaluate_faust(
            lm.FAUST, pairs, m=ZOOMOUT_DIMENSION, embed=first, extra=extra, extra_weight=w
        )
        s = result["summary"]
        methods[label] = {
            **setting,
            "mean_error": s["mean_error"],
            "mirror_allowed_mean_error": s.get("symmetric", {}).get("mean_error"),
            "flipped_pairs": s.get("symmetric", {}).get("flipped_pairs"),
            "pairs": [
                {"source": p["source"], "target": p["target"], "mean_error": p["mean_error"]}
                for p in result["pairs"]
            ],
        }
        print(f"{label}: {s['mean_error']:.4f}", file=sys.stderr, flush=True)
    return {
        "pairs": [list(p) for p in pairs],
        "methods": methods,
        "seconds": time.perf_counter() - started,
        "load_start": load_start,
        "load_end": machine.load_average(),
    }


def _term(model: Path) -> dict:
    """The matching term itself on held-out people (``TERM_PAIRS`` random pairs of people
    7-9, ``TERM_POINTS`` shared pool points, a random order as in training, geodesics on the
    first held-out shape): the bundled, the fine-tuned and an all-zero metric."""
    import torch

    from shapemetric.datasets.faust import faust_shapes
    from shapemetric.learned import model as m
    from shapemetric.learned.data import cached_pools, faust_split
    from shapemetric.learned.features import scale_steps
    from shapemetric.learned.store import load_model
    from shapemetric.learned.training import pool_geodesics

    nets = {"bundled": load_model(BUNDLED), "fine-tuned": load_model(model)}
    features, config = nets["bundled"].features, nets["bundled"].config
    names = faust_split(faust_shapes(lm.FAUST))[1]
    pools = cached_pools(
        "faust",
        lm.FAUST,
        features,
        config["data"]["pool"],
        config["training"]["seed"],
        names=names,
        cache=lm.CACHE / "learned",
    )
    distances = pool_geodesics(lm.FAUST, names[0], pools[0].vertices)
    rng = np.random.default_rng(123)
    terms = {name: [] for name in (*nets, "all-zero metric")}
    with torch.no_grad():
        for _ in range(TERM_PAIRS):
            a, b = rng.choice(len(pools), 2, replace=False)
            rows = np.sort(rng.choice(len(pools[a].vertices), TERM_POINTS, replace=False))
            ground = torch.from_numpy(distances[rows[:, None], rows])
            order = torch.from_numpy(rng.permutation(TERM_POINTS))
            for name, learned in nets.items():
                metrics = [
                    learned.net(scale_steps(torch.from_numpy(p.raw[rows]), features))
                    for p in (pools[a], pools[b])
                ]
                terms[name].append(float(m.matching_loss(*metrics, ground, order=order)))
            zero = torch.zeros(TERM_POINTS, TERM_POINTS)
            terms["all-zero metric"].append(float(m.matching_loss(zero, zero, ground, order=order)))
    return {
        name: {"mean": float(np.mean(v)), "sem": float(np.std(v) / np.sqrt(len(v)))}
        for name, v in terms.items()
    }


def _saliency(out: Path, model: Path, name: str) -> dict:
    return {name: lm.saliency_report(model, out, f"saliency_{name}", methods=("learned",))}


def run(out: Path, stages: list[str], steps: int, delta: float, count: int) -> None:
    model = out / "model"
    for stage in stages:
        print(f"stage {stage}", file=sys.stderr, flush=True)
        if stage == "train":
            result = _train(out, steps, delta)
        elif stage == "selection":
            result = _selection(out, model)
        elif stage == "held_out_base":
            result = _held_out(held_out_pairs(lm.FAUST.resolve(), count), None, None)
        elif stage == "held_out":
            chosen = _load_stage(out, "selection")
            if chosen is None:
                raise SystemExit("held_out needs the selection stage's result first")
            result = _held_out(held_out_pairs(lm.FAUST.resolve(), count), model, chosen)
        elif stage == "term":
            result = _term(model)
        elif stage == "saliency_base":
            result = _saliency(out, BUNDLED, "bundled")
        else:
            result = _saliency(out, model, "fine-tuned")
        _save_stage(out, stage, result)


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/learned-matching.md.j2``)."""
    held = report["held_out"]
    methods = held["methods"]
    control = methods["spectral + untrained control"]
    tuned = methods["spectral + fine-tuned"]
    # each method's mean error against the control's, in per cent (none for the control)
    held_out = [
        (
            label,
            methods[label],
            None
            if label == "spectral + untrained control"
            else 100 * (methods[label]["mean_error"] / control["mean_error"] - 1),
        )
        for label in METHODS
    ]
    below = sum(
        x["mean_error"] < y["mean_error"]
        for x, y in zip(tuned["pairs"], control["pairs"], strict=True)
    )
    return pages.render_template(
        "learned-matching",
        report=report,
        t=report["train"],
        sel=report["selection"],
        held=held,
        methods=methods,
        held_out=held_out,
        below=below,
        gain=100 * (1 - tuned["mean_error"] / control["mean_error"]),
        term_pairs=TERM_PAIRS,
        term_points=TERM_POINTS,
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--steps", type=int, default=STEPS, help="fine-tuning steps")
    parser.add_argument("--delta", type=float, default=DELTA, help="matching term weight")
    parser.add_argument("--pairs", type=int, default=PAIRS, help="held-out pairs")
    parser.add_argument(
        "--stages",
        default=",".join(STAGES),
        help=f"stages to run, comma-separated, in this order: {', '.join(STAGES)}",
    )
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    chosen = pages.chosen_stages(parser, args.stages, STAGES)
    if args.steps < 1 or args.delta < 0 or args.pairs < 1:
        parser.error("--steps and --pairs should be >= 1, --delta >= 0")
    import torch

    torch.set_num_threads(1)
    record = pages.provenance(PAGE, argv)
    out = PAGE.out_for(args.results)
    out.mkdir(parents=True, exist_ok=True)
    if "train" in chosen:  # a new model: the other stages' old results are stale
        for stage in STAGES:
            if stage not in MODEL_FREE:
                _stage_path(out, stage).unlink(missing_ok=True)
    run(out, chosen, args.steps, args.delta, args.pairs)
    results = {stage: _load_stage(out, stage) for stage in STAGES}
    missing = [stage for stage, result in results.items() if result is None]
    if missing:
        print(f"no page yet: stages {', '.join(missing)} have no result", file=sys.stderr)
        return 0
    fingerprint = lm.model_fingerprint(out / "model")
    if results["train"]["fingerprint"] != fingerprint:
        raise SystemExit("the stages' results are of another model: rerun with train")
    if results["held_out_base"]["pairs"] != results["held_out"]["pairs"]:
        raise SystemExit("held_out_base and held_out ran on different pairs: rerun one")
    results["saliency"] = {**results.pop("saliency_base"), **results["saliency"]}
    base = results.pop("held_out_base")
    results["held_out"]["methods"] = {**base["methods"], **results["held_out"]["methods"]}
    results["held_out"]["base"] = {k: base[k] for k in ("seconds", "load_start", "load_end")}
    if set(STAGES) - set(chosen):
        record["note"] = (
            "the stages ran in separate invocations of the same model; this one ran "
            f"{', '.join(s for s in STAGES if s in chosen) or 'none'}"
        )
    report = {"provenance": record, **results}
    path = pages.write(PAGE, report, markdown(report), args.results)
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
