"""``shapemetric human ...``: body data, training, sampling and evaluation of the ch. 6 priors."""

from __future__ import annotations

import json
from pathlib import Path

from shapemetric.errors import InvalidInputError


def _positive(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value}")
    return value


def add_human(commands, parser_class) -> None:
    p = commands.add_parser("human", help="human body shape and pose priors (thesis ch. 6)")
    tasks = p.add_subparsers(dest="task", required=True, parser_class=parser_class)

    b = tasks.add_parser("bodies", help="sample realistic adult bodies from the anny model")
    b.add_argument("--n", type=_positive, required=True, help="number of bodies")
    b.add_argument("-o", "--output", required=True, help="output .npz")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(run=_run_bodies)

    t = tasks.add_parser("train", help="train shape and/or pose priors into a model folder")
    t.add_argument("--bodies", help="body set .npz from `human bodies`")
    t.add_argument("--poses", help="a .bvh file, a folder of .bvh files, or the CMU exp-map .npz")
    t.add_argument(
        "--pose-split",
        default="train",
        choices=("train", "test", "all"),
        help="clips to train on when the source has train/ and test/ clips "
        "(default train; a source without them needs 'all')",
    )
    t.add_argument("--fps", type=float, default=4.0, help="poses a second taken from each clip")
    t.add_argument("--out", required=True, help="model folder")
    t.add_argument("--steps", type=_positive, default=20000, help="training cycles")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument(
        "--method",
        choices=("latent", "geometry"),
        default="latent",
        help="latent: GANs in auto-encoder latent spaces (ours); geometry: the "
        "baseline GANs in the data spaces",
    )
    t.add_argument(
        "--representation",
        choices=("expmap", "rot6d", "euler"),
        default="expmap",
        help="pose rotation features (default expmap, measured best; see docs/decisions.md)",
    )
    t.add_argument("--checkpoint-every", type=_positive, default=2000)
    t.add_argument("--resume", action="store_true", help="continue the model in --out")
    t.add_argument("--device", default="cpu", help="torch device, e.g. cuda (default cpu)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(run=_run_train)

    s = tasks.add_parser("sample", help="draw bodies (PLY/OBJ) and poses (BVH) from a model")
    s.add_argument("--model", required=True, help="model folder from `human train`")
    s.add_argument("--n", type=_positive, required=True, help="number of samples")
    s.add_argument("-o", "--output", required=True, help="new output folder")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--format", choices=("ply", "obj"), default="ply", help="body mesh format")
    s.add_argument("--render", help="picture grid of (up to 12) samples, .png")
    s.set_defaults(run=_run_sample)

    e = tasks.add_parser("evaluate", help="Table 6.1 distances, coverage and plausibility")
    e.add_argument(
        "--model",
        action="append",
        required=True,
        help="model folder (repeat to compare, e.g. ours and the baseline)",
    )
    e.add_argument("--bodies", help="the training body set .npz")
    e.add_argument("--heldout-bodies", help="held-out body set .npz (another seed)")
    e.add_argument(
        "--poses",
        help="pose source; its test/ clips are the held-out poses unless --heldout-poses is given",
    )
    e.add_argument("--heldout-poses", help="held-out pose source")
    e.add_argument("--fps", type=float, default=4.0)
    e.add_argument("--samples", type=_positive, default=10000)
    e.add_argument("--seed", type=int, default=1)
    e.add_argument("--out", required=True, help="folder for human_priors.json and .md")
    e.set_defaults(run=_run_evaluate)


def _run_bodies(args) -> int:
    from shapemetric.cli import _output
    from shapemetric.human.bodies import sample_bodies, save_bodies

    out = _output(args.output, ".npz", "-o", [])
    bodies = sample_bodies(args.n, seed=args.seed, progress=not args.quiet)
    save_bodies(out, bodies)
    print(f"wrote {len(bodies)} bodies ({bodies.n_vertices} vertices each) to {out}")
    return 0


def _load_training_poses(source: str, split: str, fps: float):
    from shapemetric.human.poses import load_poses, split_poses

    return split_poses(load_poses(source, fps=fps), split)


def _run_train(args) -> int:
    from shapemetric.human.bodies import load_bodies
    from shapemetric.human.training import TrainSettings, train

    if args.bodies is None and args.poses is None:
        raise InvalidInputError("give --bodies, --poses or both")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out {out}: exists and is not a folder")
    settings = TrainSettings(
        steps=args.steps,
        seed=args.seed,
        method=args.method,
        representation=args.representation,
        checkpoint_every=args.checkpoint_every,
        device=_device(args.device),
    )
    bodies = load_bodies(args.bodies) if args.bodies else None
    poses = _load_training_poses(args.poses, args.pose_split, args.fps) if args.poses else None
    prior = train(out, bodies, poses, settings, resume=args.resume, progress=not args.quiet)
    seconds = prior.info.get("train_seconds", 0.0)
    print(f"trained {prior.method} priors for {settings.steps} steps ({seconds:.0f} s) in {out}")
    return 0


def _device(name: str) -> str:
    import torch

    try:
        device = torch.device(name)
        torch.zeros(1, device=device)
    except (RuntimeError, AssertionError) as error:
        raise InvalidInputError(f"--device {name}: not available ({error})") from None
    return name


def _run_sample(args) -> int:
    from shapemetric.cli import _check_renderer, _output
    from shapemetric.human.export import write_samples
    from shapemetric.human.prior import load_prior

    prior, _ = load_prior(Path(args.model))
    render = _output(args.render, ".png", "--render", [])
    _check_renderer(render)
    summary = write_samples(
        Path(args.output), prior, args.n, seed=args.seed, mesh_format=args.format, render=render
    )
    print(
        f"wrote {args.n} samples to {args.output}: "
        + ", ".join(summary[k] for k in ("bodies", "poses") if k in summary)
    )
    return 0


def _run_evaluate(args) -> int:
    from shapemetric.cli import _out_folder
    from shapemetric.files import atomic_path
    from shapemetric.human.bodies import load_bodies
    from shapemetric.human.evaluation import evaluate_bodies, evaluate_poses, markdown_table
    from shapemetric.human.prior import load_prior

    out = _out_folder(args.out)
    if bool(args.bodies) != bool(args.heldout_bodies):
        raise InvalidInputError("give both --bodies and --heldout-bodies, or neither")
    if not args.bodies and not args.poses:
        raise InvalidInputError("give --bodies/--heldout-bodies, --poses or both")
    models = {Path(m).name: load_prior(Path(m))[0] for m in args.model}
    bodies = heldout_bodies = poses = heldout_poses = None
    if args.bodies:
        bodies = load_bodies(args.bodies)
        heldout_bodies = load_bodies(args.heldout_bodies, faces=bodies.faces)
    if args.poses:
        if args.heldout_poses:
            poses = _load_training_poses(args.poses, "all", args.fps)
            heldout_poses = _load_training_poses(args.heldout_poses, "all", args.fps)
        else:
            poses = _load_training_poses(args.poses, "train", args.fps)
            heldout_poses = _load_training_poses(args.poses, "test", args.fps)
    results = {}
    for name, prior in models.items():
        result = {}
        if bodies is not None and prior.shape is not None:
            result["bodies"] = evaluate_bodies(
                prior, bodies, heldout_bodies, args.samples, seed=args.seed
            )
        if poses is not None and prior.pose is not None:
            result["poses"] = evaluate_poses(
                prior, poses, heldout_poses, args.samples, seed=args.seed
            )
        results[name] = result
    out.mkdir(exist_ok=True)
    table = markdown_table(results)
    with atomic_path(out / "human_priors.json") as tmp:
        tmp.write_text(json.dumps(results, indent=2) + "\n")
    with atomic_path(out / "human_priors.md") as tmp:
        tmp.write_text(table)
    print(table, end="")
    return 0
