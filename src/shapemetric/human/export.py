"""Writing sampled humans as files Blender opens: bodies as PLY/OBJ, poses as one BVH, and
posed bodies (each body in a sampled pose, skinned by anny) as meshes and rigged ``.glb``.

Every written body stands on the floor, as Blender and game engines expect: its lowest point
at height 0 (z in the z-up PLY/OBJ, y in glTF) and its origin between its feet
(``floor_offset``); a pose without root motion is stood over its feet (`pose_bodies`) and
dropped onto its lowest foot."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from ..files import atomic_folder
from .bodies import UP_AXIS
from .bvh import POSITION_CHANNELS, motion_from_rotations, write_bvh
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
    rotations : (n, J, 3, 3) the poses on the model's skeleton as applied (root balanced).
    """

    rest: np.ndarray
    posed: np.ndarray
    rigs: list
    bone_poses: np.ndarray
    rotations: np.ndarray


def pose_bodies(
    prior: HumanPrior, vertices: np.ndarray, rotations: np.ndarray, model=None, balance=True
) -> PosedBodies:
    """Put bodies (n, V, 3) (anny's topology, metres) in poses (n, J, 3, 3) on the model's
    skeleton: each pose is retargeted onto the body's own anny skeleton and the body skinned
    with anny's weights. ``model`` is an `bodies.anny_model()` to reuse (built when None).

    With ``balance`` (the default) the poses' root rotation, which the prior leaves out, is
    replaced by the tilt that stands each pose over its feet (`balance.balance_roots`);
    without, each pose keeps the root rotation it is given (the prior's: level)."""
    from .bodies import anny_model
    from .retarget import AnnyRig, Retargeter, skin, skinning_transforms

    check_posable(prior)
    vertices = np.asarray(vertices)
    rotations = np.asarray(rotations)
    if len(vertices) != len(rotations):
        raise InvalidInputError(f"{len(vertices)} bodies but {len(rotations)} poses")
    if balance:
        from .balance import balance_roots

        rotations = balance_roots(prior.skeleton, rotations)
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


#: frames skinned at a time when every frame of a motion is
SKIN_CHUNK = 128


def _motion_floor(model, rig, rest, poses, spread: int | None = FLOOR_FRAMES) -> np.ndarray:
    """(3,) one translation for a whole motion: its lowest point over (a spread of up to
    ``spread``, None: all) frames on the floor, its origin between the feet of the first
    frame."""
    from .retarget import skin, skinning_transforms

    n = len(poses) if spread is None else min(len(poses), spread)
    frames = np.unique(np.linspace(0, len(poses) - 1, n).astype(int))
    offset = floor_offset(skin(model, rest, skinning_transforms(rig, poses[:1]))[0])
    lowest = np.inf
    for start in range(0, len(frames), SKIN_CHUNK):
        chunk = poses[frames[start : start + SKIN_CHUNK]]
        posed = skin(model, rest, skinning_transforms(rig, chunk))
        lowest = min(lowest, float(posed[..., 2].min()))
    offset[2] = -lowest
    return offset


def _animated_body(model, body, skeleton, rotations, root=None, spread=FLOOR_FRAMES):
    """A body (V, 3) (anny's topology and placement) rigged and animated by poses (N, J, 3, 3)
    of a CMU-named ``skeleton`` (``root`` (N, 3): its root translations, file units), standing
    on the floor (`_motion_floor`): its rig, (N, B, 4, 4) bone poses and the `Retargeter`."""
    from .retarget import AnnyRig, Retargeter

    rig = AnnyRig.from_vertices(model, body[None])[0]
    retargeter = Retargeter(skeleton, rig)
    poses = retargeter.bone_poses(rotations, root)
    poses[..., :3, 3] += _motion_floor(model, rig, body, poses, spread)
    return rig, poses, retargeter


def motion_body(prior: HumanPrior, seed: int = 0) -> np.ndarray:
    """(V, 3) the rest body `write_motion` animates in a ``.glb``: body ``seed`` of the body
    prior (where anny puts its bodies; `write_motion` stands it on the floor)."""
    check_posable(prior)
    return prior.sample_bodies(1, seed=seed)[0]


def write_motion(path: Path, prior: HumanPrior, motion, seed: int = 0, model=None) -> dict:
    """Write a `motion.MotionPath` as ``.bvh`` (on the model's skeleton, root at the origin)
    or ``.glb`` (body ``seed`` of the body prior, `motion_body`, rigged and skinned, animated
    by the motion retargeted onto its skeleton). Returns a summary dict."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MOTION_FORMATS:
        raise InvalidInputError(f"{path}: a motion is written as .glb or .bvh, not {suffix!r}")
    summary = {
        "output": str(path),
        "frames": int(len(motion.rotations)),
        "fps": motion.fps,
        "keys": int(len(motion.keys)),
        "keys_redrawn": int(getattr(motion, "redrawn_keys", 0)),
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

    body = motion_body(prior, seed)
    model = anny_model() if model is None else model
    rig, poses, _ = _animated_body(model, body, prior.skeleton, motion.rotations)
    write_glb(path, rig, body, prior.faces, poses, fps=motion.fps)
    return {**summary, "body_seed": seed}


#: the longest clip `retarget_clip` reads, and the most frames it writes (at 120 frames a
#: second, about 14 minutes and 4 minutes; at 30, 16 minutes written)
MAX_CLIP_FRAMES = 100_000
MAX_FRAMES = 30_000


def read_body(path, model=None) -> tuple[np.ndarray, np.ndarray]:
    """A rest body from a mesh file on anny's topology (a body `human sample` writes, standing
    on the floor): (V, 3) vertices where anny puts its bodies (`retarget.place_body`) and the
    file's (F, 3) triangles. InvalidInputError, naming the file, for anything else."""
    from ..mesh.io import load_shape
    from .bodies import anny_model
    from .retarget import REST_BODY_TOLERANCE, place_body

    shape = load_shape(path)
    if shape.faces is None:
        raise InvalidInputError(f"{path}: a point cloud, not a body mesh")
    model = anny_model() if model is None else model
    try:
        vertices, error = place_body(model, shape.vertices)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: {exc} (give a body `human sample` wrote)") from None
    if error > REST_BODY_TOLERANCE:
        raise InvalidInputError(
            f"{path}: not an anny body in its rest pose (a vertex {error * 100:.1f} cm from the "
            "nearest one); give one from the bodies/ folder `human sample` writes"
        )
    return vertices, shape.faces


