"""The pose training set (thesis §6.2.3) and pose representations.

A pose is the set of local joint rotations of a skeleton with the root's global rotation and
translation excluded (§6.2.3: "excluding that of the Hips root joint as it describes global
rotations"): the root rotation is set to the identity. Poses are sampled from each clip at a
regular rate, 4 frames a second by default as in the thesis.

Sources: a BVH file, a folder of BVH files sharing one hierarchy, or the CMU exponential-map
set (``.npz`` with ``data`` (N,117), ``clip_names``, ``clip_lengths``), whose poses are put on
the 31-joint CMU BVH skeleton (`cmu_expmap_skeleton`) so they can be written as BVH.

Representations (`encode`/`decode`, per joint, concatenated over joints):
``"euler"`` 3 angles in radians in the joint's channel order (the thesis' choice);
``"expmap"`` the rotation vector (axis times angle, radians);
``"rot6d"`` the first two columns of the rotation matrix (Zhou et al. 2019, "On the Continuity
of Rotation Representations in Neural Networks"), decoded by Gram-Schmidt.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from shapemetric.errors import InvalidInputError
from shapemetric.files import read_npz
from shapemetric.human.bvh import (
    Motion,
    Skeleton,
    complete_order,
    motion_from_rotations,
    read_bvh,
    rotations_from_values,
)

SAMPLING_FPS = 4.0
"""Poses a second taken from each clip (§6.2.3: "a regular sampling rate of 4 frames/second")."""

TRAINING_FPS = 30.0
"""Poses a second the bundled pose prior trains on: every 4th frame of the 120 fps CMU clips,
7.4 times the poses of 4 fps (see docs/decisions/human-poses.md). Measures still compare at
`SAMPLING_FPS`, where neighbouring poses of a clip are a quarter of a second apart."""

REPRESENTATIONS = ("euler", "expmap", "rot6d")
FEATURE_SIZE = {"euler": 3, "expmap": 3, "rot6d": 6}
"""Numbers a joint in each representation."""

IDENTITY_ATOL = 1e-6
"""A joint whose rotation is within this many radians of the identity in every pose is fixed."""

# ----------------------------------------------------------------------------------------
# The CMU exponential-map skeleton
#
# The exp-map set is the CMU data of Li et al. 2018 ("Convolutional Sequence to Sequence Model
# for Human Dynamics", github.com/chaneyddtt/Convolutional-Sequence-to-Sequence-Model-for-
# Human-Dynamics): a frame is 3 root position values, then 38 joints x 3 exp-map values, the
# root's first. Its joint tree and bone offsets are those of `_some_variables_cmu()` in
# wei-mao-2019/LearnTrajDep, utils/forward_kinematics.py (Mao et al. 2019; commit eebaf34),
# which multiplies them by 70; we keep them unscaled, the unit of the data's root positions and
# of CMU's own BVH conversions (1/0.45 inch, about 5.6 cm; the hips stand about 18 units high).
#
# The 38 joints are exactly the 31 joints of CMU's BVH skeleton (e.g. assimp's 01_01.bvh, same
# order, offsets of another subject) plus one leaf joint for each of its 7 End Sites; the leaf
# joints never rotate (their exp-map values are all 0). We name the joints as in 01_01.bvh
# (the exp-map set has no names) and make the leaves End Sites.
#
# Convention: that forward kinematics uses row vectors, x_child = offset @ R_parent + x_parent
# and R_child = expmap2rotmat(v) @ R_parent (Rodrigues' formula, the usual rotation of vector
# v), so in the column-vector convention of BVH the local rotation is the TRANSPOSE,
# Rotation.from_rotvec(v).as_matrix().T. Checked on the data: with it knees flex backwards in
# every frame of the walking and running clips and the ankles come down to the floor; without
# the transpose every knee bends forwards.
#
# Frame rate: 120 frames a second, measured on the data, not taken from its authors. Li et al.
# said (issue #4 of their repository, 2020) the data were "downsampled to 30Hz", but at 30 fps
# the walking clips would have a 4.5 s gait cycle at 0.3 m/s and the running clips 0.8 m/s;
# at 120 fps they have a 1.1 s gait cycle (130-145 frames) at 1.2 m/s, and running a 0.7 s
# cycle at 3.3 m/s, as people walk and run. `load_poses(source_fps=...)` overrides it.
#
# Frame 0 of every clip is one and the same near-rest pose (7 non-zero values of the ~70 that
# move in every other frame; the step to frame 1 is about 50 times a typical frame-to-frame
# step): a conversion artifact, which `load_poses` leaves out (`read_cmu_expmap` keeps it).

EXPMAP_SOURCE_FPS = 120.0
"""Frame rate of the CMU exp-map clips (measured from their gait, see above)."""

EXPMAP_JOINTS = 38
EXPMAP_VALUES = 3 + 3 * EXPMAP_JOINTS

# parent of each of the 38 joints (the source lists them 1-based)
_EXPMAP_PARENTS = [-1, 0, 1, 2, 3, 4, 5, 0, 7, 8, 9, 10, 11, 0, 13, 14, 15, 16, 17, 18] + [
    15,
    20,
    21,
    22,
    23,
    24,
    25,
    23,
    27,
    15,
    29,
    30,
    31,
    32,
    33,
    34,
    32,
    36,
]

# (38, 3) bone offsets in the parent's frame, unscaled (see above); "end" rows are End Sites
_EXPMAP_OFFSETS = np.array(
    [
        [0, 0, 0],  # 0 Hips
        [0, 0, 0],  # 1 LHipJoint
        [1.65674, -1.80282, 0.62477],  # 2 LeftUpLeg
        [2.5972, -7.13576, 0],  # 3 LeftLeg
        [2.49236, -6.8477, 0],  # 4 LeftFoot
        [0.19704, -0.54136, 2.14581],  # 5 LeftToeBase
        [0, 0, 1.11249],  # 6 end of LeftToeBase
        [0, 0, 0],  # 7 RHipJoint
        [-1.6107, -1.80282, 0.62476],  # 8 RightUpLeg
        [-2.59502, -7.12977, 0],  # 9 RightLeg
        [-2.4678, -6.78024, 0],  # 10 RightFoot
        [-0.23024, -0.63258, 2.13368],  # 11 RightToeBase
        [0, 0, 1.11569],  # 12 end of RightToeBase
        [0, 0, 0],  # 13 LowerBack
        [0.01961, 2.0545, -0.14112],  # 14 Spine
        [0.01021, 2.06436, -0.05921],  # 15 Spine1
        [0, 0, 0],  # 16 Neck
        [0.00713, 1.56711, 0.14968],  # 17 Neck1
        [0.03429, 1.56041, -0.10006],  # 18 Head
        [0.01305, 1.6256, -0.05265],  # 19 end of Head
        [0, 0, 0],  # 20 LeftShoulder
        [3.54205, 0.90436, -0.17364],  # 21 LeftArm
        [4.86513, 0, 0],  # 22 LeftForeArm
        [3.35554, 0, 0],  # 23 LeftHand
        [0, 0, 0],  # 24 LeftFingerBase
        [0.66117, 0, 0],  # 25 LFingers
        [0.53306, 0, 0],  # 26 end of LFingers
        [0, 0, 0],  # 27 LThumb
        [0.5412, 0, 0.5412],  # 28 end of LThumb
        [0, 0, 0],  # 29 RightShoulder
        [-3.49802, 0.75994, -0.32616],  # 30 RightArm
        [-5.02649, 0, 0],  # 31 RightForeArm
        [-3.36431, 0, 0],  # 32 RightHand
        [0, 0, 0],  # 33 RightFingerBase
        [-0.73041, 0, 0],  # 34 RFingers
        [-0.58887, 0, 0],  # 35 end of RFingers
        [0, 0, 0],  # 36 RThumb
        [-0.59786, 0, 0.59786],  # 37 end of RThumb
    ],
    dtype=np.float64,
)

CMU_JOINT_NAMES = (
    "Hips LHipJoint LeftUpLeg LeftLeg LeftFoot LeftToeBase RHipJoint RightUpLeg RightLeg "
    "RightFoot RightToeBase LowerBack Spine Spine1 Neck Neck1 Head LeftShoulder LeftArm "
    "LeftForeArm LeftHand LeftFingerBase LFingers LThumb RightShoulder RightArm RightForeArm "
    "RightHand RightFingerBase RFingers RThumb"
).split()
"""The 31 joints of CMU's BVH skeleton, in file order."""

