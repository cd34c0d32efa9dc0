"""Writing sampled humans as files Blender opens: bodies as PLY/OBJ, poses as one BVH."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from ..files import atomic_folder
from .bodies import UP_AXIS
from .bvh import motion_from_rotations, write_bvh
from .kinematics import forward_kinematics
from .prior import HumanPrior

MESH_FORMATS = ("ply", "obj")


def write_samples(
    out: Path,
    prior: HumanPrior,
    n: int,
    seed: int = 0,
    mesh_format: str = "ply",
    render: Path | None = None,
    render_count: int = 12,
    merge: bool = False,
) -> dict:
    """Sample ``n`` bodies and/or poses from ``prior`` into a new folder ``out``.

    Bodies go to ``bodies/body_00000.ply`` (or .obj) on the model's topology, poses to
    ``poses.bvh`` (one sample a frame, on the training skeleton, root at the origin), arrays
    to ``samples.npz``. The folder appears complete or not at all; a non-empty ``out`` is an
    error unless ``merge``, which writes into it (same-named entries replaced, others kept).
    Returns a summary dict.
    """
    if mesh_format not in MESH_FORMATS:
        raise InvalidInputError(f"unknown mesh format {mesh_format!r}: ply or obj")
    if n <= 0:
        raise InvalidInputError(f"the sample count must be positive, not {n}")
    with atomic_folder(out, merge=merge) as staging:
        summary = _write(staging, prior, n, seed, mesh_format)
        if render is not None:
            render_samples(render, prior, min(n, render_count), seed)
        with open(staging / "summary.json", "w") as handle:
            json.dump(summary, handle, indent=2)
    return summary


def _write(folder: Path, prior: HumanPrior, n: int, seed: int, mesh_format: str) -> dict:
    import trimesh

    arrays = {}
    summary: dict = {"samples": n, "seed": seed, "method": prior.method}
    if prior.shape is not None:
        bodies = prior.sample_bodies(n, seed=seed)
        (folder / "bodies").mkdir()
        for i, body in enumerate(bodies):
            mesh = trimesh.Trimesh(body, prior.faces, process=False)
            mesh.export(folder / "bodies" / f"body_{i:05d}.{mesh_format}")
        arrays["body_vertices"] = bodies
        arrays["body_faces"] = prior.faces
        summary["bodies"] = f"bodies/body_*.{mesh_format}"
    if prior.pose is not None:
        rotations = prior.sample_poses(n, seed=seed)
        motion = motion_from_rotations(
            prior.skeleton, rotations, None, frame_time=1.0, project=True
        )
        write_bvh(folder / "poses.bvh", motion)
        arrays["pose_rotations"] = rotations
        summary["poses"] = "poses.bvh (one sample a frame)"
    np.savez(folder / "samples.npz", **arrays)
    return summary


def render_samples(path: Path, prior: HumanPrior, n: int, seed: int = 0) -> list[Path]:
    """Picture grids of ``n`` samples: ``path`` (bodies, or poses if the model has only a pose
    prior) and, for a model with both, ``<stem>_poses.png`` beside it. Returns the files."""
    from ..viz.human import render_bodies, render_skeletons

    path = Path(path)
    written = []
    if prior.shape is not None:
        render_bodies(path, prior.sample_bodies(n, seed=seed), prior.faces, up=UP_AXIS)
        written.append(path)
    if prior.pose is not None:
        target = path if prior.shape is None else path.with_name(f"{path.stem}_poses.png")
        joints = skeleton_positions(prior, prior.sample_poses(n, seed=seed))
        render_skeletons(target, joints, prior.skeleton.parents, up=1)
        written.append(target)
    return written


def skeleton_positions(prior: HumanPrior, rotations: np.ndarray) -> np.ndarray:
    """(n, J, 3) joint positions of poses on the model's skeleton, root at the origin."""
    return forward_kinematics(prior.skeleton.offsets, prior.skeleton.parents, rotations)
