"""``shapemetric learn train``: learn the unified metric of chapter 4 from saliency and matching
data (thesis §4.3-4.4)."""

from __future__ import annotations

import sys
from pathlib import Path

from shapemetric.errors import InvalidInputError

SALIENCY_SETS = ("vr-gaze",)
#: ``learned.data.TARGETS``, repeated so that the parser need not import numba (tested equal)
TARGETS = ("fixation", "salient", "smoothed")
MATCHING_SETS = ("faust",)
#: with ``--metric-scale mean`` the threshold is in units of the mean pair distance, about 6
#: times smaller than the largest entry of a 500-point draw (median 6.4, 4.8-9.6, on 9
#: training gaze shapes, the reported model): its default Adam rate is this much larger, so
#: that it moves at the same pace relative to the metric
MEAN_SCALE_THRESHOLD_PACE = 6.0


def add_learn(commands, parser_class) -> None:
    p = commands.add_parser("learn", help="learn the unified saliency + matching metric (ch. 4)")
    tasks = p.add_subparsers(dest="task", required=True, parser_class=parser_class)
    t = tasks.add_parser(
        "train",
        help="train a metric model folder",
        description="Train the learned metric on the training split of a saliency set (and of "
        "a matching set when beta or gamma > 0). The validation shapes are never trained on.",
    )
    t.add_argument(
        "--saliency", nargs=2, metavar=("NAME", "DIR"), required=True, help="vr-gaze and its folder"
    )
    t.add_argument(
        "--matching",
        nargs=2,
        metavar=("NAME", "DIR"),
        help="faust and the folder holding vtx_5k/ (needed when beta or gamma > 0)",
    )
    t.add_argument("--out", required=True, help="model folder (new, or with --resume)")
    t.add_argument("--alpha", type=float, default=1.0, help="saliency fitting weight (1)")
    t.add_argument("--beta", type=float, default=0.02, help="saliency consistency weight (.02)")
    t.add_argument("--gamma", type=float, default=0.02, help="metric consistency weight (.02)")
    t.add_argument("--steps", type=int, default=2000, help="SGD steps (default 2000)")
    t.add_argument("--points", type=int, default=500, help="points per shape and step (500)")
    t.add_argument(
        "--pool",
        type=int,
        default=3000,
        help="points per shape whose inputs are computed once (3000)",
    )
    t.add_argument("--seed", type=int, default=0)
    t.add_argument(
        "--target",
        choices=TARGETS,
        default=TARGETS[0],
        help="saliency target per point: stored fixation times, salient labels, or the times "
        f"smoothed over the shape (default {TARGETS[0]})",
    )
    t.add_argument(
        "--embedding",
        default="rnn",
        choices=("rnn", "mlp-single", "mlp-shared", "mlp-multiple"),
        help="multi-scale embedding (Fig. 4.7): ours, or an MLP baseline",
    )
    t.add_argument("--hidden", type=int, default=256, help="embedding width (256)")
    t.add_argument(
        "--no-threshold",
        action="store_true",
        help="no learned soft threshold (eq. 4.5), for the ablation",
    )
    t.add_argument(
        "--metric-scale",
        choices=("largest", "mean"),
        default="largest",
        help="what the pooled metric is divided by before the soft threshold: its largest "
        "entry (default) or its mean entry, which does not grow with the points of a draw",
    )
    t.add_argument(
        "--extra",
        default="",
        help="extra input channels, comma-separated: height, normal, visibility (these three "
        "are not rotation invariant), openness (rotation invariant)",
    )
    t.add_argument("--optimiser", choices=("sgd", "adam"), default="adam")
    t.add_argument(
        "--learning-rate",
        type=float,
        default=None,
        help="weights' rate (default 0.1 for sgd as the thesis, 1e-3 for adam)",
    )
    t.add_argument(
        "--threshold-learning-rate",
        type=float,
        default=None,
        help="the soft threshold's rate (default 1e-4 for sgd as the thesis, the weights' rate "
        f"for adam, {MEAN_SCALE_THRESHOLD_PACE:g} times that with --metric-scale mean)",
    )
    t.add_argument(
        "--decays",
        type=int,
        default=1,
        help="times the rates are divided by 10, evenly spaced (default 1)",
    )
    t.add_argument("--cache", help="folder to keep the computed inputs in, for later runs")
    t.add_argument("--resume", action="store_true", help="continue the model in --out")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(run=_run_train)


