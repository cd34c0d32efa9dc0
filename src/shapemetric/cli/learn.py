"""``shapemetric learn train``: learn the unified metric of chapter 4 from saliency and
matching data (thesis §4.3-4.4). The recipe and its defaults are the library's
(``learned.recipe.Recipe``); this module only maps options onto it. ``shapemetric learn
descriptors``: train the matcher's descriptor network (``learned.descriptor_training``)."""

from __future__ import annotations

from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts


def configure(verb: str, p) -> None:
    from shapemetric.learned.recipe import (
        EMBEDDINGS,
        METRIC_SCALES,
        TARGETS,
        TRAINING_THREADS,
        Recipe,
    )

    d = Recipe()
    tasks = p.add_subparsers(dest="task", required=True, parser_class=common.Parser)
    t = tasks.add_parser(
        "train",
        help="train a metric model folder",
        description="Train the learned metric on the training split of a saliency set (and of "
        "a matching set when beta, gamma or delta > 0). The validation shapes are never trained "
        "on. The defaults are the recommended recipe. " + common.TRAIN_RULE,
    )
    opts.add_dataset(t, ("vr-gaze", "faust"), repeat=True)
    t.add_argument(
        "-o", "--out", required=True, help="model folder (new or empty, or with --resume)"
    )
    t.add_argument("--alpha", type=float, default=d.alpha, help="saliency fitting weight")
    t.add_argument("--beta", type=float, default=d.beta, help="saliency consistency weight")
    t.add_argument("--gamma", type=float, default=d.gamma, help="metric consistency weight")
    t.add_argument(
        "--delta",
        type=float,
        default=d.delta,
        help="matching weight: the expected geodesic error of the soft map between the "
        "eigenvectors of S = 1 - M on FAUST pairs (0: off)",
    )
    t.add_argument("--steps", type=opts.positive, default=d.steps, help="optimiser steps")
    t.add_argument(
        "--points", type=opts.positive, default=d.points, help="points per shape and step"
    )
    t.add_argument(
        "--pool",
        type=opts.positive,
        default=d.pool,
        help="points per shape whose inputs are computed once",
    )
    t.add_argument("--seed", type=opts.non_negative, default=d.seed, help="random seed")
    t.add_argument(
        "--threads",
        type=opts.positive,
        default=TRAINING_THREADS,
        help="torch threads of the training: the weights depend on them, so the default is a "
        "fixed number, not the machine's cores; the same command, seed and threads on the same "
        "machine give the same weights",
    )
    t.add_argument(
        "--target",
        choices=TARGETS,
        default=d.target,
        help="saliency target per point: stored fixation times, salient labels, or the times "
        "smoothed over the shape",
    )
    t.add_argument(
        "--embedding",
        default=d.embedding,
        choices=EMBEDDINGS,
        help="multi-scale embedding (Fig. 4.7): ours, or an MLP baseline",
    )
    t.add_argument("--hidden", type=int, default=d.hidden, help="embedding width")
    t.add_argument(
        "--no-threshold",
        action="store_true",
        help="no learned soft threshold (eq. 4.5), for the ablation",
    )
    t.add_argument(
        "--metric-scale",
        choices=METRIC_SCALES,
        default=d.metric_scale,
        help="what the pooled metric is divided by before the soft threshold: its largest "
        "entry, or its mean entry, which does not grow with the points of a draw",
    )
    t.add_argument(
        "--extra",
        default=",".join(d.extra),
        help="extra input channels, comma-separated (empty for none): height, normal, "
        "visibility (these three depend on the up axis), openness (rotation invariant)",
    )
    t.add_argument("--optimiser", choices=("sgd", "adam"), default=d.optimiser, help="optimiser")
    t.add_argument(
        "--learning-rate",
        type=float,
        default=None,
        help="weights' rate (default: 0.1 for sgd as the thesis, 1e-3 for adam)",
    )
    t.add_argument(
        "--threshold-learning-rate",
        type=float,
        default=None,
        help="the soft threshold's rate (default: 1e-4 for sgd as the thesis, the weights' rate "
        "for adam, 6 times that with --metric-scale mean)",
    )
    t.add_argument(
        "--decays",
        type=opts.non_negative,
        default=d.decays,
        help="times the rates are divided by 10, evenly spaced",
    )
    t.add_argument("--cache", help="folder to keep the computed inputs in, for later runs")
    t.add_argument(
        "--up",
        type=opts.up_axis,
        default=d.up,
        help="the training shapes' up axis (x, y, z, -x, -y, -z): they are turned to the "
        "model's before their inputs are computed, and the model assumes it of a shape given "
        "without --up; y is the gaze and FAUST data's",
    )
    t.add_argument("--resume", action="store_true", help="continue the model in --out")
    opts.add_json(t)
    opts.add_quiet(t)
    t.set_defaults(run=run_train)
    _configure_descriptors(tasks)