_EXPMAP_LEAVES = (6, 12, 19, 26, 28, 35, 37)
_EXPMAP_KEPT = np.array([j for j in range(EXPMAP_JOINTS) if j not in _EXPMAP_LEAVES])


def cmu_expmap_skeleton() -> Skeleton:
    """The 31-joint CMU BVH skeleton with the exp-map set's offsets (units of 1/0.45 inch).

    Channels as in CMU's BVH files: the root ``Xposition Yposition Zposition Zrotation
    Yrotation Xrotation``, every other joint ``Zrotation Yrotation Xrotation``.
    """
    new_index = {int(old): new for new, old in enumerate(_EXPMAP_KEPT)}
    parents = [-1] + [new_index[_EXPMAP_PARENTS[int(j)]] for j in _EXPMAP_KEPT[1:]]
    end_sites: list = [None] * len(_EXPMAP_KEPT)
    for leaf in _EXPMAP_LEAVES:
        end_sites[new_index[_EXPMAP_PARENTS[leaf]]] = _EXPMAP_OFFSETS[leaf]
    rotation = ("Zrotation", "Yrotation", "Xrotation")
    channels = [("Xposition", "Yposition", "Zposition") + rotation] + [rotation] * 30
    return Skeleton(
        CMU_JOINT_NAMES, np.array(parents), _EXPMAP_OFFSETS[_EXPMAP_KEPT], channels, end_sites
    )


