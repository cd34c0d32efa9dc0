"""How posed bodies carry themselves: head tilt and torso lean of the meshes `human sample
--posed` writes, and of real motion capture retargeted the same way.

Run from the repository root (``make human-posture`` runs it; a few minutes)::

    python benchmarks/human_posture.py [--n 100] [--page-only]

Both are measured on the written meshes alone (``human.posture``):

- **head tilt** (``head_tilt``) is the angle of the face's direction (head centroid to nose
  tip) above the plane square to the torso's axis (pelvis to chest): 0 looks straight ahead,
  positive up; a body at rest scores a few degrees either side of 0;
- **torso lean** (``torso_lean``) is the angle of the torso's axis (the centroid of the
  pelvis's vertices to the chest's) from the floor's vertical (+z of the written PLY), in the
  body's sagittal plane (square to its right-to-left pelvis axis), less the same body's lean
  in its rest pose: 0 stands as the body does at rest, positive leans back. (The centroids
  are of the surface, so a rest body, standing straight, scores about -7 absolute, by its
  build: the difference takes the build out.)

Rows:

- **posed samples**: ``shapemetric human sample --n N --posed`` with the bundled priors (seed
  0), each posed ``.ply`` measured against its rest body in ``samples.npz`` (the parts come
  from the rest body's rig); for the lean also the same samples posed in-process with the root
  level (``export.pose_bodies(..., balance=False)``, as they were written before the root
  was balanced, ``human.balance``);
- **real poses**, held out and training: the CMU exp-map set's ``test/`` and ``train/`` clips
  at the priors' sampling rate, retargeted onto the first sampled body exactly as the samples
  are (``export.pose_bodies``); for the lean also with the root level and with the root's
  recorded tilt (its rotation with the heading taken out: how the subject stood, the
  reference the other two are judged by);
- **CMU's rest pose** and the **neutral trunk** (``retarget.NEUTRAL_POSTURE``) on that body.

The head-tilt targets: median within 10 degrees of level, at most 5 % above 30 degrees. The
lean's: the posed samples lean as the real clips do as recorded.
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


def _lean_row(name: str, leans, reference=None) -> dict:
    """A lean row; ``reference``: the same poses' leans as recorded, for the per-pose error."""
    leans = np.asarray(leans, dtype=np.float64)
    row = {
        "poses": name,
        "n": len(leans),
        "median": float(np.median(leans)),
        "p5": float(np.percentile(leans, 5)),
        "p95": float(np.percentile(leans, 95)),
        "error_median": None,
        "error_p90": None,
    }
    if reference is not None:
        error = np.abs(leans - np.asarray(reference, dtype=np.float64))
        row["error_median"] = float(np.median(error))
        row["error_p90"] = float(np.percentile(error, 90))
    return row


def _recorded_tilt(rotations) -> np.ndarray:
    """(F, 3, 3) root rotations (CMU axes: y up, facing +z) with the heading taken out."""
    from scipy.spatial.transform import Rotation

    root = Rotation.from_matrix(rotations)
    front = root.apply([0.0, 0.0, 1.0])
    heading = np.arctan2(front[:, 0], front[:, 2])
    return (Rotation.from_rotvec(np.outer(-heading, [0.0, 1.0, 0.0])) * root).as_matrix()


def _real_frames(split: str) -> np.ndarray:
    """(F, J, 3, 3) the split's poses as `poses.load_poses` takes them, root rotation kept."""
    from shapemetric.human.bvh import rotations_from_values
    from shapemetric.human.poses import (
        EXPMAP_SOURCE_FPS,
        SAMPLING_FPS,
        read_cmu_expmap,
        sample_indices,
    )

    out = []
    for name, motion in read_cmu_expmap(EXPMAP):
        if f"/{split}/" in f"/{name}":  # frame 0 left out, as load_poses does
            index = sample_indices(motion.n_frames - 1, EXPMAP_SOURCE_FPS, SAMPLING_FPS) + 1
            out.append(rotations_from_values(motion.skeleton, motion.values[index]))
    return np.concatenate(out)


def _written_samples(n: int, model) -> tuple[np.ndarray, np.ndarray]:
    """Head tilts and torso leans (from rest) of the posed meshes the command writes, each
    against its rest body."""
    import trimesh

    from shapemetric.human.posture import body_parts, head_tilt, torso_lean
    from shapemetric.human.retarget import AnnyRig

    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "posed"
        command = [sys.executable, "-m", "shapemetric", "human", "sample", "--n", str(n)]
        subprocess.run([*command, "--posed", "-o", str(out), "--quiet"], check=True)
        rest_bodies = np.load(out / "samples.npz")["body_vertices"].astype(np.float64)
        tilts, leans = [], []
        for i, rest in enumerate(rest_bodies):
            posed = trimesh.load(out / "posed" / f"body_{i:05d}.ply", process=False).vertices
            rig = AnnyRig.from_vertices(model, rest[None])[0]
            parts = body_parts(rig, rest)
            tilts.append(float(head_tilt(np.asarray(posed), parts)))
            leans.append(float(torso_lean(np.asarray(posed), parts) - torso_lean(rest, parts)))
    if len(tilts) != n:
        raise SystemExit(f"human sample wrote {len(tilts)} posed bodies, not {n}")
    return np.array(tilts), np.array(leans)


