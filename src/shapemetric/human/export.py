"""Writing sampled humans as files Blender opens: bodies as PLY/OBJ, poses as one BVH, and
posed bodies (each body in a sampled pose, skinned by anny) as meshes and rigged ``.glb``.

Every written body stands on the floor, as Blender and game engines expect: its lowest point
at height 0 (z in the z-up PLY/OBJ, y in glTF) and its origin between its feet
(``floor_offset``); a pose without root motion is dropped onto its lowest foot."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from ..files import atomic_folder
from .bodies import UP_AXIS
from .bvh import motion_from_rotations, write_bvh
from .kinematics import forward_kinematics
from .prior import HumanPrior

MESH_FORMATS = ("ply", "obj")
#: what `write_samples` writes into its folder (a rerun into it replaces all of them)
SAMPLE_ENTRIES = ("bodies", "posed", "poses.bvh", "samples.npz")
#: the lowest part of a body taken as its feet (metres above its lowest point)
FEET_HEIGHT = 0.1


def floor_offset(vertices) -> np.ndarray:
    """(3,) translation putting a body (V, 3) or its frames (T, V, 3) (metres, z up) on the
    floor: lowest point at z = 0, origin midway between the feet (the centroids of the
    vertices within ``FEET_HEIGHT`` of the floor left and right of the body's middle), so the
    body stands where it is placed."""
    points = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    lowest = points[:, 2].min()
    feet = points[points[:, 2] < lowest + FEET_HEIGHT]
    middle = np.median(points[:, 0])
    sides = [feet[feet[:, 0] >= middle], feet[feet[:, 0] < middle]]
    centre = np.mean([side[:, :2].mean(0) for side in sides if len(side)], axis=0)
    return np.array([-centre[0], -centre[1], -lowest])


def write_samples(
    out: Path,
    prior: HumanPrior,
    n: int,
    seed: int = 0,
    mesh_format: str = "ply",
    render: Path | None = None,
    render_count: int = 12,
    merge: bool = False,
    posed: bool = False,
) -> dict:
    """Sample ``n`` bodies and/or poses from ``prior`` into a new folder ``out``.

    Bodies go to ``bodies/body_00000.ply`` (or .obj) on the model's topology, poses to
    ``poses.bvh`` (one sample a frame, on the training skeleton, root at the origin), arrays
    to ``samples.npz``. With ``posed`` (a model with both priors), body i is also put in
    pose i (`pose_bodies`): ``posed/body_00000.ply`` (or .obj) and ``posed/body_00000.glb``
    (rigged and skinned, see `gltf`), and the picture shows the posed bodies. The folder
    appears complete or not at all; a non-empty ``out`` is an error unless ``merge``, which
    writes into it (what an earlier sample run wrote, ``SAMPLE_ENTRIES``, replaced as a whole;
    other files kept). Returns a summary dict.
    """
    if mesh_format not in MESH_FORMATS:
        raise InvalidInputError(f"unknown mesh format {mesh_format!r}: ply or obj")
    if n <= 0:
        raise InvalidInputError(f"the sample count must be positive, not {n}")
    if posed:
        check_posable(prior)
    with atomic_folder(out, merge=merge, owned=SAMPLE_ENTRIES) as staging:
        summary = _write(staging, prior, n, seed, mesh_format)
        posed_bodies = None
        if posed:
            posed_bodies = _write_posed(staging, prior, n, seed, mesh_format)
            summary["posed"] = f"posed/body_*.{mesh_format} and posed/body_*.glb"
        if render is not None:
            if posed_bodies is not None:
                from ..viz.human import render_bodies

                render_bodies(render, posed_bodies[:render_count], prior.faces, up=UP_AXIS)
            else:
                render_samples(render, prior, min(n, render_count), seed)
        with open(staging / "summary.json", "w") as handle:
            json.dump(summary, handle, indent=2)
    return summary


def check_posable(prior: HumanPrior) -> None:
    """Raise InvalidInputError unless ``prior`` has a body prior on anny's topology and a pose
    prior on a skeleton `retarget` maps onto anny's."""
    from .retarget import check_retargetable

    if prior.shape is None or prior.pose is None:
        missing = "body" if prior.shape is None else "pose"
        raise InvalidInputError(
            f"posed bodies need a model with both priors; this one has no {missing} prior"
        )
    check_retargetable(prior.skeleton, "the model's pose skeleton")


@dataclass(frozen=True)
class PosedBodies:
    """Bodies put in poses by anny's skinning.

    Attributes
    ----------
    rest : (n, V, 3) float32 bodies in the rest pose, metres (z up, facing -y).
    posed : (n, V, 3) float32 the same bodies posed, metres.
    rigs : n `retarget.AnnyRig`, each body's skeleton.
    bone_poses : (n, B, 4, 4) float64 posed bone poses (`retarget.posed_bone_poses`).
    rotations : (n, J, 3, 3) the poses on the model's skeleton.
    """

    rest: np.ndarray
    posed: np.ndarray
    rigs: list
    bone_poses: np.ndarray
    rotations: np.ndarray


def pose_bodies(
    prior: HumanPrior, vertices: np.ndarray, rotations: np.ndarray, model=None
) -> PosedBodies:
    """Put bodies (n, V, 3) (anny's topology, metres) in poses (n, J, 3, 3) on the model's
    skeleton: each pose is retargeted onto the body's own anny skeleton and the body skinned
    with anny's weights. ``model`` is an `bodies.anny_model()` to reuse (built when None)."""
    from .bodies import anny_model
    from .retarget import AnnyRig, Retargeter, skin, skinning_transforms

    check_posable(prior)
    vertices = np.asarray(vertices)
    rotations = np.asarray(rotations)
    if len(vertices) != len(rotations):
        raise InvalidInputError(f"{len(vertices)} bodies but {len(rotations)} poses")
    model = anny_model() if model is None else model
    rigs = AnnyRig.from_vertices(model, vertices)
    poses = np.empty((len(rigs), rigs[0].n_bones, 4, 4))
    posed = np.empty(vertices.shape, dtype=np.float32)
    for i, rig in enumerate(rigs):
        poses[i] = Retargeter(prior.skeleton, rig).bone_poses(rotations[i : i + 1])[0]
        posed[i] = skin(model, vertices[i], skinning_transforms(rig, poses[i : i + 1]))[0]
    return PosedBodies(vertices.astype(np.float32), posed, rigs, poses, rotations)


def _write_posed(folder: Path, prior: HumanPrior, n: int, seed: int, mesh_format: str):
    import trimesh

    from .gltf import write_glb

    result = pose_bodies(prior, prior.sample_bodies(n, seed=seed), prior.sample_poses(n, seed))
    (folder / "posed").mkdir()
    for i in range(n):  # each on the floor, the skeleton moved with it
        offset = floor_offset(result.posed[i])
        result.posed[i] += offset.astype(result.posed.dtype)
        result.bone_poses[i, :, :3, 3] += offset
        mesh = trimesh.Trimesh(result.posed[i], prior.faces, process=False)
        mesh.export(folder / "posed" / f"body_{i:05d}.{mesh_format}")
        write_glb(
            folder / "posed" / f"body_{i:05d}.glb",
            result.rigs[i],
            result.rest[i],
            prior.faces,
            result.bone_poses[i],
        )
    return result.posed


def _write(folder: Path, prior: HumanPrior, n: int, seed: int, mesh_format: str) -> dict:
    import trimesh

    arrays = {}
    summary: dict = {"samples": n, "seed": seed, "method": prior.method}
    if prior.shape is not None:
        bodies = prior.sample_bodies(n, seed=seed)
        (folder / "bodies").mkdir()
        bodies = bodies + np.stack([floor_offset(b) for b in bodies])[:, None].astype(bodies.dtype)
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


MOTION_FORMATS = (".glb", ".bvh")
#: frames of a motion skinned to find where its floor is
FLOOR_FRAMES = 60


def _motion_floor(model, rig, rest, poses) -> np.ndarray:
    """(3,) one translation for a whole motion: its lowest point over (a spread of up to
    ``FLOOR_FRAMES``) frames on the floor, its origin between the feet of the first frame."""
    from .retarget import skin, skinning_transforms

    frames = np.unique(np.linspace(0, len(poses) - 1, min(len(poses), FLOOR_FRAMES)).astype(int))
    posed = skin(model, rest, skinning_transforms(rig, poses[frames]))
    offset = floor_offset(posed[0])
    offset[2] = -float(np.min(posed[..., 2]))
    return offset


def write_motion(path: Path, prior: HumanPrior, motion, seed: int = 0, model=None) -> dict:
    """Write a `motion.MotionPath` as ``.bvh`` (on the model's skeleton, root at the origin)
    or ``.glb`` (body ``seed`` of the body prior, rigged and skinned, animated by the motion
    retargeted onto its skeleton). Returns a summary dict."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MOTION_FORMATS:
        raise InvalidInputError(f"{path}: a motion is written as .glb or .bvh, not {suffix!r}")
    summary = {
        "output": str(path),
        "frames": int(len(motion.rotations)),
        "fps": motion.fps,
        "keys": int(len(motion.keys)),
        "max_step_deg": round(motion.max_step_deg, 3),
        "bound_deg": round(motion.bound_deg, 3),
    }
    if suffix == ".bvh":
        clip = motion_from_rotations(
            prior.skeleton, motion.rotations, None, frame_time=1.0 / motion.fps, project=True
        )
        write_bvh(path, clip)
        return summary
    from .bodies import anny_model
    from .gltf import write_glb
    from .retarget import AnnyRig, Retargeter

    check_posable(prior)
    body = prior.sample_bodies(1, seed=seed)
    model = anny_model() if model is None else model
    rig = AnnyRig.from_vertices(model, body)[0]
    poses = Retargeter(prior.skeleton, rig).bone_poses(motion.rotations)
    poses[..., :3, 3] += _motion_floor(model, rig, body[0], poses)
    write_glb(path, rig, body[0], prior.faces, poses, fps=motion.fps)
    return {**summary, "body_seed": seed}