def expmap_rotations(rows) -> tuple[np.ndarray, np.ndarray]:
    """CMU exp-map frames (F,117) -> local rotations (F,31,3,3) on `cmu_expmap_skeleton` and
    root positions (F,3). The 7 leaf joints are dropped (they carry no rotation)."""
    rows = np.asarray(rows, dtype=np.float64)
    f = len(rows)
    vectors = rows[:, 3:].reshape(f, EXPMAP_JOINTS, 3)[:, _EXPMAP_KEPT]
    matrices = Rotation.from_rotvec(vectors.reshape(-1, 3)).as_matrix()
    matrices = np.swapaxes(matrices, -1, -2)  # row-vector convention of the source, see above
    return matrices.reshape(f, len(_EXPMAP_KEPT), 3, 3), rows[:, :3].copy()


def _read_expmap_npz(path: Path):
    """(data (N,117) float64, clip names, clip lengths) of an exp-map .npz, validated."""
    arrays = read_npz(path, "CMU exp-map pose")
    missing = [k for k in ("data", "clip_names", "clip_lengths") if k not in arrays]
    if missing:
        raise InvalidInputError(
            f"{path}: not a CMU exp-map pose file: an .npz archive without {', '.join(missing)}"
        )
    data, names, lengths = arrays["data"], arrays["clip_names"], arrays["clip_lengths"]
    if data.ndim != 2 or data.shape[1] != EXPMAP_VALUES:
        raise InvalidInputError(
            f"{path}: data has shape {data.shape}, a CMU exp-map set has (N, {EXPMAP_VALUES})"
        )
    lengths = np.asarray(lengths).reshape(-1)
    if not np.issubdtype(lengths.dtype, np.integer) or np.any(lengths <= 0):
        raise InvalidInputError(f"{path}: clip_lengths should be positive integers")
    if len(names) != len(lengths) or int(lengths.sum()) != len(data):
        raise InvalidInputError(
            f"{path}: {len(names)} clip names and {len(lengths)} clip lengths summing to "
            f"{int(lengths.sum())} do not match the {len(data)} frames"
        )
    data = np.asarray(data, dtype=np.float64)
    if not np.all(np.isfinite(data)):
        raise InvalidInputError(f"{path}: data has NaN or infinite values")
    return data, [str(n) for n in names], lengths.astype(np.int64)


