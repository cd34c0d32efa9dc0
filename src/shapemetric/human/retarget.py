"""Retargeting CMU-skeleton poses onto anny's skeleton, and posing anny bodies with them.

Both skeletons are read the way a BVH file is: each joint's local rotation acts in axes that,
in the rest pose, are the world's, so that a pose is fully described by the world rotation
``G_j`` every joint has turned by from its rest pose (`kinematics.global_transforms`). anny's
bones have their own orientations, but its rest bone frames only enter through the skinning
transforms, so the same reading applies to it: a bone turned by the world rotation ``A_b``
about its head moves the vertices it weighs by ``T_b = [A_b | x_b - A_b h_b]`` (``h_b`` its
rest head, ``x_b`` its posed head, ``x_b = x_p + A_p (h_b - h_p)``).

Retargeting maps each CMU joint to the anny bone at the same place in the body (`JOINT_MAP`;
by anatomy, not by name), and accounts for the two rest poses: CMU's (arms out, legs a little
apart, y up, facing +z) and anny's A-pose (arms about 45 degrees down, z up, facing -y).
For a mapped limb bone, with ``C`` the change of axes and ``O_b`` the smallest rotation taking
the anny bone's rest direction to the CMU segment's rest direction (both in anny's axes;
the identity for the spine, neck and head),

    ``A_b = C G_j C^T O_b``

so the anny segment points where the CMU segment points. The spine, neck and head are read
from the CMU trunk's neutral posture (`NEUTRAL_POSTURE`, how CMU's subjects carry
themselves on average) instead of from CMU's rest pose: a trunk joint's local rotation
``R_j`` drives anny as ``R_j N_j^T``, so that the mocap's usual posture is anny's rest
posture (standing, looking ahead). CMU's rest draws the neck straight; its subjects carry the
head about 20 degrees further forward than that, which read from the rest pose bowed every
retargeted head. Bones that no CMU joint drives (twist bones, fingers, toes beyond the first
phalanx, eyes) turn with their parent. Consequences, which the tests check: CMU's rest limbs on
the neutral trunk put anny's limbs along CMU's rest directions, the neutral trunk leaves
anny's trunk at rest, `anny_rest_rotations` (the CMU rotations of anny's A-pose) gives back
anny's rest mesh exactly, and rotating one CMU joint moves only the vertices of the limb below it.

Lengths: anny's are metres; the CMU skeleton's only give directions (and, for a root
translation, a scale: hip heights are matched). ``torch`` and ``anny`` are needed only by
`AnnyRig.from_vertices` and `skin` (``pip install 'shapemetric[human]'``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.human.bvh import Skeleton
from shapemetric.human.kinematics import check_parents, global_transforms

# (CMU joint, anny bones it drives, CMU joint (or "end:<joint>", its End Site) and anny bone
# whose heads end the segment whose rest directions are matched; None: the bone keeps its
# parent's rest correction). By anatomy: the CMU spine has 3 joints to anny's 5 bones,
# CMU's limbs have no twist bones, CMU's Spine1 and Neck share a position. The spine, neck
# and head have no segment ends: CMU's trunk in its neutral posture (`NEUTRAL_POSTURE`) is
# anny's rest trunk (curved as people stand); matching their rest directions would throw
# anny's head back.
JOINT_MAP: tuple[tuple[str, tuple[str, ...], str | None, str | None], ...] = (
    ("Hips", ("root",), None, None),
    ("LHipJoint", ("pelvis.L",), "LeftUpLeg", "upperleg01.L"),
    ("LeftUpLeg", ("upperleg01.L",), "LeftLeg", "lowerleg01.L"),
    ("LeftLeg", ("lowerleg01.L",), "LeftFoot", "foot.L"),
    ("LeftFoot", ("foot.L",), "LeftToeBase", "toe3-1.L"),
    ("LeftToeBase", tuple(f"toe{k}-1.L" for k in range(1, 6)), "end:LeftToeBase", "toe3-2.L"),
    ("RHipJoint", ("pelvis.R",), "RightUpLeg", "upperleg01.R"),
    ("RightUpLeg", ("upperleg01.R",), "RightLeg", "lowerleg01.R"),
    ("RightLeg", ("lowerleg01.R",), "RightFoot", "foot.R"),
    ("RightFoot", ("foot.R",), "RightToeBase", "toe3-1.R"),
    ("RightToeBase", tuple(f"toe{k}-1.R" for k in range(1, 6)), "end:RightToeBase", "toe3-2.R"),
    ("LowerBack", ("spine05",), None, None),
    ("Spine", ("spine03",), None, None),
    ("Spine1", ("spine01",), None, None),
    ("Neck", ("neck01",), None, None),
    ("Neck1", ("neck03",), None, None),
    ("Head", ("head",), None, None),
    ("LeftShoulder", ("clavicle.L",), "LeftArm", "upperarm01.L"),
    ("LeftArm", ("upperarm01.L",), "LeftForeArm", "lowerarm01.L"),
    ("LeftForeArm", ("lowerarm01.L",), "LeftHand", "wrist.L"),
    ("LeftHand", ("wrist.L",), "LFingers", "finger3-1.L"),
    ("RightShoulder", ("clavicle.R",), "RightArm", "upperarm01.R"),
    ("RightArm", ("upperarm01.R",), "RightForeArm", "lowerarm01.R"),
    ("RightForeArm", ("lowerarm01.R",), "RightHand", "wrist.R"),
    ("RightHand", ("wrist.R",), "RFingers", "finger3-1.R"),
)
"""CMU joint -> the anny bones it drives, and the segment ends matched between rest poses."""

LIMBS = {
    "the pelvis": ("Hips",),
    "the left leg": ("LeftUpLeg", "LeftLeg", "LeftFoot"),
    "the right leg": ("RightUpLeg", "RightLeg", "RightFoot"),
    "the spine": ("Spine1",),
    "the head": ("Head",),
    "the left arm": ("LeftArm", "LeftForeArm", "LeftHand"),
    "the right arm": ("RightArm", "RightForeArm", "RightHand"),
}
"""Joints a source skeleton must have (by CMU name) to be retargeted; the others of
`JOINT_MAP` are used when present (their anny bones otherwise turn with their parent)."""

TRUNK = ("LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head")
"""The CMU joints of the spine, neck and head, read from `NEUTRAL_POSTURE`."""

NEUTRAL_POSTURE: dict[str, tuple[float, float, float]] = {
    "LowerBack": (5.62, 0.25, -1.03),
    "Spine": (-0.24, 0.39, 1.11),
    "Spine1": (-3.28, 0.16, 1.74),
    "Neck": (-11.64, -5.41, -10.44),
    "Neck1": (21.93, -7.30, 8.56),
    "Head": (10.16, -3.89, 3.46),
}
"""CMU joint -> its neutral local rotation ``N_j`` (rotation vector, degrees, in CMU's
axes): the mean rotation (`neutral_posture`) of each `TRUNK` joint over the training clips
of the CMU exp-map set (the poses the bundled prior learned from, at its sampling rate)."""

ANNY_UP = np.array([0.0, 0.0, 1.0])
ANNY_LEFT = np.array([1.0, 0.0, 0.0])


def check_retargetable(skeleton: Skeleton, source: str = "the skeleton") -> None:
    """Raise InvalidInputError, one line naming what is missing, unless ``skeleton`` has the
    joints `LIMBS` requires (CMU names, as in CMU's BVH files and the exp-map set)."""
    names = set(skeleton.names)
    missing = {limb: [j for j in joints if j not in names] for limb, joints in LIMBS.items()}
    missing = {limb: joints for limb, joints in missing.items() if joints}
    if not missing:
        _check_end_sites(skeleton, source)
        return
    known = {cmu for cmu, *_ in JOINT_MAP}
    if not names & known:
        sample = ", ".join(skeleton.names[:3])
        raise InvalidInputError(
            f"{source} cannot be retargeted onto the body: none of its joints ({sample}, ...) "
            "has a CMU name (Hips, LeftUpLeg, LeftArm, ...)"
        )
    parts = "; ".join(f"{limb}: {', '.join(joints)}" for limb, joints in missing.items())
    raise InvalidInputError(f"{source} cannot be retargeted onto the body: it lacks {parts}")


def _check_end_sites(skeleton: Skeleton, source: str) -> None:
    """Raise InvalidInputError if a joint whose End Site gives a segment's direction
    (`JOINT_MAP`'s ``end:`` segments, the toes) lacks it."""
    index = {name: i for i, name in enumerate(skeleton.names)}
    lacking = [
        end[4:]
        for _, _, end, _ in JOINT_MAP
        if end and end.startswith("end:") and end[4:] in index
        if skeleton.end_sites[index[end[4:]]] is None
    ]
    if lacking:
        raise InvalidInputError(
            f"{source} cannot be retargeted onto the body: no End Site after "
            f"{', '.join(lacking)} (it gives the toes' direction)"
        )


def neutral_posture(skeleton: Skeleton, rotations) -> dict[str, tuple[float, float, float]]:
    """`NEUTRAL_POSTURE` of poses (F, J, 3, 3) on a CMU-named skeleton: each `TRUNK` joint's
    mean local rotation (the rotation nearest all of them in the chordal sense), as a
    rotation vector in degrees rounded to 0.01."""
    from scipy.spatial.transform import Rotation

    rotations = np.asarray(rotations, dtype=np.float64)
    index = {name: i for i, name in enumerate(skeleton.names)}
    missing = [name for name in TRUNK if name not in index]
    if missing:
        raise InvalidInputError(f"the skeleton has no joint {missing[0]}: not CMU's trunk")
    found = {}
    for name in TRUNK:
        mean = Rotation.from_matrix(rotations[:, index[name]]).mean()
        found[name] = tuple(round(float(v), 2) for v in np.degrees(mean.as_rotvec()))
    return found


def neutral_rotations(skeleton: Skeleton) -> np.ndarray:
    """(J, 3, 3) local rotations of CMU's rest pose with the trunk in `NEUTRAL_POSTURE` (the
    identity off the trunk): the pose that retargets to anny's rest trunk."""
    from scipy.spatial.transform import Rotation

    out = np.tile(np.eye(3), (skeleton.n_joints, 1, 1))
    for j, name in enumerate(skeleton.names):
        if name in NEUTRAL_POSTURE:
            out[j] = Rotation.from_rotvec(NEUTRAL_POSTURE[name], degrees=True).as_matrix()
    return out


def _axes(skeleton: Skeleton, rest: np.ndarray) -> np.ndarray:
    """(3, 3) change of axes C from the source skeleton's to anny's (left +x, up +z), read
    from the rest pose (hips to head is up, right to left hip is left) and snapped to the
    nearest signed permutation when within 10 degrees of one (BVH axes are axis-aligned)."""
    at = {name: rest[i] for i, name in enumerate(skeleton.names)}
    up = at["Head"] - at["Hips"]
    left = at["LeftUpLeg"] - at["RightUpLeg"]
    up = up / np.linalg.norm(up)
    left = left - (left @ up) * up
    left = left / np.linalg.norm(left)
    source = np.stack([left, np.cross(left, up), up], axis=1)  # columns: left, front, up
    target = np.stack([ANNY_LEFT, np.cross(ANNY_LEFT, ANNY_UP), ANNY_UP], axis=1)
    c = target @ source.T
    snapped = np.where(np.abs(c) > np.cos(np.radians(10)), np.sign(c), 0.0)
    if np.allclose(snapped @ snapped.T, np.eye(3)) and np.linalg.det(snapped) > 0:
        return snapped
    return c


def smallest_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of smallest angle taking the direction of ``a`` (3,) to that of ``b``."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1 + 1e-9:  # opposite: half a turn about any axis orthogonal to a
        axis = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


@dataclass(eq=False)
class AnnyRig:
    """anny's skeleton for one body, in its rest pose, with the skinning weights.

    Attributes
    ----------
    labels : B bone names; parents : (B,) int64, -1 for the root (bone 0).
    heads : (B, 3) float64 rest bone heads, metres (z up, facing -y).
    orientations : (B, 3, 3) float64 rest bone frames (columns: the bone's axes in the world;
        y along the bone, as in Blender).
    weights : (V, k) float64 skinning weights, each row summing to 1; indices : (V, k) int64
        the bones they weigh (rows padded with weight 0).
    coefficients : (S,) float64 anny blend-shape coefficients of the body, or None.
    """

    labels: tuple[str, ...]
    parents: np.ndarray
    heads: np.ndarray
    orientations: np.ndarray
    weights: np.ndarray
    indices: np.ndarray
    coefficients: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.labels = tuple(self.labels)
        self.parents = check_parents(np.asarray(self.parents, dtype=np.int64))
        self.heads = np.asarray(self.heads, dtype=np.float64)
        self.orientations = np.asarray(self.orientations, dtype=np.float64)
        self.weights = np.asarray(self.weights, dtype=np.float64)
        self.indices = np.asarray(self.indices, dtype=np.int64)
        b = len(self.labels)
        if self.heads.shape != (b, 3) or self.orientations.shape != (b, 3, 3):
            raise InvalidInputError(
                f"rig of {b} bones: heads {self.heads.shape}, orientations "
                f"{self.orientations.shape}"
            )

    @property
    def n_bones(self) -> int:
        return len(self.labels)

    def rest_poses(self) -> np.ndarray:
        """(B, 4, 4) rest bone poses ``P_b = [R_b | h_b]`` (anny's ``rest_bone_poses``)."""
        out = np.tile(np.eye(4), (self.n_bones, 1, 1))
        out[:, :3, :3] = self.orientations
        out[:, :3, 3] = self.heads
        return out

    @classmethod
    def from_vertices(cls, model, vertices: np.ndarray) -> list[AnnyRig]:
        """The rigs of bodies (n, V, 3) on anny's topology (metres), one per body.

        A body's skeleton is anny's for the blend-shape coefficients that best reproduce its
        vertices (least squares over anny's 136 blend shapes, which span 135 dimensions: the
        minimum-norm solution is taken). For a body anny generated that gives its vertices
        back to round-off and its bone heads to a few millimetres (2 cm at worst, measured on
        its test bodies: the direction the blend shapes do not span moves some heads).
        """
        import torch

        vertices = np.asarray(vertices, dtype=np.float64)
        nv = int(model.template_vertices.shape[0])
        if vertices.ndim != 3 or vertices.shape[1:] != (nv, 3):
            raise InvalidInputError(
                f"bodies should be (n, {nv}, 3) on anny's topology, are {vertices.shape}"
            )
        shapes, template, inverse = _blend_shapes(model)
        coefficients = (vertices.reshape(len(vertices), -1) - template) @ shapes.T @ inverse
        with torch.no_grad():
            rest = model.get_rest_model(torch.as_tensor(coefficients, dtype=model.dtype))
        heads = rest["rest_bone_heads"].cpu().numpy()
        frames = rest["rest_bone_poses"][..., :3, :3].cpu().numpy()
        weights = model.vertex_bone_weights.detach().cpu().numpy()
        indices = model.vertex_bone_indices.detach().cpu().numpy()
        return [
            cls(
                tuple(model.bone_labels),
                np.asarray(model.bone_parents, dtype=np.int64),
                heads[i],
                frames[i],
                weights,
                indices,
                coefficients[i],
            )
            for i in range(len(vertices))
        ]


#: a body farther than this (metres, at its worst vertex) from every anny body in its rest
#: pose is not taken for one
REST_BODY_TOLERANCE = 1e-3


def place_body(model, vertices) -> tuple[np.ndarray, float]:
    """A rest body (V, 3) on anny's topology, metres, moved where anny puts its bodies (a body
    written standing on the floor, `export.floor_offset`, is moved back), and the distance
    (metres) of its worst vertex from the anny body it was taken for.

    The translation is fitted jointly with anny's blend-shape coefficients (least squares over
    both); a body anny generated comes back to round-off (under a micrometre), a posed body or
    another mesh of the same vertex count does not (`REST_BODY_TOLERANCE`).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    shapes, template, inverse = _blend_shapes(model)
    if vertices.shape != (len(template) // 3, 3):
        raise InvalidInputError(
            f"a body on anny's topology has {len(template) // 3} vertices, this one "
            f"{vertices.shape[0]}"
        )

    def unexplained(x):  # the part of x (3V, ...) the blend shapes do not span
        return x - shapes.T @ (inverse @ (shapes @ x))

    residual = vertices.reshape(-1) - template
    moves = np.tile(np.eye(3), (len(vertices), 1))  # (3V, 3): each axis' translation
    free = unexplained(moves)
    shift = np.linalg.solve(moves.T @ free, free.T @ residual)
    error = unexplained(residual - moves @ shift).reshape(-1, 3)
    return vertices - shift, float(np.linalg.norm(error, axis=1).max())


def _blend_shapes(model):
    """anny's blend shapes (S, 3V), template (3V,) and the pseudo-inverse of their Gram matrix
    (S, S), computed once per model (kept on it)."""
    cached = getattr(model, "_shapemetric_blend_shapes", None)
    if cached is None:
        shapes = model.blendshapes.detach().cpu().numpy().reshape(len(model.blendshapes), -1)
        template = model.template_vertices.detach().cpu().numpy().reshape(-1)
        value, vector = np.linalg.eigh(shapes @ shapes.T)
        keep = value > value.max() * 1e-12
        inverse = (vector[:, keep] / value[keep]) @ vector[:, keep].T
        cached = (shapes, template, inverse)
        object.__setattr__(model, "_shapemetric_blend_shapes", cached)
    return cached


class Retargeter:
    """Maps poses of a CMU-named skeleton onto an anny rig (see the module notes).

    Parameters
    ----------
    skeleton : the source skeleton (CMU joint names; offsets give its rest directions).
    rig : the anny rig whose rest pose the poses are retargeted to.
    """

    def __init__(self, skeleton: Skeleton, rig: AnnyRig):
        check_retargetable(skeleton)
        self.skeleton = skeleton
        self.rig = rig
        identity = np.tile(np.eye(3), (skeleton.n_joints, 1, 1))
        _, rest = global_transforms(skeleton.offsets, skeleton.parents, identity)
        self.axes = _axes(skeleton, rest)
        source = {name: i for i, name in enumerate(skeleton.names)}
        bone = {name: i for i, name in enumerate(rig.labels)}
        driver = np.full(rig.n_bones, -1)  # source joint driving each bone, -1: none
        correction = np.tile(np.eye(3), (rig.n_bones, 1, 1))
        has_correction = np.zeros(rig.n_bones, dtype=bool)
        primary = {}  # source joint -> its first anny bone
        for cmu, bones, cmu_end, anny_end in JOINT_MAP:
            if cmu not in source or any(b not in bone for b in bones):
                continue
            j = source[cmu]
            o = None
            end = self._end_position(cmu_end, source, rest)
            if end is not None and anny_end in bone:
                u_cmu = self.axes @ (end - rest[j])
                u_anny = rig.heads[bone[anny_end]] - rig.heads[bone[bones[0]]]
                if np.linalg.norm(u_cmu) > 1e-9 and np.linalg.norm(u_anny) > 1e-9:
                    o = smallest_rotation(u_anny, u_cmu)
            for b in bones:
                driver[bone[b]] = j
                if o is not None:
                    correction[bone[b]] = o
                    has_correction[bone[b]] = True
            primary[j] = bone[bones[0]]
        for b in range(1, rig.n_bones):  # bones without a segment of their own inherit
            if not has_correction[b]:
                correction[b] = correction[rig.parents[b]]
        self.driver = driver
        self.correction = correction
        self.primary = primary
        self._rest = rest
        self.neutral = neutral_rotations(skeleton)  # (J, 3, 3)

    def _end_position(self, spec, source, rest):
        if spec is None:
            return None
        if spec.startswith("end:"):
            j = source.get(spec[4:])
            site = None if j is None else self.skeleton.end_sites[j]
            if site is None:
                return None
            return rest[j] + site
        j = source.get(spec)
        return None if j is None else rest[j]

    def world_rotations(self, rotations) -> np.ndarray:
        """Source local rotations (F, J, 3, 3) -> (F, B, 3, 3) world rotations ``A_b`` of the
        anny bones from their rest pose (bones no joint drives: their parent's)."""
        rotations = np.asarray(rotations, dtype=np.float64)
        n = self.skeleton.n_joints
        if rotations.ndim != 4 or rotations.shape[1:] != (n, 3, 3):
            raise InvalidInputError(
                f"poses should be (F, {n}, 3, 3) rotations on the source skeleton, are "
                f"{rotations.shape}"
            )
        rotations = rotations @ np.swapaxes(self.neutral, -1, -2)  # R_j N_j^T
        g, _ = global_transforms(self.skeleton.offsets, self.skeleton.parents, rotations)
        c = self.axes
        out = np.empty((len(rotations), self.rig.n_bones, 3, 3))
        for b in range(self.rig.n_bones):
            j = self.driver[b]
            if j >= 0:
                out[:, b] = c @ g[:, j] @ c.T @ self.correction[b]
            else:
                out[:, b] = out[:, self.rig.parents[b]] if b else np.eye(3)
        return out

    def root_offsets(self, root_translation) -> np.ndarray:
        """Source root translations (F, 3), source units -> anny's axes, metres: scaled by
        the ratio of the rest hip-to-ankle lengths (left leg)."""
        root_translation = np.asarray(root_translation, dtype=np.float64)
        at = {name: self._rest[i] for i, name in enumerate(self.skeleton.names)}
        bone = {name: i for i, name in enumerate(self.rig.labels)}
        source_leg = np.linalg.norm(at["LeftFoot"] - at["LeftUpLeg"])
        anny_leg = np.linalg.norm(
            self.rig.heads[bone["foot.L"]] - self.rig.heads[bone["upperleg01.L"]]
        )
        return root_translation @ self.axes.T * (anny_leg / source_leg)

    def anny_rest_rotations(self) -> np.ndarray:
        """(1, J, 3, 3) source local rotations of anny's rest (A-) pose: retargeted, they give
        every driven bone the world rotation I, i.e. anny's rest mesh."""
        n = self.skeleton.n_joints
        g = np.tile(np.eye(3), (n, 1, 1))
        c = self.axes
        for j in range(n):
            b = self.primary.get(j)
            if b is not None:
                g[j] = c.T @ self.correction[b].T @ c
            elif j:
                g[j] = g[self.skeleton.parents[j]]
        local = g.copy()
        for j in range(1, n):
            local[j] = g[self.skeleton.parents[j]].T @ g[j]
        return (local @ self.neutral)[None]  # read back as R_j N_j^T

    def bone_poses(self, rotations, root_translation=None) -> np.ndarray:
        """(F, B, 4, 4) posed anny bone poses ``W_b = [A_b R_b | x_b]`` (metres) of source
        poses (F, J, 3, 3); ``root_translation`` (F, 3) in source units moves the body."""
        a = self.world_rotations(rotations)
        offset = None if root_translation is None else self.root_offsets(root_translation)
        return posed_bone_poses(self.rig, a, offset)


def posed_bone_poses(rig: AnnyRig, world_rotations, root_offset=None) -> np.ndarray:
    """(F, B, 4, 4) bone poses of a rig whose bones turned by ``world_rotations`` (F, B, 3, 3)
    about their heads; ``root_offset`` (F, 3) metres moves the root head."""
    a = np.asarray(world_rotations, dtype=np.float64)
    f = len(a)
    heads = np.empty((f, rig.n_bones, 3))
    heads[:, 0] = rig.heads[0] + (0.0 if root_offset is None else root_offset)
    for b in range(1, rig.n_bones):
        p = rig.parents[b]
        heads[:, b] = heads[:, p] + a[:, p] @ (rig.heads[b] - rig.heads[p])
    out = np.tile(np.eye(4), (f, rig.n_bones, 1, 1))
    out[..., :3, :3] = a @ rig.orientations
    out[..., :3, 3] = heads
    return out


def skinning_transforms(rig: AnnyRig, bone_poses) -> np.ndarray:
    """(F, B, 4, 4) ``T_b = W_b P_b^-1``: the rigid motion each bone applies to its vertices."""
    rest = np.linalg.inv(rig.rest_poses())
    return np.asarray(bone_poses, dtype=np.float64) @ rest


def skin(model, rest_vertices, transforms) -> np.ndarray:
    """anny's own linear blend skinning of rest vertices (V, 3) by transforms (F, B, 4, 4):
    (F, V, 3) float64 posed vertices, metres."""
    import torch

    transforms = torch.as_tensor(np.asarray(transforms), dtype=model.dtype)
    rest = torch.as_tensor(np.asarray(rest_vertices), dtype=model.dtype)
    with torch.no_grad():
        out = model.get_skinned_vertices(rest.expand(len(transforms), -1, -1), transforms)
    return out.cpu().numpy()
