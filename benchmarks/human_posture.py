"""Where posed bodies look: head tilt of the meshes `human sample --posed` writes, and of real
motion capture retargeted the same way.

Run from the repository root (``make human-posture`` runs it; a few minutes)::

    python benchmarks/human_posture.py [--n 100] [--page-only]

Head tilt (``human.posture.head_tilt``) is the angle of the face's direction (head centroid
to nose tip) above the plane square to the torso's axis (pelvis to chest), measured on the
written meshes alone: 0 looks straight ahead, positive up; a body at rest scores a few
degrees either side of 0. Rows:

- **posed samples**: ``shapemetric human sample --n N --posed`` with the bundled priors (seed
  0), each posed ``.ply`` measured against its rest body in ``samples.npz`` (the parts come
  from the rest body's rig);
- **real poses**, held out and training: the CMU exp-map set's ``test/`` and ``train/`` clips
  at the priors' sampling rate, retargeted onto the first sampled body exactly as the samples
  are (``export.pose_bodies``);
- **CMU's rest pose** and the **neutral trunk** (``retarget.NEUTRAL_POSTURE``) on that body.

The targets: median within 10 degrees of level, at most 5 % above 30 degrees.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from _bench import machine, pages

REPO = Path(__file__).resolve().parent.parent
PAGE = pages.PAGES["human-posture"]
EXPMAP = REPO / ".." / "shared" / "data" / "human" / "cmu_expmap" / "cmu_expmap_38clips.npz"
#: real poses retargeted a split (evenly spaced over the split's poses)
REAL_POSES = 300
#: the target's bounds, degrees
LEVEL = 10.0
STEEP = 30.0


def _row(name: str, tilts) -> dict:
    tilts = np.asarray(tilts, dtype=np.float64)
    return {
        "poses": name,
        "n": len(tilts),
        "median": float(np.median(tilts)),
        "p5": float(np.percentile(tilts, 5)),
        "p95": float(np.percentile(tilts, 95)),
        "above_30": float(np.mean(tilts > STEEP)),
        "below_minus_30": float(np.mean(tilts < -STEEP)),
    }


def _written_samples(n: int, model, prior) -> np.ndarray:
    """Head tilts of the posed meshes the command writes (each against its rest body)."""
    import trimesh

    from shapemetric.human.posture import body_parts, head_tilt
    from shapemetric.human.retarget import AnnyRig

    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "posed"
        command = [sys.executable, "-m", "shapemetric", "human", "sample", "--n", str(n)]
        subprocess.run([*command, "--posed", "-o", str(out), "--quiet"], check=True)
        rest_bodies = np.load(out / "samples.npz")["body_vertices"].astype(np.float64)
        tilts = []
        for i, rest in enumerate(rest_bodies):
            posed = trimesh.load(out / "posed" / f"body_{i:05d}.ply", process=False).vertices
            rig = AnnyRig.from_vertices(model, rest[None])[0]
            tilts.append(float(head_tilt(np.asarray(posed), body_parts(rig, rest))))
    if len(tilts) != n:
        raise SystemExit(f"human sample wrote {len(tilts)} posed bodies, not {n}")
    return np.array(tilts)


def _retargeted(prior, model, body, rotations) -> np.ndarray:
    """Head tilts of poses (P, J, 3, 3) on the prior's skeleton put on one body (V, 3)."""
    from shapemetric.human.export import pose_bodies
    from shapemetric.human.posture import body_parts, head_tilt

    bodies = np.repeat(body[None], len(rotations), axis=0)
    posed = pose_bodies(prior, bodies, rotations, model=model)
    parts = body_parts(posed.rigs[0], body)
    return head_tilt(posed.posed, parts)


def markdown(report: dict) -> str:
    lines = [
        "Head tilt, degrees, measured on the meshes: the face's direction above the plane "
        "square to the torso's axis (0: straight ahead, positive: up; the real poses' body "
        f"at rest: {report['anny_rest']:+.1f}). Targets: median within {LEVEL:g} degrees of "
        f"level, at most 5 % above {STEEP:g}. Method: the module notes of "
        "`benchmarks/human_posture.py`.",
        "",
        "| poses | n | median | 5th pct | 95th pct | above +30 | below -30 |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in report["rows"]:
        lines.append(
            f"| {r['poses']} | {r['n']} | {r['median']:+.1f} | {r['p5']:+.1f} | "
            f"{r['p95']:+.1f} | {100 * r['above_30']:.0f} % | {100 * r['below_minus_30']:.0f} % |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--n", type=int, default=100, help="posed samples written (100)")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    from shapemetric.human import load_prior
    from shapemetric.human.bodies import anny_model
    from shapemetric.human.poses import load_poses, split_poses
    from shapemetric.human.posture import body_parts, head_tilt
    from shapemetric.human.retarget import AnnyRig, neutral_rotations

    record = pages.provenance(PAGE, argv)
    prior = load_prior()
    model = anny_model()
    rows = [_row("posed samples (`human sample --posed`)", _written_samples(args.n, model, prior))]
    body = prior.sample_bodies(1, seed=0)[0].astype(np.float64)
    if EXPMAP.exists():
        poses = load_poses(EXPMAP)
        for split, label in (("test", "real, held-out clips"), ("train", "real, training clips")):
            chosen = split_poses(poses, split)
            index = np.linspace(0, len(chosen) - 1, min(REAL_POSES, len(chosen))).astype(int)
            rows.append(_row(label, _retargeted(prior, model, body, chosen.rotations[index])))
    skeleton = prior.skeleton
    rest = np.tile(np.eye(3), (1, skeleton.n_joints, 1, 1))
    rows.append(_row("CMU's rest pose", _retargeted(prior, model, body, rest)))
    neutral = neutral_rotations(skeleton)[None]
    rows.append(_row("the neutral trunk", _retargeted(prior, model, body, neutral)))
    rig = AnnyRig.from_vertices(model, body[None])[0]
    report = {
        "provenance": record,
        "n": args.n,
        "anny_rest": float(head_tilt(body, body_parts(rig, body))),
        "rows": rows,
        "load": machine.load_average(),
    }
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