def check_clip(clip, fps: float | None = None, source: str = "the clip") -> None:
    """Raise InvalidInputError, one line, unless `retarget_clip` can put ``clip`` on a body at
    ``fps`` (None: its own rate): CMU joint names (`retarget.check_retargetable`), at most
    ``MAX_CLIP_FRAMES`` frames read and ``MAX_FRAMES`` written."""
    from .retarget import check_retargetable

    check_retargetable(clip.skeleton, f"{source}: its skeleton")
    if clip.n_frames > MAX_CLIP_FRAMES:
        raise InvalidInputError(
            f"{source}: {clip.n_frames} frames, more than the {MAX_CLIP_FRAMES} read at most"
        )
    fps = clip.fps if fps is None else float(fps)
    seconds = (clip.n_frames - 1) * clip.frame_time
    frames = int(np.floor(seconds * fps + 1e-9)) + 1
    if frames > MAX_FRAMES:
        raise InvalidInputError(
            f"{source}: {seconds:.1f} s at {fps:g} fps is {frames} frames, more than the "
            f"{MAX_FRAMES} written at most (a lower --fps, or a shorter clip)"
        )


def retarget_clip(
    path, clip, body, faces, fps: float | None = None, model=None, source: str = "the clip"
) -> dict:
    """Write a motion-capture clip on an anny body: ``.glb`` (the body rigged, skinned and
    animated) or ``.bvh`` (the animation on the body's own skeleton, `rig_motion`).

    ``clip`` is a `bvh.Motion` with CMU joint names (`retarget.LIMBS`), at any frame rate;
    it is resampled to ``fps`` frames a second (None: its own; `bvh.resample`), at most
    ``MAX_FRAMES`` frames. ``body`` (V, 3) is a rest body on anny's topology where anny puts
    its bodies (`read_body`, or `HumanPrior.sample_bodies`), ``faces`` its triangles. Root
    motion is kept (scaled as `retarget.Retargeter.root_offsets` scales it) and the motion is
    put on the floor as a whole: its lowest point over all frames at height 0, its origin
    between the first frame's feet. ``source`` names the clip in messages. Returns a summary.
    """
    from .bodies import anny_model
    from .bvh import resample

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MOTION_FORMATS:
        raise InvalidInputError(f"{path}: a motion is written as .glb or .bvh, not {suffix!r}")
    check_clip(clip, fps, source)
    fps = clip.fps if fps is None else float(fps)
    rotations, root = resample(clip, fps)
    model = anny_model() if model is None else model
    body = np.asarray(body, dtype=np.float64)
    rig, poses, retargeter = _animated_body(model, body, clip.skeleton, rotations, root, None)
    if suffix == ".glb":
        from .gltf import write_glb

        write_glb(path, rig, body, faces, poses, fps=fps)
    else:
        write_bvh(path, rig_motion(rig, poses, fps))
    return {
        "output": str(path),
        "frames": int(len(poses)),
        "fps": fps,
        "seconds": (len(poses) - 1) / fps,
        "joints_mapped": len(retargeter.primary),
        "clip_joints": clip.skeleton.n_joints,
        "clip_frames": clip.n_frames,
        "clip_fps": clip.fps,
    }


def rig_motion(rig, bone_poses, fps: float):
    """An animated anny rig (bone poses (N, B, 4, 4), anny's axes) as a `bvh.Motion` on its
    own skeleton: a joint per bone, named after it, at the bone's head; y up and facing +z as
    in glTF (`gltf.GLTF_FROM_ANNY`), metres; the root's position channels hold its head."""
    from .bvh import Skeleton
    from .gltf import GLTF_FROM_ANNY

    axes = GLTF_FROM_ANNY[:3, :3]
    poses = np.asarray(bone_poses, dtype=np.float64)
    turned = axes @ poses[..., :3, :3] @ rig.orientations.transpose(0, 2, 1) @ axes.T
    local = turned.copy()  # BVH rotations: each joint's relative to its parent's
    local[:, 1:] = turned[:, rig.parents[1:]].transpose(0, 1, 3, 2) @ turned[:, 1:]
    offsets = (rig.heads - rig.heads[rig.parents]) @ axes.T
    offsets[0] = 0.0
    rotation = ("Zrotation", "Yrotation", "Xrotation")
    channels = [POSITION_CHANNELS + rotation] + [rotation] * (rig.n_bones - 1)
    skeleton = Skeleton(rig.labels, rig.parents, offsets, channels, [None] * rig.n_bones)
    return motion_from_rotations(skeleton, local, poses[:, 0, :3, 3] @ axes.T, 1.0 / fps)
