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
    ]
    if "realism" in report:
        lines += [
            "## Realism as the pose-prior literature measures it (joint positions)",
            "",
            realism_table(report["realism"], report["realism_real"]),
        ]
    if "temperature" in report:
        lines += temperature_section(report)
    if "self_intersection" in report:
        lines += intersection_section(report["self_intersection"])
    load = ""
    if "load_at_start" in report:
        load = (
            f" Load average (1, 5, 15 min) at the start {report['load_at_start']}, after "
            f"training {report.get('load_after_training', pages.NOT_RECORDED)}: training "
            "times on a shared machine are upper bounds."
        )
    lines += [
        "## Training and sampling",
        "",
        f"Training on one torch thread.{load}",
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


def temperature_section(report: dict) -> list[str]:
    """The temperature chosen on the training poses, and what it does on the held-out ones."""
    choice = report["temperature"]
    t = choice["temperature"]
    ours = report["results"]["ours"]["poses"]
    tempered = report["results"][f"ours, temperature {t:.2f}"]["poses"]
    ref = ours["reference"]
    lines = [
        "## A sampling temperature chosen on the training poses",
        "",
        "The generator's normal draws scaled by a temperature (above 1: more diverse poses). "
        "The temperature is chosen on the training poses alone, the prior's own data: the one "
        "whose poses are as diverse as the training poses (APD of 2,000 samples nearest the "
        f"training poses' {choice['train_apd']:.3f}). Chosen: {t:.2f}. Precision and recall "
        "against the training poses (all of them, as many samples):",
        "",
        "| temperature | APD | precision (train) | recall (train) |",
        "|---|---|---|---|",
    ]
    for row in choice["candidates"]:
        mark = " (chosen)" if row["temperature"] == t else ""
        lines.append(
            f"| {row['temperature']:.2f}{mark} | {row['apd']:.3f} | "
            f"{row['train_precision']:.3f} | {row['train_recall']:.3f} |"
        )
    lines += [
        "",
        "Against the held-out clips, as fractions of the real row (the issue's aim: recall and "
        "APD at least 0.9 of real, precision kept at 0.97 of real):",
        "",
        "| | precision | recall | APD |",
        "|---|---|---|---|",
    ]
    for name, r in (("ours", ours), (f"ours, temperature {t:.2f}", tempered)):
        lines.append(
            f"| {name} | {r['precision']:.3f} ({r['precision'] / ref['precision']:.2f}) | "
            f"{r['recall']:.3f} ({r['recall'] / ref['recall']:.2f}) | "
            f"{r['apd']:.3f} ({r['apd'] / ref['apd']:.2f}) |"
        )
    lines.append(f"| real | {ref['precision']:.3f} | {ref['recall']:.3f} | {ref['apd']:.3f} |")
    lines.append("")
    return lines


def intersection_section(study: dict) -> list[str]:
    """Self-intersection of posed bodies, real and generated poses and animate's keys."""
    motions = study["motions"]
    lines = [
        "## Self-intersection of posed bodies",
        "",
        "Each pose put on an anny body and skinned as `human sample --posed` does. On the "
        "skin (the body's largest piece: anny's eyes cross the eyelids at rest): the share of "
        "faces crossing any face they share no vertex with (creases of bent joints too), the "
        "share crossing a face at least 10 cm from them on the rest body (one part against or "
        "through another: an arm resting on the chest, the thighs together), and the share of "
        "poses with a joint through the body: a joint of anny's skeleton (fingers, toes and "
        "eyes left out) inside another part, i.e. inside two layers of the skin by its "
        "winding number. Real and sampled poses (the training poses evenly spaced over the "
        "clips): pose i on held-out anny body i (cycling over "
        f"the 1,000); key poses: those of `human animate` ({motions['count']} motions, seeds "
        f"0-{motions['count'] - 1}, {motions['frames']} frames at {motions['fps']} fps), each "
        "on the body it writes, without and with the key check `human animate` applies to a "
        ".glb (a sampled key with a joint through the body is drawn again).",
        "",
        "| poses | n | any face: mean | through another part: mean | p95 | p99 | max | "
        "poses with a joint through the body |",
        "|---|---|---|---|---|---|---|---|",
    ]
    names = {
        "train": "real, training clips",
        "heldout": "real, held-out clips",
        "ours": "ours, sampled",
        "keys": "ours, `human animate` keys",
        "checked_keys": "ours, `human animate` keys with the check",
    }
    for key, name in names.items():
        r = study[key]
        p = r["parts"]
        lines.append(
            f"| {name} | {r['poses']} | {r['total']['mean']:.4f} | {p['mean']:.4f} | "
            f"{p['p95']:.4f} | {p['p99']:.4f} | {p['max']:.4f} | {r['joint_through']:.3f} |"
        )
    common = ", ".join(
        f"{name} {count}" for name, count in list(study["train"]["joints"].items())[:6]
    )
    lines += [
        "",
        f"The check drew {study['checked_keys']['redrawn']} keys again. The joints most often "
        f"through the body in the real training poses: {common or 'none'}.",
        "",
    ]
    return lines


if __name__ == "__main__":
    raise SystemExit(main())
