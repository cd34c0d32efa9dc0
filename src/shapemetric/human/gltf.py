"""Rigged, skinned bodies as glTF 2.0 binaries (``.glb``), posed or animated.

One file holds one body: its rest mesh (the bind pose), anny's skeleton as a node hierarchy
(one node per bone, named after it), a skin (the bones as joints, their inverse bind
matrices, the vertices' bone weights) and either one pose (the nodes' transforms) or an
animation (a rotation track per bone and a translation track for the root, linear
interpolation, one key a frame). Blender's glTF importer reads it as an armature with a
skinned mesh; its action plays the animation.

glTF is y up and its assets face +z: anny's z-up, -y-facing coordinates are turned by
``GLTF_FROM_ANNY`` (x, y, z) -> (x, z, -y), metres kept. Skinning follows the glTF
specification, ``v' = sum_k w_k J_k IBM_k v`` (``J_k`` the joint node's world matrix), which
is anny's linear blend skinning with ``J_k = W_k`` (posed bone pose) and
``IBM_k = P_k^-1`` (rest bone pose). anny weighs a vertex by up to 9 bones; they are written
in sets of 4 (``JOINTS_0..2``, ``WEIGHTS_0..2``), unpruned, so that the file skins exactly as
anny does. Written with ``pygltflib`` (``pip install 'shapemetric[human]'``).
"""

from __future__ import annotations

import os

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.files import atomic_path
from shapemetric.human.retarget import AnnyRig

GLTF_FROM_ANNY = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])
"""(4, 4) from anny's axes (z up, facing -y) to glTF's (y up, facing +z)."""

MESH_NODE = "body"
"""Name of the skinned mesh's node; the bone nodes are named after anny's bones."""


def _pygltflib():
    try:
        import pygltflib
    except ImportError:
        raise ImportError(
            "writing .glb files needs pygltflib: pip install 'shapemetric[human]'"
        ) from None
    return pygltflib


def local_transforms(rig: AnnyRig, bone_poses) -> np.ndarray:
    """(F, B, 4, 4) each bone node's transform relative to its parent (root: to the scene,
    in glTF axes) for posed bone poses (F, B, 4, 4) in anny's axes."""
    world = GLTF_FROM_ANNY @ np.asarray(bone_poses, dtype=np.float64)
    parents = rig.parents
    out = world.copy()
    out[:, 1:] = np.linalg.inv(world[:, parents[1:]]) @ world[:, 1:]
    return out