def _folder(path: str, what: str) -> Path:
    folder = Path(path)
    if not folder.is_dir():
        raise InvalidInputError(f"{folder}: no such folder ({what})")
    return folder


def _run_train(args) -> int:
    try:
        import torch  # noqa: F401
    except ImportError:
        raise InvalidInputError(
            "learn train needs torch: pip install 'shapemetric[torch]'"
        ) from None
    from shapemetric.evaluate.readers.faust import faust_shapes
    from shapemetric.evaluate.readers.vr_gaze import read_vr_gaze
    from shapemetric.learned.data import cached_pools, faust_split, gaze_split
    from shapemetric.learned.features import FeatureSettings
    from shapemetric.learned.store import NetworkSettings
    from shapemetric.learned.training import Trainer, TrainSettings, data_fingerprint, train

    kind, saliency_dir = args.saliency
    if kind not in SALIENCY_SETS:
        raise InvalidInputError(
            f"--saliency {kind}: unknown; choose from {', '.join(SALIENCY_SETS)}"
        )
    saliency_dir = _folder(saliency_dir, "--saliency")
    extra = tuple(e.strip() for e in args.extra.split(",") if e.strip())
    features = FeatureSettings(grid=192, extra=extra)
    network = NetworkSettings(
        hidden=args.hidden,
        embedding=args.embedding,
        threshold=not args.no_threshold,
        scale=args.metric_scale,
    )
    if args.hidden < 2:
        raise InvalidInputError(f"--hidden should be >= 2, is {args.hidden}")
    if args.pool < args.points:
        raise InvalidInputError(f"--pool ({args.pool}) should be >= --points ({args.points})")
    rate = args.learning_rate or (0.1 if args.optimiser == "sgd" else 1e-3)
    threshold_rate = args.threshold_learning_rate
    if threshold_rate is None:
        threshold_rate = 1e-4 if args.optimiser == "sgd" else rate
        if args.metric_scale == "mean":
            threshold_rate *= MEAN_SCALE_THRESHOLD_PACE
    if threshold_rate <= 0:
        raise InvalidInputError(f"--threshold-learning-rate should be > 0, is {threshold_rate}")
    settings = TrainSettings(
        alpha=args.alpha,
        beta=args.beta,
        gamma=args.gamma,
        steps=args.steps,
        points=args.points,
        seed=args.seed,
        optimiser=args.optimiser,
        learning_rate=rate,
        threshold_learning_rate=threshold_rate,
        decays=args.decays,
    )
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out {out}: exists and is not a folder")
    if not args.resume and out.is_dir() and any(out.iterdir()):
        raise InvalidInputError(f"--out {out}: exists and is not empty (use --resume)")
    matching_dir = None
    if settings.uses_matching:
        if args.matching is None:
            raise InvalidInputError("beta or gamma > 0 needs --matching faust DIR")
        name, matching_dir = args.matching
        if name not in MATCHING_SETS:
            raise InvalidInputError(f"--matching {name}: unknown; choose from faust")
        matching_dir = _folder(matching_dir, "--matching")

    progress = not args.quiet
    names = [s.name for s in read_vr_gaze(saliency_dir)]
    train_names, validation_names = gaze_split(names)
    pools = cached_pools(
        "vr-gaze",
        saliency_dir,
        features,
        args.pool,
        args.seed,
        cache=args.cache,
        progress=progress,
        target=args.target,
    )
    saliency = [p for p in pools if p.name in train_names]
    validation = [p for p in pools if p.name in validation_names]
    matching, matching_names = [], []
    if matching_dir is not None:
        matching_names = faust_split(faust_shapes(matching_dir))[0]
        matching = cached_pools(
            "faust",
            matching_dir,
            features,
            args.pool,
            args.seed,
            names=matching_names,
            cache=args.cache,
            progress=progress,
        )
    provenance = {
        "saliency": {
            "dataset": kind,
            "folder": str(saliency_dir.resolve()),
            "train": train_names,
            "validation": validation_names,
            "target": args.target,
        },
        "matching": None
        if matching_dir is None
        else {"dataset": "faust", "folder": str(matching_dir.resolve()), "train": matching_names},
        "pool": args.pool,
        "fingerprint": data_fingerprint(pools + matching),
    }
    trainer = Trainer(features, network, settings, saliency, validation, matching)
    train(trainer, out, provenance, resume=args.resume, progress=progress)
    if not args.quiet:
        print(f"wrote the model to {out}", file=sys.stderr)
    return 0