def read_cmu_expmap(path, fps: float = EXPMAP_SOURCE_FPS) -> list[tuple[str, Motion]]:
    """Every clip of a CMU exp-map .npz as (clip name, Motion on `cmu_expmap_skeleton`), all
    frames (frame 0 included), root translation and rotation included."""
    data, names, lengths = _read_expmap_npz(Path(path))
    skeleton = cmu_expmap_skeleton()
    out = []
    for name, rows in zip(names, np.split(data, np.cumsum(lengths)[:-1]), strict=True):
        rotations, translation = expmap_rotations(rows)
        out.append((name, motion_from_rotations(skeleton, rotations, translation, 1.0 / fps)))
    return out


# ----------------------------------------------------------------------------------------
# The pose set


@dataclass(eq=False)
class PoseSet:
    """Poses for training: local rotations with the root's excluded.

    rotations (n,J,3,3): local joint rotations on ``skeleton``, the root's set to the identity;
    joint_mask (J,) bool: the joints that move (not the root, not joints without rotation
    channels, not joints whose rotation is the identity in every pose); clip (n,) int: each
    pose's clip, an index into ``source["clips"]``; source: provenance, JSON-able (path,
    format, sampling fps, per clip its name, frame count, fps and pose count).
    """

    rotations: np.ndarray
    skeleton: Skeleton
    joint_mask: np.ndarray
    clip: np.ndarray
    source: dict

    def __len__(self) -> int:
        return len(self.rotations)

    @property
    def joints(self) -> np.ndarray:
        """Indices (M,) of the moving joints."""
        return np.flatnonzero(self.joint_mask)

    def features(self, kind: str) -> np.ndarray:
        """The moving joints' rotations as (n, M*d) vectors in representation ``kind``."""
        return encode(self.rotations[:, self.joint_mask], kind, self.skeleton, self.joint_mask)

    def rotations_from_features(self, features, kind: str) -> np.ndarray:
        """(n, M*d) features -> (n,J,3,3) rotations on the whole skeleton (others: identity)."""
        moving = decode(features, kind, self.skeleton, self.joint_mask)
        full = np.broadcast_to(np.eye(3), (len(moving), self.skeleton.n_joints, 3, 3)).copy()
        full[:, self.joint_mask] = moving
        return full

    def to_motion(self, rotations=None, frame_time: float | None = None) -> Motion:
        """Poses (n,J,3,3) (default: the set's own) as a BVH Motion, root at the origin, one
        pose a frame (default frame time: 1 / sampling fps)."""
        rotations = self.rotations if rotations is None else rotations
        if frame_time is None:
            frame_time = 1.0 / (self.source.get("sampling_fps") or SAMPLING_FPS)
        return motion_from_rotations(self.skeleton, rotations, None, frame_time)

    def subset(self, index) -> PoseSet:
        """The poses ``index`` selects (same skeleton, mask and source)."""
        return PoseSet(
            self.rotations[index], self.skeleton, self.joint_mask, self.clip[index], self.source
        )


