"""Retargeting CMU poses onto anny, anny's skinning of them, and the rigged .glb files."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shapemetric.errors import InvalidInputError
from shapemetric.human import retarget as R
from shapemetric.human.bvh import Skeleton
from tests.human.conftest import identity_poses, neutral_poses

pygltflib = pytest.importorskip("pygltflib")


def test_smallest_rotation_takes_one_direction_to_another():
    rng = np.random.default_rng(0)
    for a, b in rng.normal(size=(20, 2, 3)):
        r = R.smallest_rotation(a, b)
        assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1)
        assert np.allclose(r @ (a / np.linalg.norm(a)), b / np.linalg.norm(b))
        # smallest: the axis is orthogonal to both directions
        axis = Rotation.from_matrix(r).as_rotvec()
        assert abs(axis @ a) < 1e-9 and abs(axis @ b) < 1e-9
    r = R.smallest_rotation(np.array([0, 0, 1.0]), np.array([0, 0, -1.0]))
    assert np.allclose(r @ [0, 0, 1.0], [0, 0, -1.0])


def _without(skeleton, names):
    """The skeleton with ``names`` renamed to unknown joints (same tree)."""
    renamed = [f"X{n}" if n in names else n for n in skeleton.names]
    return Skeleton(
        renamed, skeleton.parents, skeleton.offsets, skeleton.channels, skeleton.end_sites
    )


def test_a_skeleton_missing_a_limb_is_named_in_one_line(cmu):
    R.check_retargetable(cmu)
    with pytest.raises(InvalidInputError) as info:
        R.check_retargetable(_without(cmu, {"LeftForeArm", "RightFoot"}), "clip.bvh")
    message = str(info.value)
    assert "\n" not in message and message.startswith("clip.bvh cannot be retargeted")
    assert "the left arm: LeftForeArm" in message and "the right leg: RightFoot" in message
    assert "LeftLeg" not in message
    with pytest.raises(InvalidInputError, match="none of its joints"):
        R.check_retargetable(_without(cmu, set(cmu.names)))


def test_cmu_axes_are_found_from_the_rest_pose(cmu, anny_bodies):
    rig = anny_bodies[1][0]
    # CMU: y up, facing +z, left +x; anny: z up, facing -y, left +x
    assert np.array_equal(R.Retargeter(cmu, rig).axes, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])


def test_anny_rest_pose_maps_to_the_rest_mesh(anny, anny_bodies, cmu):
    bodies, rigs = anny_bodies
    retarget = R.Retargeter(cmu, rigs[0])
    rest = retarget.anny_rest_rotations()
    assert not np.allclose(rest, np.eye(3))  # CMU's rest pose is not anny's A-pose
    assert np.allclose(retarget.world_rotations(rest), np.eye(3), atol=1e-12)
    poses = retarget.bone_poses(rest)
    assert np.allclose(poses[0], rigs[0].rest_poses(), atol=1e-12)
    posed = R.skin(anny, bodies.vertices[0], R.skinning_transforms(rigs[0], poses))[0]
    assert np.abs(posed - bodies.vertices[0]).max() < 1e-6


def test_cmu_rest_limbs_on_the_neutral_trunk_point_along_cmu_rest_directions(anny_bodies, cmu):
    rig = anny_bodies[1][0]
    retarget = R.Retargeter(cmu, rig)
    heads = retarget.bone_poses(neutral_poses(cmu))[0, :, :3, 3]
    bone = {n: i for i, n in enumerate(rig.labels)}
    cmu_rest = cmu.offsets  # a child's offset is its segment's direction at rest
    for joint, start, end in [
        ("LeftForeArm", "upperarm01.L", "lowerarm01.L"),  # arm out: CMU's T-like pose
        ("RightHand", "lowerarm01.R", "wrist.R"),
        ("LeftLeg", "upperleg01.L", "lowerleg01.L"),
    ]:
        target = retarget.axes @ cmu_rest[cmu.names.index(joint)]
        got = heads[bone[end]] - heads[bone[start]]
        cosine = got @ target / np.linalg.norm(got) / np.linalg.norm(target)
        assert cosine > 0.9999, (joint, cosine)
    # anny's rest arm hangs about 45 degrees down; retargeted CMU rest, it is horizontal
    arm = heads[bone["wrist.L"]] - heads[bone["upperarm01.L"]]
    assert abs(arm[2]) < 0.02 * np.linalg.norm(arm)
    rest_arm = rig.heads[bone["wrist.L"]] - rig.heads[bone["upperarm01.L"]]
    assert rest_arm[2] < -0.5 * np.linalg.norm(rest_arm)


def test_a_rotated_elbow_moves_only_the_left_forearm(anny, anny_bodies, cmu):
    bodies, rigs = anny_bodies
    rig = rigs[0]
    retarget = R.Retargeter(cmu, rig)
    rest = retarget.anny_rest_rotations()
    bent = rest.copy()
    elbow = cmu.names.index("LeftForeArm")
    bent[0, elbow] = bent[0, elbow] @ Rotation.from_euler("z", 60, degrees=True).as_matrix()
    vertices = bodies.vertices[0]
    moved = R.skin(anny, vertices, R.skinning_transforms(rig, retarget.bone_poses(bent)))[0]
    distance = np.linalg.norm(moved - vertices, axis=1)
    bone = {n: i for i, n in enumerate(rig.labels)}
    forearm = [bone[n] for n in rig.labels if n.endswith(".L") and _below(rig, bone, n)]
    weight_on_forearm = np.zeros(len(vertices))
    for k in range(rig.weights.shape[1]):
        weight_on_forearm += np.where(np.isin(rig.indices[:, k], forearm), rig.weights[:, k], 0)
    assert distance.max() > 0.1  # the hand swings by tens of centimetres
    assert np.all(distance[weight_on_forearm == 0] < 1e-9)  # nothing else moves at all
    assert np.all(distance[weight_on_forearm > 0.5] > 1e-3)
    assert np.all(vertices[distance > 1e-9, 0] > 0.1)  # the body's left (+x) side only


def _below(rig, bone, name):
    """Whether bone ``name`` is lowerarm01.L or one of its descendants."""
    b = bone[name]
    while b >= 0:
        if rig.labels[b] == "lowerarm01.L":
            return True
        b = rig.parents[b]
    return False


def test_rigs_recover_anny_skeletons(anny_bodies):
    bodies, rigs = anny_bodies
    for body, rig in zip(bodies.bone_heads, rigs, strict=True):
        assert rig.labels == bodies.bone_labels
        error = np.linalg.norm(rig.heads - body, axis=1)  # metres
        assert np.median(error) < 0.003 and error.max() < 0.03  # see AnnyRig.from_vertices
        assert np.allclose(rig.weights.sum(1), 1)


# ------------------------------------------------------------------------------- glTF


def _accessor(document, index):
    accessor = document.accessors[index]
    view = document.bufferViews[accessor.bufferView]
    dtype = {5126: np.float32, 5121: np.uint8, 5123: np.uint16, 5125: np.uint32}
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[accessor.type]
    return np.frombuffer(
        document.binary_blob(),
        dtype[accessor.componentType],
        accessor.count * width,
        view.byteOffset + (accessor.byteOffset or 0),
    ).reshape(accessor.count, width)


def _gltf_skinning(document, node_rotations=None):
    """Vertices of the skinned mesh as the glTF specification skins them (numpy only)."""
    primitive = document.meshes[0].primitives[0]
    positions = _accessor(document, primitive.attributes.POSITION).astype(np.float64)
    sets = [k for k in range(8) if getattr(primitive.attributes, f"JOINTS_{k}", None) is not None]
    joints = np.concatenate(
        [_accessor(document, getattr(primitive.attributes, f"JOINTS_{k}")) for k in sets], 1
    )
    weights = np.concatenate(
        [_accessor(document, getattr(primitive.attributes, f"WEIGHTS_{k}")) for k in sets], 1
    ).astype(np.float64)
    skin = document.skins[0]
    inverse_bind = _accessor(document, skin.inverseBindMatrices).reshape(-1, 4, 4)
    inverse_bind = inverse_bind.transpose(0, 2, 1).astype(np.float64)
    world = {}

    def walk(node, parent):
        n = document.nodes[node]
        local = np.eye(4)
        quaternion = n.rotation if node_rotations is None else node_rotations[node]
        local[:3, :3] = Rotation.from_quat(quaternion).as_matrix()
        local[:3, 3] = n.translation
        world[node] = parent @ local
        for child in n.children or []:
            walk(child, world[node])

    walk(document.scenes[0].nodes[0], np.eye(4))
    transforms = np.array([world[j] for j in skin.joints]) @ inverse_bind
    points = np.c_[positions, np.ones(len(positions))]
    skinned = np.einsum("vk,vkij,vj->vi", weights, transforms[joints], points)[:, :3]
    return skinned, weights, inverse_bind


def test_glb_skin_reproduces_anny_posing(anny, anny_bodies, cmu, tmp_path):
    import torch
    import trimesh
    from anny.models.rigged_model import RiggedModelWithLinearBlendShapes

    from shapemetric.human.gltf import GLTF_FROM_ANNY, write_glb

    bodies, rigs = anny_bodies
    rig = rigs[1]
    rng = np.random.default_rng(1)
    pose = identity_poses(cmu)
    for joint in ("LeftArm", "RightLeg", "Spine", "Neck1", "LeftHand"):  # a known pose
        pose[0, cmu.names.index(joint)] = Rotation.from_rotvec(rng.normal(0, 0.5, 3)).as_matrix()
    bone_poses = R.Retargeter(cmu, rig).bone_poses(pose)
    write_glb(tmp_path / "body.glb", rig, bodies.vertices[1], bodies.faces, bone_poses[0])

    document = pygltflib.GLTF2().load(str(tmp_path / "body.glb"))
    skin = document.skins[0]
    assert [document.nodes[j].name for j in skin.joints] == list(rig.labels)
    skinned, weights, inverse_bind = _gltf_skinning(document)
    assert np.allclose(weights.sum(1), 1, atol=1e-6)
    expected_bind = np.linalg.inv(GLTF_FROM_ANNY @ rig.rest_poses())
    assert np.allclose(inverse_bind, expected_bind, atol=1e-5)
    # anny's own forward pass, given the same bone poses, skins the body the same way
    with torch.no_grad():
        out = RiggedModelWithLinearBlendShapes.forward(
            anny,
            torch.as_tensor(bone_poses),
            torch.as_tensor(rig.coefficients[None]),
            pose_parameterization="world",
        )
    anny_posed = out["vertices"][0].numpy() @ GLTF_FROM_ANNY[:3, :3].T
    assert np.abs(skinned - anny_posed).max() < 1e-4  # float32 file, metres
    moved = np.linalg.norm(anny_posed - bodies.vertices[1] @ GLTF_FROM_ANNY[:3, :3].T, axis=1)
    assert moved.max() > 0.1  # the pose is not the rest pose
    scene = trimesh.load(tmp_path / "body.glb")
    mesh = next(iter(scene.geometry.values()))
    assert len(mesh.vertices) == bodies.vertices.shape[1] and len(mesh.faces) == len(bodies.faces)


def test_glb_animation_plays_every_frame(anny_bodies, cmu, tmp_path):
    from shapemetric.human.gltf import write_glb

    bodies, rigs = anny_bodies
    rig = rigs[0]
    frames = identity_poses(cmu, 5)
    knee = cmu.names.index("LeftLeg")
    for f in range(5):
        frames[f, knee] = Rotation.from_euler("x", 20 * f, degrees=True).as_matrix()
    poses = R.Retargeter(cmu, rig).bone_poses(frames)
    write_glb(tmp_path / "motion.glb", rig, bodies.vertices[0], bodies.faces, poses, fps=30)
    document = pygltflib.GLTF2().load(str(tmp_path / "motion.glb"))
    (animation,) = document.animations
    times = _accessor(document, animation.samplers[0].input)[:, 0]
    assert np.allclose(times, np.arange(5) / 30)
    tracks = {}
    for channel in animation.channels:
        values = _accessor(document, animation.samplers[channel.sampler].output)
        tracks[(channel.target.node, channel.target.path)] = values
    assert len(tracks) == rig.n_bones + 1 and (0, "translation") in tracks
    reference, _, _ = _gltf_skinning(document)
    last = {node: values[-1] for (node, path), values in tracks.items() if path == "rotation"}
    skinned_last, _, _ = _gltf_skinning(document, last)
    assert np.abs(skinned_last - reference).max() > 0.05  # the knee has bent by 80 degrees


def test_the_neutral_trunk_keeps_anny_spine_neck_and_head_at_rest(anny_bodies, cmu):
    """CMU's usual trunk posture is anny's rest posture: it leaves anny's spine, neck and
    head exactly at rest, and CMU's straight rest trunk leans the head back."""
    rig = anny_bodies[1][0]
    retarget = R.Retargeter(cmu, rig)
    world = retarget.world_rotations(neutral_poses(cmu))[0]
    bone = {n: i for i, n in enumerate(rig.labels)}
    for name in ("root", "spine05", "spine03", "spine01", "neck01", "neck03", "head"):
        assert np.allclose(world[bone[name]], np.eye(3), atol=1e-12), name
    straight = retarget.world_rotations(identity_poses(cmu))[0]
    assert not np.allclose(straight[bone["head"]], np.eye(3), atol=1e-3)