def _retargeted(prior, model, body, rotations, balance=True) -> tuple[np.ndarray, np.ndarray]:
    """Head tilts and torso leans (from rest) of poses (P, J, 3, 3) on the prior's skeleton
    put on one body (V, 3)."""
    from shapemetric.human.export import pose_bodies
    from shapemetric.human.posture import body_parts, head_tilt, torso_lean

    bodies = np.repeat(body[None], len(rotations), axis=0)
    posed = pose_bodies(prior, bodies, rotations, model=model, balance=balance)
    parts = body_parts(posed.rigs[0], body)
    return head_tilt(posed.posed, parts), torso_lean(posed.posed, parts) - torso_lean(body, parts)


def _level_leans(prior, model, n: int) -> np.ndarray:
    """Torso leans (from rest) of the bodies and poses `_written_samples` writes (seed 0),
    posed with the root level (not balanced)."""
    from shapemetric.human.export import pose_bodies
    from shapemetric.human.posture import body_parts, torso_lean

    bodies = prior.sample_bodies(n, seed=0)
    posed = pose_bodies(prior, bodies, prior.sample_poses(n, 0), model=model, balance=False)
    leans = []
    for i, body in enumerate(bodies):
        parts = body_parts(posed.rigs[i], body)
        leans.append(float(torso_lean(posed.posed[i], parts) - torso_lean(body, parts)))
    return np.array(leans)


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/human-posture.md.j2``)."""
    return pages.render_template("human-posture", report=report, level=LEVEL, steep=STEEP)


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--n", type=int, default=100, help="posed samples written (100)")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    from shapemetric.human import load_prior
    from shapemetric.human.bodies import anny_model
    from shapemetric.human.poses import load_poses, split_poses
    from shapemetric.human.posture import body_parts, head_tilt, torso_lean
    from shapemetric.human.retarget import AnnyRig, neutral_rotations

    record = pages.provenance(PAGE, argv)
    prior = load_prior()
    model = anny_model()
    tilts, leans = _written_samples(args.n, model)
    label = "posed samples (`human sample --posed`)"
    rows = [_row(label, tilts)]
    lean_rows = [
        _lean_row(f"{label}, balanced", leans),
        _lean_row("posed samples, root level", _level_leans(prior, model, args.n)),
    ]
    body = prior.sample_bodies(1, seed=0)[0].astype(np.float64)
    if EXPMAP.exists():
        poses = load_poses(EXPMAP)
        for split, label in (("test", "real, held-out clips"), ("train", "real, training clips")):
            chosen = split_poses(poses, split)
            index = np.linspace(0, len(chosen) - 1, min(REAL_POSES, len(chosen))).astype(int)
            recorded = _real_frames(split)[index]
            if not np.allclose(recorded[:, 1:], chosen.rotations[index, 1:]):
                raise SystemExit(f"the {split} clips' frames are not the pose set's")
            recorded[:, 0] = _recorded_tilt(recorded[:, 0])
            tilt, balanced = _retargeted(prior, model, body, chosen.rotations[index])
            rows.append(_row(label, tilt))
            _, level = _retargeted(prior, model, body, chosen.rotations[index], balance=False)
            _, truth = _retargeted(prior, model, body, recorded, balance=False)
            lean_rows += [
                _lean_row(f"{label}, balanced", balanced, truth),
                _lean_row(f"{label}, root level", level, truth),
                _lean_row(f"{label}, as recorded", truth),
            ]
    skeleton = prior.skeleton
    rest = np.tile(np.eye(3), (1, skeleton.n_joints, 1, 1))
    tilt, lean = _retargeted(prior, model, body, rest)
    rows.append(_row("CMU's rest pose", tilt))
    lean_rows.append(_lean_row("CMU's rest pose, balanced", lean))
    neutral = neutral_rotations(skeleton)[None]
    tilt, lean = _retargeted(prior, model, body, neutral)
    rows.append(_row("the neutral trunk", tilt))
    lean_rows.append(_lean_row("the neutral trunk, balanced", lean))
    rig = AnnyRig.from_vertices(model, body[None])[0]
    parts = body_parts(rig, body)
    report = {
        "provenance": record,
        "n": args.n,
        "anny_rest": float(head_tilt(body, parts)),
        "anny_rest_lean": float(torso_lean(body, parts)),
        "rows": rows,
        "lean_rows": lean_rows,
        "load": machine.load_average(),
    }
    pages.write(PAGE, report, markdown(report), args.results)
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
