"""How a posed body carries itself, measured on its mesh alone: where the head looks and how
the torso leans.

``head_tilt`` is the angle of the face's direction (the head's centroid to its nose tip)
above the plane square to the torso's axis (pelvis to chest), in degrees: 0 looks straight
ahead of the torso, positive looks up, negative down. anny's rest body scores about +1. The
parts are read off the rig's skinning weights (each vertex's heaviest bone), so the measure
needs anny's topology and rig, not a template.

``torso_lean`` is the angle of the torso's axis (the pelvis's centroid to the chest's) from the
floor's vertical (+z, the written meshes' up) in the body's own sagittal plane, in degrees:
positive leans back, negative forward. The sagittal plane is the one square to the body's
left-right axis (the right pelvis's centroid to the left's, levelled); sideways lean is left
out. The centroids are of the surface, not of the spine, so anny's rest body, standing
straight, scores about -7 (its chest is deeper in front than behind).
"""

from __future__ import annotations

import numpy as np

from shapemetric.errors import InvalidInputError

#: anny bones whose vertices make the head (with their descendants), the pelvis and the chest
HEAD_BONE = "head"
PELVIS_BONES = ("root", "pelvis.L", "pelvis.R", "spine05")
CHEST_BONES = ("spine01", "spine02")
#: the two halves of the pelvis, which give the body's left-right axis
LEFT_PELVIS, RIGHT_PELVIS = "pelvis.L", "pelvis.R"
#: anny's front, in its own axes (it faces -y), and the floor's vertical
FRONT = np.array([0.0, -1.0, 0.0])
UP = np.array([0.0, 0.0, 1.0])


def _descendants(rig, bone: int) -> set[int]:
    found = {bone}
    for b in range(rig.n_bones):
        chain = b
        while chain >= 0 and chain not in found:
            chain = rig.parents[chain]
        if chain >= 0:
            found.add(b)
    return found


def body_parts(rig, rest_vertices) -> dict[str, np.ndarray]:
    """Vertex ids of the head, pelvis (and its left and right halves) and chest, and the nose
    tip (the head vertex furthest to the front in the rest pose), from the rig's skinning
    weights."""
    heaviest = rig.indices[np.arange(len(rig.indices)), np.argmax(rig.weights, axis=1)]
    bone = {name: i for i, name in enumerate(rig.labels)}
    missing = [n for n in (HEAD_BONE, *PELVIS_BONES, *CHEST_BONES) if n not in bone]
    if missing:
        raise InvalidInputError(f"the rig has no bone {missing[0]!r}: not anny's skeleton")
    head = np.flatnonzero(np.isin(heaviest, sorted(_descendants(rig, bone[HEAD_BONE]))))
    rest = np.asarray(rest_vertices, dtype=np.float64)
    nose = head[np.argmax(rest[head] @ FRONT)]
    return {
        "head": head,
        "pelvis": np.flatnonzero(np.isin(heaviest, [bone[n] for n in PELVIS_BONES])),
        "chest": np.flatnonzero(np.isin(heaviest, [bone[n] for n in CHEST_BONES])),
        "left_pelvis": np.flatnonzero(heaviest == bone[LEFT_PELVIS]),
        "right_pelvis": np.flatnonzero(heaviest == bone[RIGHT_PELVIS]),
        "nose": np.array([nose]),
    }


def head_tilt(vertices, parts: dict[str, np.ndarray]) -> np.ndarray:
    """Head tilt in degrees (module notes) of bodies (V, 3) or (n, V, 3), one value each."""
    vertices = np.asarray(vertices, dtype=np.float64)
    single = vertices.ndim == 2
    vertices = vertices[None] if single else vertices
    up = vertices[:, parts["chest"]].mean(1) - vertices[:, parts["pelvis"]].mean(1)
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    face = vertices[:, parts["nose"][0]] - vertices[:, parts["head"]].mean(1)
    face /= np.linalg.norm(face, axis=1, keepdims=True)
    tilt = np.degrees(np.arcsin(np.clip((face * up).sum(1), -1.0, 1.0)))
    return tilt[0] if single else tilt


def torso_lean(vertices, parts: dict[str, np.ndarray]) -> np.ndarray:
    """Torso lean in degrees (module notes; positive: back) of bodies (V, 3) or (n, V, 3)
    standing on a floor square to +z, one value each."""
    vertices = np.asarray(vertices, dtype=np.float64)
    single = vertices.ndim == 2
    vertices = vertices[None] if single else vertices
    axis = vertices[:, parts["chest"]].mean(1) - vertices[:, parts["pelvis"]].mean(1)
    left = vertices[:, parts["left_pelvis"]].mean(1) - vertices[:, parts["right_pelvis"]].mean(1)
    left -= (left @ UP)[:, None] * UP
    left /= np.linalg.norm(left, axis=1, keepdims=True)
    front = np.cross(left, UP)  # anny at rest: left +x, front -y
    lean = np.degrees(np.arctan2(-(axis * front).sum(1), axis @ UP))
    return lean[0] if single else lean
