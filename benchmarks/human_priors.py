"""Train, time and measure the human shape and pose priors (thesis ch. 6, Table 6.1).

Run from the repository root (``make human-report`` runs it)::

    python benchmarks/human_priors.py [--steps 20000] [--baseline-steps N] [--samples 10000]
                                      [--reuse-models] [--page-only]

1. Bodies: 4,000 training and 1,000 held-out adults from anny (seeds 0 and 1), generated once
   into ``--cache`` (default ``~/.cache/shapemetric``; never the repository).
   Poses: the shared CMU exp-map set (``../shared/data/human/cmu_expmap``); its ``train/``
   clips train (at ``TRAINING_FPS``), its ``test/`` clips are held out; both are measured at
   4 fps (``SAMPLING_FPS``), as ``shapemetric human evaluate`` does by default.
2. Pose representation study: a pose auto-encoder trained for each of euler, expmap and rot6d;
   held-out reconstruction error as the mean rotation angle (degrees) between joints.
3. Ours (``latent``, the bundled model's settings) and the geometry-space baseline trained for
   ``--steps`` and ``--baseline-steps`` cycles.
4. Sampling speed (bodies decoded per second, batch of 10,000; median of 5).
5. ``shapemetric human evaluate``'s measures for both, and picture grids of their samples.
6. A sampling temperature for ours chosen on the training poses alone
   (``evaluation.choose_temperature``), and ours sampled at it measured as in 5.
7. Realism as the pose-prior literature measures it (``evaluation.evaluate_realism``): a
   classifier two-sample test against the held-out and the training poses, and FID, APD and
   d_NN over 20 sets of 500 samples, for each prior and for real poses (``real_realism``).
8. Self-intersection of posed bodies (``intersection.pose_self_intersections``): 300 evenly
   spaced training poses, every held-out pose and 300 of ours, each on one of the held-out
   anny bodies, and the key poses of ``human animate`` motions (on the body each writes),
   without and with the key check ``human animate`` applies to a ``.glb`` (no joint through
   the body).

``--reuse-models`` reads the models a previous run left under ``benchmarks/out/`` (when they
have the steps asked for) instead of training them again; their training time is the one
they recorded. Writes ``docs/results/human-priors.json`` and ``.md`` (``_bench.pages``;
``--page-only`` re-renders the page from the JSON), the README's pictures
``docs/images/human_*.png``, and the trained models under ``benchmarks/out/human-priors/``.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import shutil
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from _bench import machine, pages
from shapemetric.human.bodies import anny_model, load_bodies, sample_bodies, save_bodies
from shapemetric.human.evaluation import (
    choose_temperature,
    evaluate_bodies,
    evaluate_poses,
    evaluate_realism,
    markdown_table,
    real_realism,
    realism_table,
)
from shapemetric.human.export import motion_body, pose_bodies, render_samples
from shapemetric.human.intersection import key_pose_check, pose_self_intersections
from shapemetric.human.kinematics import forward_kinematics
from shapemetric.human.motion import animate, decode_latents
from shapemetric.human.poses import (
    REPRESENTATIONS,
    SAMPLING_FPS,
    TRAINING_FPS,
    load_poses,
    split_poses,
)
from shapemetric.human.prior import read_prior
from shapemetric.human.training import TrainSettings, train
from shapemetric.viz.human import render_bodies, render_skeletons

REPO = Path(__file__).resolve().parent.parent
POSES = REPO / ".." / "shared" / "data" / "human" / "cmu_expmap" / "cmu_expmap_38clips.npz"
PAGE = pages.PAGES["human-priors"]
IMAGES = REPO / "docs" / "images"


def body_sets(cache: Path) -> tuple:
    cache.mkdir(parents=True, exist_ok=True)
    sets = []
    for name, n, seed in (("bodies_4000.npz", 4000, 0), ("bodies_heldout_1000.npz", 1000, 1)):
        path = cache / name
        if not path.exists():
            print(f"generating {n} bodies (seed {seed}) into {path}", flush=True)
            save_bodies(path, sample_bodies(n, seed=seed, progress=True))
        sets.append(load_bodies(path))
    return tuple(sets)


def rotation_angle_degrees(a: np.ndarray, b: np.ndarray) -> float:
    """Mean angle (degrees) of the relative rotations a_i^T b_i over (..., 3, 3) stacks."""
    relative = np.einsum("...ji,...jk->...ik", a, b)
    cosine = np.clip((np.trace(relative, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    return float(np.degrees(np.arccos(cosine)).mean())


def trained(folder: Path, bodies, poses, settings: TrainSettings, reuse: bool, progress=True):
    """The prior trained into ``folder`` with ``settings`` and its training time (s); with
    ``reuse``, the one already there when it was trained with these settings and steps (its
    time the one it recorded)."""
    if reuse and (folder / "config.json").is_file():
        prior = read_prior(folder)[0]
        if (
            prior.info.get("settings") == dataclasses.asdict(settings)
            and prior.info.get("steps") == settings.steps
        ):
            print(f"  reusing {folder}", flush=True)
            return prior, float(prior.info.get("train_seconds", float("nan")))
    shutil.rmtree(folder, ignore_errors=True)
    started = time.perf_counter()
    train(folder, bodies, poses, settings, progress=progress)
    seconds = time.perf_counter() - started
    return read_prior(folder)[0], seconds


def representation_study(
    train_poses, heldout_poses, steps: int, work: Path, reuse: bool = False
) -> dict:
    """Pose auto-encoder reconstruction of held-out poses in each representation."""
    study = {}
    for kind in REPRESENTATIONS:
        prior, seconds = trained(
            work / f"pose_ae_{kind}",
            None,
            train_poses,
            # the auto-encoder alone is measured: no joint-position discriminator (it does
            # not touch the auto-encoder's updates and would double the time)
            TrainSettings(
                steps=steps, representation=kind, checkpoint_every=steps, pose_joint_weight=0.0
            ),
            reuse,
            progress=False,
        )
        branch = prior.pose
        with torch.no_grad():
            features = torch.from_numpy(heldout_poses.features(kind).astype(np.float32))
            rebuilt = branch.reconstruct(features).numpy()
        mask = heldout_poses.joint_mask
        rotations = prior.rotations_from_features(rebuilt)[:, mask]
        study[kind] = {
            "heldout_mean_angle_error_deg": rotation_angle_degrees(
                heldout_poses.rotations[:, mask], rotations
            ),
            "train_seconds": seconds,
            "steps": steps,
        }
        print(f"  {kind}: {study[kind]['heldout_mean_angle_error_deg']:.2f} deg", flush=True)
    return study


#: motions of `human animate` whose key poses are measured: seeds 0.., 5 s at 30 fps each
MOTIONS = 12
MOTION_FRAMES = 150
#: poses at a time put on bodies for the self-intersection measure
POSE_CHUNK = 50


def _spread(values) -> dict:
    values = np.asarray(values, dtype=np.float64)
    q = np.percentile(values, [50, 95, 99])
    return {
        "mean": float(values.mean()),
        "p50": float(q[0]),
        "p95": float(q[1]),
        "p99": float(q[2]),
        "max": float(values.max()),
    }


def _intersections(found) -> dict:
    joints = collections.Counter(j for r in found for j in r.joints)
    return {
        "poses": len(found),
        "parts": _spread([r.parts for r in found]),
        "total": _spread([r.total for r in found]),
        "joint_through": float(np.mean([bool(r.joints) for r in found])),
        "joints": dict(joints.most_common()),
    }


def intersection_study(prior, bodies, train_poses, heldout_poses, samples: int = 300) -> dict:
    """Self-intersection of posed bodies: ``samples`` evenly spaced training poses, every
    held-out pose and ``samples`` of the prior's (seed 1), pose i on held-out body i
    (cycling), and the key poses of ``MOTIONS`` motions of `motion.animate` on the body each
    writes (`export.motion_body`), without and with the key check `human animate` applies to
    a .glb. (About a second a pose on two busy cores: the face test dominates.)"""
    model = anny_model()

    def on_bodies(rotations):
        found = []
        for start in range(0, len(rotations), POSE_CHUNK):
            index = np.arange(start, min(start + POSE_CHUNK, len(rotations)))
            rest = bodies.vertices[index % len(bodies)]
            found += pose_self_intersections(prior, rest, rotations[index], model=model)
        return found

    out: dict = {}
    picks = np.linspace(0, len(train_poses) - 1, min(samples, len(train_poses))).astype(int)
    for name, rotations in (
        ("train", train_poses.rotations[picks]),
        ("heldout", heldout_poses.rotations),
        ("ours", prior.sample_poses(samples, seed=1)),
    ):
        started = time.perf_counter()
        out[name] = _intersections(on_bodies(rotations))
        print(f"  {name}: {out[name]} ({time.perf_counter() - started:.0f} s)", flush=True)
    plain, checked, redrawn = [], [], 0
    for seed in range(MOTIONS):
        body = motion_body(prior, seed)
        for check, found in ((None, plain), (key_pose_check(prior, body, model=model), checked)):
            motion = animate(prior, MOTION_FRAMES, seed=seed, key_check=check)
            keys = decode_latents(prior, motion.keys)
            rest = np.repeat(body[None], len(keys), axis=0)
            found += pose_self_intersections(prior, rest, keys, model=model)
            redrawn += motion.redrawn_keys
    out["keys"] = _intersections(plain)
    out["checked_keys"] = {**_intersections(checked), "redrawn": redrawn}
    out["motions"] = {"count": MOTIONS, "frames": MOTION_FRAMES, "fps": 30}
    return out


def sampling_speed(prior, n: int = 10000, repeats: int = 5) -> dict:
    prior.sample_bodies(256, seed=0)  # warm-up
    times = []
    for repeat in range(repeats):
        started = time.perf_counter()
        prior.sample_bodies(n, seed=repeat, batch=n)
        times.append(time.perf_counter() - started)
    median = statistics.median(times)
    return {"bodies": n, "median_seconds": median, "bodies_per_second": n / median}


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--steps", type=int, default=TrainSettings.steps)
    parser.add_argument("--baseline-steps", type=int, help="baseline cycles (default --steps)")
    parser.add_argument("--study-steps", type=int, default=3000)
    parser.add_argument("--samples", type=int, default=10000)
    parser.add_argument(
        "--cache",
        type=Path,
        default=Path.home() / ".cache" / "shapemetric",
        help="folder for the generated bodies (default ~/.cache/shapemetric)",
    )
    parser.add_argument(
        "--reuse-models",
        action="store_true",
        help="read the models a previous run left in benchmarks/out/ instead of training "
        "them again (when they have the settings and steps asked for)",
    )
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    record = pages.provenance(PAGE, argv)
    IMAGES.mkdir(parents=True, exist_ok=True)
    work = PAGE.out_for(args.results) / "models"
    work.mkdir(parents=True, exist_ok=True)

    bodies, heldout_bodies = body_sets(args.cache)
    source = os.path.relpath(POSES)  # the models' provenance: no absolute machine path
    poses = load_poses(source, fps=SAMPLING_FPS)
    train_poses, heldout_poses = split_poses(poses, "train"), split_poses(poses, "test")
    fit_poses = split_poses(load_poses(source, fps=TRAINING_FPS), "train")
    report: dict = {
        "provenance": record,
        "torch": f"{torch.get_num_threads()} torch threads, "
        + ("CUDA available" if torch.cuda.is_available() else "no GPU"),
        "data": {
            "train_bodies": len(bodies),
            "heldout_bodies": len(heldout_bodies),
            "train_poses": len(fit_poses),
            "train_fps": TRAINING_FPS,
            "measured_train_poses": len(train_poses),
            "heldout_poses": len(heldout_poses),
            "measured_fps": SAMPLING_FPS,
        },
        "steps": args.steps,
        "baseline_steps": args.baseline_steps or args.steps,
        "load_at_start": machine.load_average(),
    }
    print("pose representation study", flush=True)
    report["representations"] = representation_study(
        fit_poses, heldout_poses, args.study_steps, work, args.reuse_models
    )
    models = {}
    for method, name in (("latent", "ours"), ("geometry", "baseline")):
        steps = args.steps if method == "latent" else report["baseline_steps"]
        print(f"training {name} ({method}) for {steps} steps", flush=True)
        settings = TrainSettings(steps=steps, method=method)
        models[name], seconds = trained(work / name, bodies, fit_poses, settings, args.reuse_models)
        report.setdefault("train_seconds", {})[name] = seconds
    report["load_after_training"] = machine.load_average()
    report["sampling"] = {name: sampling_speed(p) for name, p in models.items()}
    results = {}
    for name, prior in models.items():
        print(f"evaluating {name}", flush=True)
        results[name] = {
            "bodies": evaluate_bodies(prior, bodies, heldout_bodies, args.samples, seed=1),
            "poses": evaluate_poses(prior, train_poses, heldout_poses, args.samples, seed=1),
        }
        render_samples(IMAGES / f"human_{name}.png", prior, 12, seed=2)
    ours = models["ours"]
    posed = pose_bodies(ours, ours.sample_bodies(12, seed=2), ours.sample_poses(12, seed=2))
    render_bodies(IMAGES / "human_posed.png", posed.posed, bodies.faces, up=2)
    real = heldout_bodies.vertices[:12]
    render_bodies(IMAGES / "human_real.png", real, bodies.faces, up=2)
    skeleton = heldout_poses.skeleton
    chosen = heldout_poses.rotations[np.linspace(0, len(heldout_poses) - 1, 12).astype(int)]
    render_skeletons(
        IMAGES / "human_real_poses.png",
        forward_kinematics(skeleton.offsets, skeleton.parents, chosen),
        skeleton.parents,
        up=1,
    )
    print("sampling temperature, chosen on the training poses", flush=True)
    choice = choose_temperature(ours, train_poses)
    report["temperature"] = choice
    tempered = f"ours, temperature {choice['temperature']:.2f}"
    results = {
        "ours": results["ours"],
        tempered: {
            "poses": evaluate_poses(
                ours, train_poses, heldout_poses, args.samples, 1, choice["temperature"]
            )
        },
        **{name: r for name, r in results.items() if name != "ours"},
    }
    report["results"] = results
    print("realism as the pose-prior literature measures it", flush=True)
    temperatures = {"ours": 1.0, tempered: choice["temperature"], "baseline": 1.0}
    report["realism"] = {
        name: evaluate_realism(
            models[name.split(",")[0]], train_poses, heldout_poses, temperature=t
        )
        for name, t in temperatures.items()
    }
    report["realism_real"] = real_realism(train_poses, heldout_poses)
    print("self-intersection of posed bodies", flush=True)
    report["self_intersection"] = intersection_study(
        ours, heldout_bodies, train_poses, heldout_poses
    )
    report["load_at_end"] = machine.load_average()
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


def markdown(report: dict) -> str:
    """The page's body from the results (``templates/human-priors.md.j2``)."""
    tempered = real = None
    choice = report.get("temperature")
    if choice:  # the temperature chosen on the training poses, on the held-out ones
        label = f"ours, temperature {choice['temperature']:.2f}"
        ours = report["results"]["ours"]["poses"]
        tempered = [("ours", ours), (label, report["results"][label]["poses"])]
        real = ours["reference"]
    realism = None
    if "realism" in report:
        realism = realism_table(report["realism"], report["realism_real"])
    return pages.render_template(
        "human-priors",
        report=report,
        data=json.dumps(report["data"]),
        results_table=markdown_table(report["results"]),
        realism_table=realism,
        temperature=choice,
        tempered=tempered,
        real=real,
        study=report.get("self_intersection"),
    )


if __name__ == "__main__":
    raise SystemExit(main())
