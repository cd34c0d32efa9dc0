"""``shapemetric human ...``: body data, training, sampling and evaluation of the chapter 6
priors."""

from __future__ import annotations

import json

from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts

#: the pose-prior literature's protocol, as `human.evaluation.REALISM_SETS` and
#: `REALISM_SET_SIZE` (literals here: the parser does not import the library; a test checks)
REALISM_SETS = 20
REALISM_SET_SIZE = 500


def configure(verb: str, p) -> None:
    tasks = p.add_subparsers(dest="task", required=True, parser_class=common.Parser, metavar="TASK")

    b = tasks.add_parser(
        "bodies",
        help="sample realistic adult bodies from the anny model",
        description="Sample realistic adult bodies (ages 18-80, WHO-calibrated heights and "
        "weights) from the anny body model, in its rest A-pose, into a body set .npz for "
        "`human train` and `human evaluate`. " + common.FILE_RULE,
    )
    b.add_argument("--n", type=opts.positive, required=True, help="number of bodies")
    b.add_argument("-o", "--output", required=True, help="output .npz")
    b.add_argument("--seed", type=opts.non_negative, default=0, help="random seed")
    opts.add_json(b)
    opts.add_quiet(b)
    b.set_defaults(run=run_bodies)

    t = tasks.add_parser(
        "train",
        help="train shape and/or pose priors into a model folder",
        description="Train the auto-encoders and latent GANs (or the geometry-space baseline) "
        "on a body set and/or poses. " + common.TRAIN_RULE,
    )
    t.add_argument("--bodies", help="body set .npz from `human bodies`")
    t.add_argument("--poses", help="a .bvh file, a folder of .bvh files, or the CMU exp-map .npz")
    t.add_argument(
        "--pose-split",
        default="auto",
        choices=("auto", "train", "test", "all"),
        help="clips to train on: auto takes the train/ clips when the source has train/ and "
        "test/ clips, and every clip otherwise",
    )
    t.add_argument("--fps", type=_fps, default=4.0, help="poses a second taken from each clip")
    t.add_argument(
        "-o", "--out", required=True, help="model folder (new or empty, or with --resume)"
    )
    t.add_argument("--steps", type=opts.positive, default=20000, help="training cycles")
    t.add_argument("--seed", type=opts.non_negative, default=0, help="random seed")
    t.add_argument(
        "--method",
        choices=("latent", "geometry"),
        default="latent",
        help="latent: GANs in auto-encoder latent spaces (ours); geometry: the baseline GANs "
        "in the data spaces",
    )
    t.add_argument(
        "--representation",
        choices=("expmap", "rot6d", "euler"),
        default="expmap",
        help="pose rotation features (expmap measured best; see the decisions)",
    )
    t.add_argument(
        "--checkpoint-every", type=opts.positive, default=2000, help="cycles between checkpoints"
    )
    t.add_argument("--resume", action="store_true", help="continue the model in --out")
    t.add_argument("--device", default="cpu", help="torch device, e.g. cuda")
    opts.add_json(t)
    opts.add_quiet(t)
    t.set_defaults(run=run_train)

    s = tasks.add_parser(
        "sample",
        help="draw bodies (PLY/OBJ), poses (BVH) and posed, rigged bodies (glb) from a model",
        description="Draw samples from a trained model into a new (or empty) folder: "
        "bodies/ (rest-pose meshes), poses.bvh (one pose a frame), samples.npz; with --posed "
        "also posed/ (each body in a sampled pose, skinned by anny: a mesh and a rigged .glb "
        "for Blender). With --force, a non-empty folder is written into.",
    )
    s.add_argument(
        "--model",
        help="model folder from `human train`; the bundled human-priors when not given",
    )
    s.add_argument("--n", type=opts.positive, required=True, help="number of samples")
    opts.add_out_folder(s, "output folder", flags=("-o", "--output"))
    s.add_argument("--seed", type=opts.non_negative, default=0, help="random seed")
    s.add_argument("--format", choices=("ply", "obj"), default="ply", help="body mesh format")
    s.add_argument(
        "--render", help="picture grid of (up to 12) samples, .png (posed bodies with --posed)"
    )
    s.add_argument(
        "--posed",
        action="store_true",
        help="also pose each body (needs a model with body and pose priors, and anny)",
    )
    s.add_argument(
        "--view",
        choices=("front", "side", "both"),
        default="front",
        help="what --render draws of each body or pose: its front, its side (seen from its "
        "right) or both side by side (default front)",
    )
    opts.add_force(s)
    opts.add_json(s)
    opts.add_quiet(s)
    s.set_defaults(run=run_sample)

    e = tasks.add_parser(
        "evaluate",
        help="Table 6.1 distances, coverage, precision/recall, APD, FID, C2ST and plausibility",
        description="Measure priors against training and held-out data (Table 6.1 distances, "
        "precision/recall, pose diversity (APD) and a Fréchet distance on joint positions, "
        "and, as the pose-prior literature does, a classifier two-sample test (C2ST) and "
        "FID, APD and d_NN over sets of samples, with real poses as a reference row); writes "
        "OUT/human_priors.json and OUT/human_priors.md. " + common.OVERWRITE_RULE,
    )
    e.add_argument(
        "--model",
        action="append",
        help="model folder (repeat to compare, e.g. ours and the baseline); the bundled "
        "human-priors when not given ('default' names it among others)",
    )
    e.add_argument("--bodies", help="the training body set .npz")
    e.add_argument("--heldout-bodies", help="held-out body set .npz (another seed)")
    e.add_argument(
        "--poses",
        help="pose source; its test/ clips are the held-out poses unless --heldout-poses is given",
    )
    e.add_argument("--heldout-poses", help="held-out pose source")
    e.add_argument("--fps", type=_fps, default=4.0, help="poses a second taken from each clip")
    e.add_argument("--samples", type=opts.positive, default=10000, help="samples per prior")
    e.add_argument("--seed", type=opts.non_negative, default=1, help="random seed")
    e.add_argument(
        "--sets",
        type=opts.non_negative,
        default=REALISM_SETS,
        help="sets of sampled poses for the pose-prior literature's measures: FID, APD and "
        "d_NN over the sets, and the C2ST on the first 5 (needs scikit-learn) (default "
        f"{REALISM_SETS}; 0 leaves them out)",
    )
    e.add_argument(
        "--set-size",
        type=opts.positive,
        default=REALISM_SET_SIZE,
        help=f"poses a set (default {REALISM_SET_SIZE})",
    )
    opts.add_out_folder(e, "folder for human_priors.json and human_priors.md")
    opts.add_force(e)
    opts.add_json(e)
    opts.add_quiet(e)
    e.set_defaults(run=run_evaluate)

    a = tasks.add_parser(
        "animate",
        help="a smooth motion through the pose latent space (.glb or .bvh)",
        description="Decode a path through the pose prior's latent space between key poses "
        "(sampled, or the frames of --poses) into a motion of --frames frames: .bvh on the "
        "model's skeleton, or .glb with a sampled body rigged, skinned and animated. No frame "
        "changes any joint by more than real motion capture does at the same frame rate (its "
        "99th percentile). In a .glb, a sampled key pose that puts one part of the body "
        "through another more than real motion capture does (its 99th percentile) is drawn "
        "again. " + common.FILE_RULE,
    )
    a.add_argument(
        "--model", help="model folder from `human train`; the bundled human-priors when not given"
    )
    a.add_argument("--frames", type=_frames, required=True, help="number of frames (>= 2)")
    a.add_argument("-o", "--output", required=True, help="output .glb or .bvh")
    a.add_argument("--fps", type=_fps, default=30.0, help="frames a second")
    a.add_argument(
        "--keys",
        type=_keys,
        help="number of sampled key poses (default: one a second of motion, at least 2)",
    )
    a.add_argument(
        "--poses", help="a .bvh on the model's skeleton whose frames are the key poses, in order"
    )
    a.add_argument("--seed", type=opts.non_negative, default=0, help="seed of key poses and body")
    opts.add_json(a)
    opts.add_quiet(a)
    a.set_defaults(run=run_animate)

    r = tasks.add_parser(
        "retarget",
        help="a motion-capture clip (CMU joint names) on an anny body (.glb or .bvh)",
        description="Put a motion-capture clip whose skeleton has CMU joint names (CMU's BVH "
        "files: Hips, LeftUpLeg, LeftArm, ...; any frame rate) on an anny body: a .glb of the "
        "body rigged, skinned and animated for the clip's duration, or a .bvh of the animation "
        "on the body's own skeleton (y up, metres). Root motion is kept, scaled to the body's "
        "legs, and the motion stands on the floor: its lowest point over all frames at height "
        "0, its origin between the first frame's feet. Clips of up to 100000 frames are read "
        "and up to 30000 written. " + common.FILE_RULE,
    )
    r.add_argument("clip", help="the motion-capture clip, .bvh")
    r.add_argument("-o", "--output", required=True, help="output .glb or .bvh")
    body = r.add_mutually_exclusive_group()
    body.add_argument(
        "--body", help="a rest body on anny's topology (.ply/.obj from `human sample`)"
    )
    body.add_argument(
        "--seed",
        type=opts.non_negative,
        help="draw the body from the body prior with this seed, as `human animate` does "
        "(default: 0)",
    )
    r.add_argument(
        "--model",
        help="model folder whose body prior draws the --seed body; the bundled human-priors "
        "when not given",
    )
    r.add_argument(
        "--fps",
        type=_fps,
        help="frames a second written, the clip resampled (rotations along the shortest arc, "
        "the root linearly); default: the clip's own",
    )
    opts.add_json(r)
    opts.add_quiet(r)
    r.set_defaults(run=run_retarget)