def sample_indices(n_frames: int, source_fps: float, fps: float | None) -> np.ndarray:
    """Frames taken from a clip at ``fps``: the frames nearest k / fps seconds, k = 0, 1, ...

    i.e. frame round(k * source_fps / fps); a 120 fps clip at 4 fps gives every 30th frame,
    1 + floor((F - 1) / 30) of them. ``fps`` None takes every frame.
    """
    if fps is None:
        return np.arange(n_frames)
    if not (math.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"sampling rate should be > 0 frames a second, is {fps}")
    if fps > source_fps * (1 + 1e-6):
        raise InvalidInputError(f"sampling at {fps:g} fps exceeds the clip's {source_fps:g} fps")
    step = source_fps / fps
    k = np.arange(int((n_frames - 0.5) // step) + 1)
    index = np.floor(k * step + 0.5).astype(np.int64)
    return index[index < n_frames]


def load_poses(
    path, fps: float | None = SAMPLING_FPS, *, source_fps: float | None = None
) -> PoseSet:
    """Load a pose set from a .bvh file, a folder of .bvh files (recursive) or a CMU exp-map .npz.

    Poses are taken at ``fps`` from each clip (None: all frames), each clip's frame rate
    being its own frame time's (BVH) or `EXPMAP_SOURCE_FPS` (exp-map), unless ``source_fps``
    is given. The folder's files must share one hierarchy (names, parents, channels); the
    skeleton is the first file's (sorted by path), offsets included.
    """
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.rglob("*") if p.suffix.lower() == ".bvh" and p.is_file())
        if not files:
            raise InvalidInputError(f"{path}: no .bvh files in this folder")
        clips = _bvh_clips(files, path)
        fmt = "bvh folder"
    elif not path.exists():
        raise InvalidInputError(f"{path}: no such file or folder")
    elif path.suffix.lower() == ".bvh":
        clips = _bvh_clips([path], path.parent)
        fmt = "bvh"
    elif path.suffix.lower() == ".npz":
        clips = _expmap_clips(path)
        fmt = "cmu expmap"
    else:
        raise InvalidInputError(
            f"{path}: not a pose file: poses come from a .bvh file, a folder of them or a CMU "
            "exp-map .npz"
        )
    skeleton = clips[0][1]
    parts, clip_ids, records = [], [], []
    for i, (name, _, n_frames, clip_fps, rotations_at) in enumerate(clips):
        clip_fps = source_fps or clip_fps
        index = sample_indices(n_frames, clip_fps, fps)
        parts.append(rotations_at(index))
        clip_ids.append(np.full(len(index), i))
        records.append({"name": name, "frames": n_frames, "fps": clip_fps, "poses": len(index)})
    rotations = np.concatenate(parts)
    rotations[:, 0] = np.eye(3)  # the root's global rotation is excluded
    source = {
        "path": str(path),
        "format": fmt,
        "sampling_fps": fps,
        "poses": len(rotations),
        "clips": records,
    }
    if fmt == "cmu expmap":
        source["skeleton"] = "CMU 31-joint BVH skeleton, exp-map set offsets (cmu_expmap_skeleton)"
        source["note"] = (
            "frame 0 of each clip (a conversion artifact) left out; frames count the rest"
        )
    mask = moving_joints(skeleton, rotations)
    return PoseSet(rotations, skeleton, mask, np.concatenate(clip_ids), source)


def moving_joints(skeleton: Skeleton, rotations, atol: float = IDENTITY_ATOL) -> np.ndarray:
    """(J,) bool: joints other than the root with rotation channels whose rotation (n,J,3,3)
    differs from the identity by more than ``atol`` radians in some pose."""
    rotations = np.asarray(rotations)
    n, j = rotations.shape[:2]
    angle = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).magnitude().reshape(n, j)
    mask = angle.max(axis=0) > atol
    mask[0] = False
    mask &= np.array([bool(skeleton.rotation_order(k)) for k in range(j)])
    return mask