def test_the_neutral_trunk_looks_where_anny_rest_looks(anny, anny_bodies, cmu):
    from shapemetric.human.posture import body_parts, head_tilt

    bodies, rigs = anny_bodies
    retarget = R.Retargeter(cmu, rigs[0])
    posed = R.skin(
        anny,
        bodies.vertices[0],
        R.skinning_transforms(rigs[0], retarget.bone_poses(neutral_poses(cmu))),
    )[0]
    parts = body_parts(rigs[0], bodies.vertices[0])
    # the trunk is at rest; only the chest's blend with the raised arms moves its axis a little
    assert abs(head_tilt(posed, parts) - head_tilt(bodies.vertices[0], parts)) < 3.0
    # tilting the head back by 30 degrees about the body's left axis reads as 30 degrees up
    back = neutral_poses(cmu)
    head = cmu.names.index("Head")
    back[0, head] = Rotation.from_euler("x", -30, degrees=True).as_matrix() @ back[0, head]
    turned = R.skin(
        anny, bodies.vertices[0], R.skinning_transforms(rigs[0], retarget.bone_poses(back))
    )[0]
    assert head_tilt(turned, parts) - head_tilt(posed, parts) == pytest.approx(30, abs=6)


def test_a_posed_glb_stands_on_the_floor_as_its_mesh_does(anny, anny_bodies, cmu, tmp_path):
    from shapemetric.human.export import floor_offset
    from shapemetric.human.gltf import write_glb

    bodies, rigs = anny_bodies
    rig = rigs[0]
    pose = identity_poses(cmu)
    pose[0, cmu.names.index("LeftUpLeg")] = Rotation.from_euler("x", -40, degrees=True).as_matrix()
    bone_poses = R.Retargeter(cmu, rig).bone_poses(pose)
    document_path = tmp_path / "body.glb"
    posed = R.skin(anny, bodies.vertices[0], R.skinning_transforms(rig, bone_poses))[0]
    offset = floor_offset(posed)
    bone_poses[..., :3, 3] += offset
    write_glb(document_path, rig, bodies.vertices[0], bodies.faces, bone_poses[0])
    skinned, _, _ = _gltf_skinning(pygltflib.GLTF2().load(str(document_path)))
    assert skinned[:, 1].min() == pytest.approx(0.0, abs=1e-4)  # glTF: y up