def run_bodies(args) -> int:
    from shapemetric.human.bodies import GRID_STEP, sample_bodies, save_bodies

    out = common.output(args.output, ".npz", "-o", [])
    bodies = sample_bodies(args.n, seed=args.seed, progress=common.progress(args))
    save_bodies(out, bodies)
    size = out.stat().st_size
    if args.json:
        common.emit(
            json.dumps(
                {
                    "output": str(out),
                    "bodies": len(bodies),
                    "n_vertices": int(bodies.n_vertices),
                    "seed": args.seed,
                    "bytes": size,
                    "grid_step_m": GRID_STEP,
                }
            )
        )
    common.note(
        args,
        f"wrote {len(bodies)} bodies ({bodies.n_vertices} vertices each) to {out}: "
        f"{size / 1e6:.3g} MB, coordinates within {GRID_STEP / 2 * 1e3:g} mm",
    )
    return 0


def _at_least_two(what: str):
    """An argparse type: a whole number of ``what`` (frames, key poses), at least 2."""

    def parse(text: str) -> int:
        import argparse

        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < 2:
            raise argparse.ArgumentTypeError(f"a motion needs at least 2 {what}, got {value}")
        return value

    return parse


_frames, _keys = _at_least_two("frames"), _at_least_two("key poses")