def _bvh_clips(files, folder: Path):
    """(name, skeleton, frames, fps, rotations_at) per BVH file, all of one hierarchy."""
    clips = []
    first = None
    for file in files:
        motion = read_bvh(file)
        if first is None:
            first = (file, motion.skeleton)
        elif not motion.skeleton.same_hierarchy(first[1]):
            raise InvalidInputError(
                f"{file}: its hierarchy differs from {first[0]}'s "
                f"({_hierarchy_difference(motion.skeleton, first[1])})"
            )
        name = file.relative_to(folder).as_posix()

        def rotations_at(index, motion=motion):
            return rotations_from_values(motion.skeleton, motion.values[index])

        clips.append((name, first[1], motion.n_frames, motion.fps, rotations_at))
    return clips


def _hierarchy_difference(a: Skeleton, b: Skeleton) -> str:
    if a.n_joints != b.n_joints:
        return f"{a.n_joints} joints, not {b.n_joints}"
    for j in range(a.n_joints):
        if a.names[j] != b.names[j]:
            return f"joint {j} is {a.names[j]}, not {b.names[j]}"
        if a.parents[j] != b.parents[j]:
            return f"joint {a.names[j]} has another parent"
        if a.channels[j] != b.channels[j]:
            return f"joint {a.names[j]} has channels {' '.join(a.channels[j]) or 'none'}"
    return "same"


def _expmap_clips(path: Path):
    data, names, lengths = _read_expmap_npz(path)
    skeleton = cmu_expmap_skeleton()
    clips = []
    for name, rows in zip(names, np.split(data, np.cumsum(lengths)[:-1]), strict=True):
        rows = rows[1:]  # frame 0 is an artifact, see above

        def rotations_at(index, rows=rows):
            return expmap_rotations(rows[index])[0]

        clips.append((name, skeleton, len(rows), EXPMAP_SOURCE_FPS, rotations_at))
    return clips


# ----------------------------------------------------------------------------------------
# representations


def joint_orders(skeleton: Skeleton, joint_mask=None) -> list[str]:
    """Each (masked) joint's Euler order, its rotation channels' completed to 3 axes
    (``"ZYX"`` for a joint without rotation channels)."""
    joints = range(skeleton.n_joints) if joint_mask is None else np.flatnonzero(joint_mask)
    return [complete_order(skeleton.rotation_order(int(j)) or "ZYX") for j in joints]


def _orders(n_joints: int, skeleton, joint_mask, orders) -> list[str]:
    if skeleton is not None:
        orders = joint_orders(skeleton, joint_mask)
    elif orders is None or isinstance(orders, str):
        orders = [orders or "ZYX"] * n_joints
    orders = [str(o).upper() for o in orders]
    if len(orders) != n_joints:
        raise InvalidInputError(f"{len(orders)} Euler orders for {n_joints} joints")
    for o in orders:
        if sorted(o) != ["X", "Y", "Z"]:
            raise InvalidInputError(f"bad Euler order {o!r}: three distinct axes of X, Y, Z")
    return orders


def _check_kind(kind: str) -> int:
    if kind not in FEATURE_SIZE:
        raise InvalidInputError(
            f"unknown pose representation {kind!r}; choose from {', '.join(REPRESENTATIONS)}"
        )
    return FEATURE_SIZE[kind]