def test_neutral_posture_is_the_mean_of_its_poses(cmu):
    """`neutral_posture` is the mean rotation: the rotations of a known mean, turned either
    way about it, average back to it; a skeleton without CMU's trunk is refused."""
    mean = Rotation.from_rotvec([0.2, -0.1, 0.05])
    turns = Rotation.from_rotvec([[0.1, 0, 0], [-0.1, 0, 0], [0, 0.2, 0], [0, -0.2, 0]])
    poses = np.tile(np.eye(3), (4, cmu.n_joints, 1, 1))
    for name in R.TRUNK:
        poses[:, cmu.names.index(name)] = (mean * turns).as_matrix()
    found = R.neutral_posture(cmu, poses)
    for name in R.TRUNK:
        assert np.allclose(found[name], np.degrees(mean.as_rotvec()), atol=0.01)
    with pytest.raises(InvalidInputError, match="no joint Neck1"):
        R.neutral_posture(_without(cmu, {"Neck1"}), poses)


EXPMAP = Path(__file__).resolve().parents[3] / "shared/data/human/cmu_expmap/cmu_expmap_38clips.npz"


@pytest.mark.skipif(not EXPMAP.exists(), reason=f"the CMU exp-map set is not at {EXPMAP}")
def test_the_shipped_neutral_posture_is_the_training_clips_mean():
    from shapemetric.human.poses import load_poses, split_poses

    train = split_poses(load_poses(EXPMAP), "train")
    assert R.neutral_posture(train.skeleton, train.rotations) == R.NEUTRAL_POSTURE
