"""Train, time and measure the human shape and pose priors (thesis ch. 6, Table 6.1).

Run from the repository root (``make human-report`` runs it)::

    python benchmarks/human_priors.py [--steps 20000] [--baseline-steps N] [--samples 10000]
                                      [--page-only]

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

Writes ``docs/results/human-priors.json`` and ``.md`` (``_bench.pages``; ``--page-only``
re-renders the page from the JSON), the README's pictures ``docs/images/human_*.png``, and the
trained models under ``benchmarks/out/human-priors/``.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from _bench import pages
from shapemetric.human.bodies import load_bodies, sample_bodies, save_bodies
from shapemetric.human.evaluation import evaluate_bodies, evaluate_poses, markdown_table
from shapemetric.human.export import pose_bodies, render_samples
from shapemetric.human.kinematics import forward_kinematics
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


def representation_study(train_poses, heldout_poses, steps: int, work: Path) -> dict:
    """Pose auto-encoder reconstruction of held-out poses in each representation."""
    study = {}
    for kind in REPRESENTATIONS:
        folder = work / f"pose_ae_{kind}"
        shutil.rmtree(folder, ignore_errors=True)
        started = time.perf_counter()
        prior = train(
            folder,
            None,
            train_poses,
            # the auto-encoder alone is measured: no joint-position discriminator (it does
            # not touch the auto-encoder's updates and would double the time)
            TrainSettings(
                steps=steps, representation=kind, checkpoint_every=steps, pose_joint_weight=0.0
            ),
            progress=False,
        )
        seconds = time.perf_counter() - started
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
    }
    print("pose representation study", flush=True)
    report["representations"] = representation_study(
        fit_poses, heldout_poses, args.study_steps, work
    )
    models = {}
    for method, name in (("latent", "ours"), ("geometry", "baseline")):
        folder = work / name
        shutil.rmtree(folder, ignore_errors=True)
        steps = args.steps if method == "latent" else report["baseline_steps"]
        print(f"training {name} ({method}) for {steps} steps", flush=True)
        started = time.perf_counter()
        train(folder, bodies, fit_poses, TrainSettings(steps=steps, method=method))
        report.setdefault("train_seconds", {})[name] = time.perf_counter() - started
        models[name] = read_prior(folder)[0]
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
    report["results"] = results
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


def markdown(report: dict) -> str:
    """The page's body from the results."""
    lines = [
        f"Torch: {report.get('torch') or pages.NOT_RECORDED}. "
        f"Data: {json.dumps(report['data'])}; {report['steps']} training steps for ours, "
        f"{report.get('baseline_steps', report['steps'])} for the baseline. Poses train at "
        f"{report['data'].get('train_fps', 4):g} fps and are measured at "
        f"{report['data'].get('measured_fps', 4):g} fps.",
        "",
        "## Table 6.1 and coverage (bodies: metres, Frobenius over all vertices; poses: "
        "radians, Frobenius over Euler angles)",
        "",
        markdown_table(report["results"]),
        "## Training and sampling",
        "",
        "| model | training s (both priors) | bodies decoded / s (batch 10,000) |",
        "|---|---|---|",
    ]
    for name, seconds in report["train_seconds"].items():
        speed = report["sampling"][name]["bodies_per_second"]
        lines.append(f"| {name} | {seconds:.0f} | {speed:,.0f} |")
    lines += [
        "",
        "## Pose representation (pose auto-encoder, held-out poses)",
        "",
        "| representation | mean joint angle error (deg) | training s |",
        "|---|---|---|",
    ]
    for kind, r in report["representations"].items():
        lines.append(
            f"| {kind} | {r['heldout_mean_angle_error_deg']:.2f} | {r['train_seconds']:.0f} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