def encode(rotations, kind: str, skeleton: Skeleton | None = None, joint_mask=None, *, orders=None):
    """Rotations (...,J,3,3) -> features (..., J*d) in representation ``kind`` (see module doc).

    Euler orders (``kind="euler"``) come from ``skeleton`` (its joints, or those ``joint_mask``
    selects: then J is the mask's count), else from ``orders`` (one order or J), default ZYX.
    """
    d = _check_kind(kind)
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.ndim < 3 or rotations.shape[-2:] != (3, 3):
        raise InvalidInputError(
            f"rotations should have shape (..., J, 3, 3), have {rotations.shape}"
        )
    lead, j = rotations.shape[:-3], rotations.shape[-3]
    flat = rotations.reshape(-1, j, 3, 3)
    if kind == "rot6d":
        out = np.concatenate([flat[..., :, 0], flat[..., :, 1]], axis=-1)
    elif kind == "expmap":
        out = Rotation.from_matrix(flat.reshape(-1, 3, 3)).as_rotvec().reshape(-1, j, 3)
    else:
        out = np.empty((len(flat), j, 3))
        for order, joints in _group(_orders(j, skeleton, joint_mask, orders)):
            r = Rotation.from_matrix(flat[:, joints].reshape(-1, 3, 3))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # gimbal lock: angles still valid
                out[:, joints] = r.as_euler(order).reshape(len(flat), len(joints), 3)
    return out.reshape(lead + (j * d,))


def decode(features, kind: str, skeleton: Skeleton | None = None, joint_mask=None, *, orders=None):
    """Features (..., J*d) -> rotations (...,J,3,3); the inverse of `encode` (same arguments).

    Any feature vector decodes to proper rotations (rot6d: Gram-Schmidt on the two columns).
    """
    d = _check_kind(kind)
    features = np.asarray(features, dtype=np.float64)
    if features.ndim < 1 or features.shape[-1] % d:
        raise InvalidInputError(
            f"{kind} features should have a multiple of {d} values, have {features.shape}"
        )
    lead, j = features.shape[:-1], features.shape[-1] // d
    flat = features.reshape(-1, j, d)
    if kind == "rot6d":
        out = gram_schmidt(flat[..., :3], flat[..., 3:])
    elif kind == "expmap":
        out = Rotation.from_rotvec(flat.reshape(-1, 3)).as_matrix().reshape(-1, j, 3, 3)
    else:
        out = np.empty((len(flat), j, 3, 3))
        for order, joints in _group(_orders(j, skeleton, joint_mask, orders)):
            r = Rotation.from_euler(order, flat[:, joints].reshape(-1, 3))
            out[:, joints] = r.as_matrix().reshape(len(flat), len(joints), 3, 3)
    return out.reshape(lead + (j, 3, 3))


def gram_schmidt(a1, a2) -> np.ndarray:
    """Rotation matrices (...,3,3) with columns b1 = a1/|a1|, b2 = a2 made orthogonal to b1 and
    normalised, b3 = b1 x b2, from (...,3) vectors a1 and a2 (Zhou et al. 2019)."""
    eps = 1e-12
    b1 = a1 / np.maximum(np.linalg.norm(a1, axis=-1, keepdims=True), eps)
    b2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    b2 = b2 / np.maximum(np.linalg.norm(b2, axis=-1, keepdims=True), eps)
    return np.stack([b1, b2, np.cross(b1, b2)], axis=-1)


def _group(orders: list[str]):
    groups: dict[str, list[int]] = {}
    for j, o in enumerate(orders):
        groups.setdefault(o, []).append(j)
    return list(groups.items())


# ----------------------------------------------------------------------------------------
# plausibility


@dataclass(eq=False)
class AngleRanges:
    """Per joint and Euler axis, the range of the data: joints (M,) skeleton indices, orders
    (M,) Euler orders, low and high (M,3) radians, in each joint's order."""

    joints: np.ndarray
    orders: list
    low: np.ndarray
    high: np.ndarray


def joint_angle_ranges(pose_set: PoseSet) -> AngleRanges:
    """The min and max Euler angle (radians) of each moving joint and axis over the pose set."""
    orders = joint_orders(pose_set.skeleton, pose_set.joint_mask)
    angles = _euler(pose_set.rotations[:, pose_set.joint_mask], orders)
    return AngleRanges(pose_set.joints, orders, angles.min(axis=0), angles.max(axis=0))


ANGLE_ROUNDOFF = 1e-9
"""Radians an Euler angle read back from a rotation matrix may differ from the one it was built
from (double precision gives about 1e-15): the default margin of `angles_within`, so a pose
clamped onto a range's bound, or onto a joint the data hold at one angle, counts as inside."""