def _configure_descriptors(tasks) -> None:
    from shapemetric.learned.descriptor_training import DescriptorSettings
    from shapemetric.learned.recipe import TRAINING_THREADS

    d = DescriptorSettings()
    t = tasks.add_parser(
        "descriptors",
        help="train the matcher's descriptor network",
        description="Train the point descriptors that `shapemetric match` uses by default on "
        "FAUST's training shapes 0-79 (the test shapes 80-99 are never read): a diffusion "
        "network on the wave kernel signature, each point asked for its own point or its "
        "mirror image on another shape. Writes OUT/network.npz and OUT/training.json (the "
        "settings, the command and the loss of every step). The model folder must be new or "
        "empty.",
    )
    opts.add_dataset(t, ("faust",))
    t.add_argument("-o", "--out", required=True, help="model folder (new or empty)")
    t.add_argument("--steps", type=opts.positive, default=d.steps, help="optimiser steps")
    t.add_argument("--width", type=opts.positive, default=d.width, help="channels per point")
    t.add_argument("--blocks", type=opts.positive, default=d.blocks, help="diffusion blocks")
    t.add_argument(
        "--dimension", type=opts.positive, default=d.dimension, help="descriptors per point"
    )
    t.add_argument("--seed", type=opts.non_negative, default=d.seed, help="random seed")
    t.add_argument(
        "--threads",
        type=opts.positive,
        default=TRAINING_THREADS,
        help="torch threads: the weights depend on them, so the default is a fixed number",
    )
    opts.add_json(t)
    opts.add_quiet(t)
    t.set_defaults(run=run_descriptors)


def run_descriptors(args) -> int:
    import dataclasses
    import json

    from shapemetric.errors import InvalidInputError
    from shapemetric.files import atomic_folder
    from shapemetric.learned.descriptor_training import (
        FAUST_TRAINING,
        DescriptorSettings,
        faust_training_shapes,
        settings_record,
    )
    from shapemetric.matching.descriptor_net import NETWORK_FILE
    from shapemetric.progress import progress_bar

    out = common.out_folder(args.out)
    folder = opts.datasets(args.dataset, ("faust",))["faust"]
    settings = dataclasses.replace(
        DescriptorSettings(),
        steps=args.steps,
        width=args.width,
        blocks=args.blocks,
        dimension=args.dimension,
        seed=args.seed,
    )
    try:
        import torch
    except ImportError:
        raise InvalidInputError(
            "learn descriptors needs torch: pip install 'shapemetric[torch]'"
        ) from None
    from shapemetric.learned.descriptor_training import train_descriptor_net

    torch.set_num_threads(args.threads)
    show = common.progress(args)
    with progress_bar(len(FAUST_TRAINING), "embedding", show, unit="shape") as bar:
        shapes = faust_training_shapes(folder, progress=lambda: bar.update(1))
    with progress_bar(settings.steps, "training", show, unit="step") as bar:
        network, losses = train_descriptor_net(shapes, settings, step=lambda: bar.update(1))
    record = {
        "settings": settings_record(settings),
        "threads": args.threads,
        "torch": torch.__version__,
        "shapes": [s.name for s in shapes],
        "command": _command_line(args),
        "losses": [round(v, 6) for v in losses],
    }
    with atomic_folder(out) as staging:
        network.save(staging / NETWORK_FILE)
        (staging / "training.json").write_text(json.dumps(record, indent=1) + "\n")
    if args.json:
        common.emit(json.dumps({"model": str(out), "settings": record["settings"]}))
    common.note(args, f"wrote the descriptor network to {out}")
    return 0