def _fps(text: str) -> float:
    import argparse
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"should be a number > 0, got {text}")
    return value


def _poses(source: str, split: str, fps: float, option: str = "--poses", fix: str = ""):
    """The poses of one split of ``source``, with the options in any message; ``fix`` says
    what to do when the source has no train/test split."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.human.poses import has_split, load_poses, split_poses

    try:
        poses = load_poses(source, fps=fps)
    except InvalidInputError as error:
        if str(error).startswith("sampling at"):
            raise InvalidInputError(f"--fps {fps:g}: {error}") from None
        raise
    if split == "auto":
        split = "train" if has_split(poses) else "all"
    if split != "all" and not has_split(poses):
        raise InvalidInputError(
            f"{option} {source}: its clips are not split into train/ and test/ folders; {fix}"
        )
    return split_poses(poses, split)


def _torch(verb: str):
    """torch, or a one-line message saying how to install it."""
    from shapemetric.errors import InvalidInputError

    try:
        import torch
    except ImportError:
        raise InvalidInputError(
            f"human {verb} needs torch: pip install 'shapemetric[human]'"
        ) from None
    return torch


def _device(name: str) -> str:
    from shapemetric.errors import InvalidInputError

    torch = _torch("train")
    try:
        device = torch.device(name)
        torch.zeros(1, device=device)
    except (RuntimeError, AssertionError) as error:
        raise InvalidInputError(f"--device {name}: not available ({error})") from None
    return name


def run_train(args) -> int:
    from shapemetric.errors import InvalidInputError
    from shapemetric.human.bodies import load_bodies

    if args.bodies is None and args.poses is None:
        raise InvalidInputError("give --bodies, --poses or both")
    out = common.out_folder(args.out, force=args.resume, hint="--resume")
    bodies = load_bodies(args.bodies) if args.bodies else None
    poses = None
    if args.poses:
        fix = "use --pose-split all (or auto)"
        poses = _poses(args.poses, args.pose_split, args.fps, fix=fix)
    device = _device(args.device)
    from shapemetric.human.training import TrainSettings, train

    settings = TrainSettings(
        steps=args.steps,
        seed=args.seed,
        method=args.method,
        representation=args.representation,
        checkpoint_every=args.checkpoint_every,
        device=device,
    )
    import time

    started = time.perf_counter()
    prior = train(out, bodies, poses, settings, resume=args.resume, progress=common.progress(args))
    seconds = time.perf_counter() - started  # this run's, data loading excluded
    if args.json:
        common.emit(
            json.dumps(
                {
                    "model": str(out),
                    "method": prior.method,
                    "steps": settings.steps,
                    "seconds": round(float(seconds), 1),
                }
            )
        )
    common.note(
        args,
        f"trained {prior.method} priors to step {settings.steps} ({_duration(seconds)}) in {out}",
    )
    return 0


def _duration(seconds: float) -> str:
    """``0.42 s``, ``12.3 s``, ``95 s``: enough digits that a short run does not read 0."""
    if seconds < 1:
        return f"{seconds:.2f} s"
    return f"{seconds:.1f} s" if seconds < 10 else f"{seconds:.0f} s"


def run_sample(args) -> int:
    out = common.out_folder(args.output, "-o", force=args.force)
    render = common.output(args.render, ".png", "--render", [])
    common.check_renderer(render)
    _torch("sample")
    from shapemetric.human.export import write_samples
    from shapemetric.human.prior import load_prior

    prior = load_prior(common.resolve_model(args.model, "human"))
    summary = write_samples(
        out,
        prior,
        args.n,
        seed=args.seed,
        mesh_format=args.format,
        render=render if args.view == "front" else None,
        merge=args.force,
        posed=args.posed,
    )
    if render is not None and args.view != "front":
        _render_sample_view(render, out, prior, args)
    if args.json:
        common.emit(json.dumps({"output": str(out), "n": args.n, **summary}))
    common.note(
        args,
        f"wrote {args.n} samples to {out}: "
        + ", ".join(summary[k] for k in ("bodies", "poses", "posed") if k in summary),
    )
    return 0


#: samples a --render picture shows (as `write_samples` draws them)
RENDER_COUNT = 12


def _render_sample_view(render, out, prior, args) -> None:
    """--render with a --view other than the front, which `write_samples` draws: the same
    pictures (the posed bodies it wrote; else the bodies and the poses, `render_samples`)."""
    import numpy as np

    from shapemetric.human.bodies import UP_AXIS
    from shapemetric.human.export import skeleton_positions
    from shapemetric.viz.human import render_bodies, render_skeletons

    count = min(args.n, RENDER_COUNT)
    if args.posed:
        import trimesh

        paths = [out / "posed" / f"body_{i:05d}.{args.format}" for i in range(count)]
        bodies = np.stack([trimesh.load(p, process=False, force="mesh").vertices for p in paths])
        render_bodies(render, bodies, prior.faces, up=UP_AXIS, view=args.view)
        return
    if prior.shape is not None:
        bodies = prior.sample_bodies(count, seed=args.seed)
        render_bodies(render, bodies, prior.faces, up=UP_AXIS, view=args.view)
    if prior.pose is not None:
        target = render if prior.shape is None else render.with_name(f"{render.stem}_poses.png")
        joints = skeleton_positions(prior, prior.sample_poses(count, seed=args.seed))
        render_skeletons(target, joints, prior.skeleton.parents, up=1, view=args.view)


def run_evaluate(args) -> int:
    from shapemetric.errors import InvalidInputError
    from shapemetric.files import atomic_path
    from shapemetric.human.bodies import load_bodies

    out = common.out_folder(args.out, force=args.force)
    if bool(args.bodies) != bool(args.heldout_bodies):
        raise InvalidInputError("give both --bodies and --heldout-bodies, or neither")
    if not args.bodies and not args.poses:
        raise InvalidInputError("give --bodies/--heldout-bodies, --poses or both")
    bodies = heldout_bodies = poses = heldout_poses = None
    if args.bodies:
        bodies = load_bodies(args.bodies)
        heldout_bodies = load_bodies(args.heldout_bodies, faces=bodies.faces)
    if args.poses:
        if args.heldout_poses:
            poses = _poses(args.poses, "all", args.fps)
            heldout_poses = _poses(args.heldout_poses, "all", args.fps)
        else:
            fix = "give the held-out poses with --heldout-poses"
            poses = _poses(args.poses, "train", args.fps, fix=fix)
            heldout_poses = _poses(args.poses, "test", args.fps, fix=fix)
    _torch("evaluate")
    from shapemetric.human.evaluation import evaluate_bodies, evaluate_poses, markdown_table
    from shapemetric.human.prior import load_prior

    folders = [common.resolve_model(m, "human") for m in args.model or [None]]
    names = [folder.name for folder in folders]
    if len(set(names)) < len(names):
        raise InvalidInputError(
            "two --model folders share a name (results are by name); rename one"
        )
    models = {folder.name: load_prior(folder) for folder in folders}
    results = {}
    for name, prior in models.items():
        result = {}
        if bodies is not None and prior.shape is not None:
            result["bodies"] = evaluate_bodies(
                prior, bodies, heldout_bodies, args.samples, seed=args.seed
            )
        if poses is not None and prior.pose is not None:
            result["poses"] = evaluate_poses(
                prior,
                poses,
                heldout_poses,
                args.samples,
                seed=args.seed,
                sets=args.sets,
                set_size=args.set_size,
            )
        results[name] = result
    out.mkdir(exist_ok=True)
    table = markdown_table(results)
    with atomic_path(out / "human_priors.json") as tmp:
        tmp.write_text(json.dumps(results, indent=2) + "\n")
    with atomic_path(out / "human_priors.md") as tmp:
        tmp.write_text(table)
    if args.json:
        common.emit(json.dumps({"output": str(out), "results": results}))
    elif not args.quiet:
        print(table, end="")
    return 0


def run_animate(args) -> int:
    from pathlib import Path

    from shapemetric.errors import InvalidInputError

    out = Path(args.output)
    if out.suffix.lower() not in (".glb", ".bvh"):
        raise InvalidInputError(f"-o {out}: a motion is written as .glb or .bvh")
    common.output(args.output, out.suffix.lower(), "-o", [])
    if args.poses and args.keys:
        raise InvalidInputError("give --poses or --keys, not both")
    _torch("animate")
    from shapemetric.human.export import check_posable, write_motion
    from shapemetric.human.motion import animate
    from shapemetric.human.prior import load_prior

    prior = load_prior(common.resolve_model(args.model, "human"))
    if prior.pose is None:
        raise InvalidInputError(
            "--model: this model has no pose prior (it was trained without one)"
        )
    if out.suffix.lower() == ".glb":
        check_posable(prior)
    key_poses = None
    if args.poses:
        key_poses = _key_poses(args.poses, prior, retarget=out.suffix.lower() == ".glb")
    key_check = model = None
    if out.suffix.lower() == ".glb" and key_poses is None:
        # sampled keys with a body part through another on the written body are drawn again
        from shapemetric.human.bodies import anny_model
        from shapemetric.human.export import motion_body
        from shapemetric.human.intersection import key_pose_check

        model = anny_model()
        key_check = key_pose_check(prior, motion_body(prior, args.seed), model=model)
    motion = animate(
        prior,
        args.frames,
        fps=args.fps,
        seed=args.seed,
        keys=args.keys,
        key_poses=key_poses,
        key_check=key_check,
    )
    summary = write_motion(out, prior, motion, seed=args.seed, model=model)
    _report(
        args,
        summary,
        f"wrote {args.frames} frames at {args.fps:g} fps to {out} through {len(motion.keys)} key "
        f"poses; largest joint change per frame {motion.max_step_deg:.1f} deg (real motion "
        f"capture's 99th percentile: {motion.bound_deg:.1f})",
    )
    return 0


def _key_poses(path: str, prior, retarget: bool):
    """The frames of a .bvh as key poses on the model's skeleton (root rotation dropped)."""
    import numpy as np

    from shapemetric.errors import InvalidInputError
    from shapemetric.human.bvh import read_bvh
    from shapemetric.human.retarget import check_retargetable

    clip = read_bvh(path)
    if retarget:
        check_retargetable(clip.skeleton, f"--poses {path}: its skeleton")
    if not clip.skeleton.same_hierarchy(prior.skeleton):
        raise InvalidInputError(
            f"--poses {path}: its poses are on another skeleton than the model's "
            f"({clip.skeleton.n_joints} joints, {clip.skeleton.names[0]}...; the model's: "
            f"{prior.skeleton.n_joints}, {prior.skeleton.names[0]}...)"
        )
    if clip.n_frames < 2:
        raise InvalidInputError(f"--poses {path}: a motion needs at least 2 key poses, it has 1")
    rotations = clip.local_rotations()
    rotations[:, 0] = np.eye(3)
    return rotations