def angles_within(
    ranges: AngleRanges, rotations, margin: float = ANGLE_ROUNDOFF, per_pose: bool = False
):
    """Fraction of Euler angles of poses (n,J,3,3) (or (n,M,3,3): the moving joints only)
    inside ``ranges`` widened by ``margin`` radians: a float, or (n,) with ``per_pose``."""
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.shape[-3] != len(ranges.joints):
        if rotations.shape[-3] <= int(ranges.joints.max(initial=-1)):
            raise InvalidInputError(
                f"poses have {rotations.shape[-3]} joints; the ranges are of {len(ranges.joints)} "
                "moving joints of a larger skeleton"
            )
        rotations = rotations[..., ranges.joints, :, :]
    angles = _euler(rotations, ranges.orders)
    inside = (angles >= ranges.low - margin) & (angles <= ranges.high + margin)
    inside = inside.reshape(len(inside), -1)
    return inside.mean(axis=1) if per_pose else float(inside.mean())


def clamp_to_ranges(ranges: AngleRanges, rotations) -> np.ndarray:
    """Joint-limit-aware decoding: poses (n,J,3,3) (or (n,M,3,3), the moving joints only)
    with every Euler angle of the ranges' joints clipped into ``ranges``; other joints as given.

    A joint the data never turn about an axis (a hinge's other two axes, a joint held at one
    rotation) then stays exactly as in the data, and no angle leaves the range seen in mocap.
    """
    rotations = np.array(rotations, dtype=np.float64)
    moving = rotations.shape[-3] == len(ranges.joints)  # as in `angles_within`
    if not moving and rotations.shape[-3] <= int(ranges.joints.max(initial=-1)):
        raise InvalidInputError(
            f"poses have {rotations.shape[-3]} joints; the ranges are of {len(ranges.joints)} "
            "moving joints of a larger skeleton"
        )
    part = rotations if moving else rotations[..., ranges.joints, :, :]
    angles = np.clip(_euler(part, ranges.orders), ranges.low, ranges.high)
    clamped = decode(angles.reshape(len(part), -1), "euler", orders=ranges.orders)
    if moving:
        return clamped
    rotations[..., ranges.joints, :, :] = clamped
    return rotations


def _euler(rotations, orders) -> np.ndarray:
    n, m = rotations.shape[:2]
    return encode(rotations, "euler", orders=orders).reshape(n, m, 3)


SPLITS = ("train", "test", "all")


def has_split(poses: PoseSet) -> bool:
    """Whether the clips' names put them in ``train/`` and ``test/`` folders."""
    names = [str(clip.get("name", "")) for clip in poses.source.get("clips", [])]
    return any(f"/{s}/" in f"/{name}" for name in names for s in ("train", "test"))


def split_poses(poses: PoseSet, split: str) -> PoseSet:
    """The poses of the clips of one split, read from the clip names' ``/train/`` or
    ``/test/`` folder (as in the CMU exp-map set); ``"all"`` keeps every pose.

    A source without such names has no split: asking for one is an error.
    """
    if split not in SPLITS:
        raise InvalidInputError(f"unknown pose split {split!r}; choose from {', '.join(SPLITS)}")
    if split == "all":
        return poses
    names = [str(clip.get("name", "")) for clip in poses.source.get("clips", [])]
    marked = np.array([f"/{split}/" in f"/{name}" for name in names], dtype=bool)
    if not has_split(poses):
        raise InvalidInputError(
            f"{poses.source.get('path', 'the pose source')}: its clips are not split into "
            "train/ and test/; use split 'all' and give held-out poses separately"
        )
    keep = marked[poses.clip]
    if not keep.any():
        raise InvalidInputError(f"{poses.source.get('path')}: no clip in the {split} split")
    return poses.subset(np.flatnonzero(keep))