def _check_options(args) -> None:
    """The recipe's checks, in the options' names."""
    import math

    from shapemetric.errors import InvalidInputError
    from shapemetric.learned.features import EXTRA_CHANNELS

    def number(value) -> bool:
        return value is not None and math.isfinite(value)

    checks = [
        (number(args.alpha) and args.alpha >= 0, f"--alpha should be >= 0, is {args.alpha}"),
        (number(args.beta) and args.beta >= 0, f"--beta should be >= 0, is {args.beta}"),
        (number(args.gamma) and args.gamma >= 0, f"--gamma should be >= 0, is {args.gamma}"),
        (number(args.delta) and args.delta >= 0, f"--delta should be >= 0, is {args.delta}"),
        (args.hidden >= 2, f"--hidden should be >= 2, is {args.hidden}"),
        (
            args.pool >= args.points,
            f"--pool ({args.pool}) should be >= --points ({args.points})",
        ),
    ]
    for option, rate in (
        ("--learning-rate", args.learning_rate),
        ("--threshold-learning-rate", args.threshold_learning_rate),
    ):
        checks.append(
            (rate is None or (number(rate) and rate > 0), f"{option} should be > 0, is {rate}")
        )
    unknown = [e.strip() for e in args.extra.split(",") if e.strip() not in ("", *EXTRA_CHANNELS)]
    checks.append(
        (
            not unknown,
            f"--extra {unknown[0] if unknown else ''!r}: unknown; choose from "
            f"{', '.join(EXTRA_CHANNELS)}",
        )
    )
    for ok, message in checks:
        if not ok:
            raise InvalidInputError(message)


def _command_line(args) -> str | None:
    """The command line of this run as the model records it (None where the arguments were
    not given by ``cli.main``)."""
    import shlex

    argv = getattr(args, "argv", None)
    return None if argv is None else shlex.join(["shapemetric", *argv])


def run_train(args) -> int:
    import json

    from shapemetric.errors import InvalidInputError
    from shapemetric.learned.recipe import Recipe

    out = common.out_folder(args.out, force=args.resume, hint="--resume")
    found = opts.datasets(args.dataset, ("vr-gaze", "faust"))
    if "vr-gaze" not in found:
        raise InvalidInputError("learn train needs --dataset vr-gaze DIR (the saliency data)")
    _check_options(args)
    recipe = Recipe(
        alpha=args.alpha,
        beta=args.beta,
        gamma=args.gamma,
        delta=args.delta,
        steps=args.steps,
        points=args.points,
        pool=args.pool,
        seed=args.seed,
        target=args.target,
        embedding=args.embedding,
        hidden=args.hidden,
        threshold=not args.no_threshold,
        metric_scale=args.metric_scale,
        extra=tuple(e.strip() for e in args.extra.split(",") if e.strip()),
        optimiser=args.optimiser,
        learning_rate=args.learning_rate,
        threshold_learning_rate=args.threshold_learning_rate,
        decays=args.decays,
        up=args.up,
    )
    if recipe.uses_matching and "faust" not in found:
        raise InvalidInputError("--beta, --gamma or --delta > 0 needs --dataset faust DIR")
    try:
        from shapemetric.learned.training import train_model
    except ImportError:
        raise InvalidInputError(
            "learn train needs torch: pip install 'shapemetric[torch]'"
        ) from None
    train_model(
        out,
        found["vr-gaze"],
        found.get("faust"),
        recipe,
        cache=args.cache,
        resume=args.resume,
        progress=common.progress(args),
        threads=args.threads,
        command=_command_line(args),
    )
    if args.json:
        common.emit(json.dumps({"model": str(out), "recipe": recipe.to_json()}))
    common.note(args, f"wrote the model to {out}")
    return 0