def _quaternions(matrices) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w), w >= 0, of the rotation parts of (..., 4, 4)."""
    from scipy.spatial.transform import Rotation

    flat = np.asarray(matrices)[..., :3, :3].reshape(-1, 3, 3)
    q = Rotation.from_matrix(flat).as_quat()
    q *= np.where(q[:, 3:] < 0, -1.0, 1.0)
    return q.reshape(np.shape(matrices)[:-2] + (4,))


def _continuous(q: np.ndarray) -> np.ndarray:
    """(F, B, 4) quaternion tracks with each key's sign chosen next to the one before (so that
    linear interpolation takes the short way)."""
    q = q.copy()
    for f in range(1, len(q)):
        flip = np.sum(q[f] * q[f - 1], axis=-1) < 0
        q[f, flip] *= -1
    return q


def write_glb(
    path: str | os.PathLike,
    rig: AnnyRig,
    rest_vertices: np.ndarray,
    faces: np.ndarray,
    bone_poses: np.ndarray,
    fps: float | None = None,
    name: str = "shapemetric human",
) -> None:
    """Write one skinned body as a ``.glb``, atomically.

    Parameters
    ----------
    rig : the body's anny rig (rest bone poses, weights).
    rest_vertices : (V, 3) float, the body in its rest pose, metres, anny's axes.
    faces : (F, 3) int triangles.
    bone_poses : (B, 4, 4) one pose, or (T, B, 4, 4) T frames of an animation, posed bone
        poses ``W_b`` (`retarget.posed_bone_poses`), metres, anny's axes.
    fps : frames a second of an animation (needed when T > 1); None for one pose.
    """
    gl = _pygltflib()
    rest_vertices = np.asarray(rest_vertices, dtype=np.float64)
    faces = np.asarray(faces)
    bone_poses = np.asarray(bone_poses, dtype=np.float64)
    if bone_poses.ndim == 3:
        bone_poses = bone_poses[None]
    b = rig.n_bones
    if bone_poses.ndim != 4 or bone_poses.shape[1:] != (b, 4, 4):
        raise InvalidInputError(f"bone poses should be (T, {b}, 4, 4), are {bone_poses.shape}")
    if rest_vertices.shape != (len(rig.weights), 3):
        raise InvalidInputError(
            f"vertices should be ({len(rig.weights)}, 3) for this rig, are {rest_vertices.shape}"
        )
    frames = len(bone_poses)
    if frames > 1 and not (fps and fps > 0):
        raise InvalidInputError("an animation needs a positive frame rate")

    blob = bytearray()
    views: list = []
    accessors: list = []

    def add(array: np.ndarray, kind: str, component: int, target=None, bounds=False) -> int:
        data = np.ascontiguousarray(array)
        while len(blob) % 4:
            blob.append(0)
        views.append(
            gl.BufferView(buffer=0, byteOffset=len(blob), byteLength=data.nbytes, target=target)
        )
        blob.extend(data.tobytes())
        extra = {}
        if bounds:
            flat = data.reshape(len(data), -1)
            extra = {"min": flat.min(0).tolist(), "max": flat.max(0).tolist()}
        accessors.append(
            gl.Accessor(
                bufferView=len(views) - 1,
                componentType=component,
                count=len(data),
                type=kind,
                **extra,
            )
        )
        return len(accessors) - 1

    positions = rest_vertices @ GLTF_FROM_ANNY[:3, :3].T
    attributes = gl.Attributes(
        POSITION=add(positions.astype(np.float32), gl.VEC3, gl.FLOAT, gl.ARRAY_BUFFER, True)
    )
    sets = -(-rig.weights.shape[1] // 4)
    weights = np.zeros((len(rig.weights), 4 * sets), dtype=np.float32)
    joints = np.zeros((len(rig.weights), 4 * sets), dtype=np.uint16 if b > 255 else np.uint8)
    weights[:, : rig.weights.shape[1]] = rig.weights
    joints[:, : rig.weights.shape[1]] = np.where(rig.weights > 0, rig.indices, 0)
    joint_type = gl.UNSIGNED_SHORT if b > 255 else gl.UNSIGNED_BYTE
    for k in range(sets):
        setattr(
            attributes,
            f"JOINTS_{k}",
            add(joints[:, 4 * k : 4 * k + 4], gl.VEC4, joint_type, gl.ARRAY_BUFFER),
        )
        setattr(
            attributes,
            f"WEIGHTS_{k}",
            add(weights[:, 4 * k : 4 * k + 4], gl.VEC4, gl.FLOAT, gl.ARRAY_BUFFER),
        )
    indices = add(
        faces.astype(np.uint32).reshape(-1), gl.SCALAR, gl.UNSIGNED_INT, gl.ELEMENT_ARRAY_BUFFER
    )
    rest_world = GLTF_FROM_ANNY @ rig.rest_poses()
    inverse_bind = np.linalg.inv(rest_world).transpose(0, 2, 1)  # glTF: column-major
    ibm = add(inverse_bind.astype(np.float32).reshape(b, 16), gl.MAT4, gl.FLOAT)

    local = local_transforms(rig, bone_poses)
    rotations = _continuous(_quaternions(local))
    translations = local[..., :3, 3]
    children = [[] for _ in range(b)]
    for k in range(1, b):
        children[int(rig.parents[k])].append(k)
    nodes = [
        gl.Node(
            name=label,
            rotation=rotations[0, k].tolist(),
            translation=translations[0, k].tolist(),
            children=children[k] or None,
        )
        for k, label in enumerate(rig.labels)
    ]
    nodes.append(gl.Node(name=MESH_NODE, mesh=0, skin=0))
    animations = []
    if frames > 1:
        times = add((np.arange(frames) / fps).astype(np.float32), gl.SCALAR, gl.FLOAT, None, True)
        samplers, channels = [], []
        tracks = [(k, "rotation", rotations[:, k]) for k in range(b)]
        tracks.append((0, "translation", translations[:, 0]))
        for node, path_name, values in tracks:
            kind = gl.VEC4 if path_name == "rotation" else gl.VEC3
            out = add(values.astype(np.float32), kind, gl.FLOAT)
            samplers.append(gl.AnimationSampler(input=times, output=out, interpolation="LINEAR"))
            channels.append(
                gl.AnimationChannel(
                    sampler=len(samplers) - 1,
                    target=gl.AnimationChannelTarget(node=node, path=path_name),
                )
            )
        animations.append(gl.Animation(name="motion", samplers=samplers, channels=channels))

    document = gl.GLTF2(
        asset=gl.Asset(generator="shapemetric", version="2.0"),
        scene=0,
        scenes=[gl.Scene(name=name, nodes=[0, b])],
        nodes=nodes,
        meshes=[
            gl.Mesh(
                name=MESH_NODE,
                primitives=[gl.Primitive(attributes=attributes, indices=indices, mode=4)],
            )
        ],
        skins=[gl.Skin(name="anny", joints=list(range(b)), skeleton=0, inverseBindMatrices=ibm)],
        animations=animations,
        accessors=accessors,
        bufferViews=views,
        buffers=[gl.Buffer(byteLength=len(blob))],
    )
    document.set_binary_blob(bytes(blob))
    with atomic_path(path) as temporary:
        document.save_binary(str(temporary))