def run_retarget(args) -> int:
    from pathlib import Path

    from shapemetric.errors import InvalidInputError

    out = Path(args.output)
    suffix = out.suffix.lower()
    if suffix not in (".glb", ".bvh"):
        raise InvalidInputError(f"-o {out}: a motion is written as .glb or .bvh")
    inputs = [Path(p) for p in (args.clip, args.body) if p]
    common.output(args.output, suffix, "-o", inputs)
    if args.body and args.model:
        raise InvalidInputError("--model draws the --seed body; give it without --body")
    _torch("retarget")
    from shapemetric.human.bvh import read_bvh
    from shapemetric.human.export import MAX_CLIP_FRAMES, check_clip, read_body, retarget_clip

    seed = 0 if args.seed is None else args.seed
    clip = read_bvh(args.clip, max_frames=MAX_CLIP_FRAMES)
    check_clip(clip, args.fps, args.clip)  # before anny is built (minutes the first time)
    if args.body:
        body, faces = read_body(args.body)
    else:
        from shapemetric.human.prior import load_prior

        prior = load_prior(common.resolve_model(args.model, "human"))
        if prior.shape is None:
            raise InvalidInputError("--model: this model has no body prior; give --body")
        body, faces = prior.sample_bodies(1, seed=seed)[0], prior.faces
    summary = retarget_clip(out, clip, body, faces, fps=args.fps, source=args.clip)
    summary["body"] = args.body or f"seed {seed}"
    _report(
        args,
        summary,
        f"wrote {summary['frames']} frames at {summary['fps']:g} fps ({summary['seconds']:.2f} "
        f"s) of {args.clip} on the body to {out}; {summary['joints_mapped']} of "
        f"{summary['clip_joints']} joints mapped",
    )
    return 0


def _report(args, summary: dict, text: str) -> None:
    """A motion verb's summary: one JSON object on stdout with --json; ``text`` on stderr."""
    if args.json:
        common.emit(json.dumps(summary))
    common.note(args, text)
