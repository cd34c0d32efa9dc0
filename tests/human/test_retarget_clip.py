"""Motion-capture clips on anny bodies (`export.retarget_clip`): resampling, frames and
duration, the floor, root motion, and the .bvh on the body's own skeleton."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from shapemetric.errors import InvalidInputError
from shapemetric.human.bvh import Skeleton, motion_from_rotations, parse_bvh, resample
from shapemetric.human.poses import cmu_expmap_skeleton
from shapemetric.human.retarget import check_retargetable
from tests.human.conftest import identity_poses

FPS = 120.0


def walking_clip(frames: int = 61, fps: float = FPS, speed=(8.0, 0.0, 20.0)):
    """A CMU clip: legs and arms swinging, knees bending, the body turning as its root moves
    at ``speed`` (file units a second) from a standing height."""
    skeleton = cmu_expmap_skeleton()
    rotations = identity_poses(skeleton, frames)
    t = np.arange(frames) / fps
    swing = 30 * np.sin(2 * np.pi * t)
    for name, axis, angle in [
        ("LeftUpLeg", "x", swing),
        ("RightUpLeg", "x", -swing),
        ("LeftLeg", "x", 20 + 20 * np.cos(2 * np.pi * t)),
        ("LeftArm", "z", -60 + swing),
        ("RightArm", "y", swing),
        ("Hips", "y", 40 * t),
    ]:
        j = skeleton.names.index(name)
        angles = np.broadcast_to(angle, (frames,))[:, None]
        rotations[:, j] = Rotation.from_euler(axis, angles, degrees=True).as_matrix()
    root = np.outer(t, speed) + [0.0, 17.0, 0.0]
    return motion_from_rotations(skeleton, rotations, root, 1 / fps)


# -- resampling (numpy only) ------------------------------------------------------------


def test_resampling_at_the_clips_own_rate_is_the_identity():
    clip = walking_clip()
    for fps in (None, clip.fps):
        rotations, root = resample(clip, fps)
        assert np.array_equal(rotations, clip.local_rotations())
        assert np.array_equal(root, clip.root_translation())


def test_resampling_slerps_rotations_and_interpolates_the_root_linearly():
    clip = walking_clip(frames=13)
    source, source_root = clip.local_rotations(), clip.root_translation()
    rotations, root = resample(clip, 2.5 * FPS)  # 2.5 frames to a source frame
    assert len(rotations) == 31  # 12 source intervals * 2.5, plus the first frame
    times = np.arange(13) / FPS
    at = np.arange(31) / (2.5 * FPS)
    for j in range(clip.skeleton.n_joints):  # scipy's Slerp, joint by joint, as a reference
        reference = Slerp(times, Rotation.from_matrix(source[:, j]))(at).as_matrix()
        assert np.abs(rotations[:, j] - reference).max() < 1e-10
    for axis in range(3):
        assert np.allclose(root[:, axis], np.interp(at, times, source_root[:, axis]))


def test_downsampling_by_a_whole_factor_keeps_every_kth_frame():
    clip = walking_clip()
    rotations, root = resample(clip, FPS / 4)
    assert len(rotations) == 16
    assert np.abs(rotations - clip.local_rotations()[::4]).max() < 1e-12
    assert np.allclose(root, clip.root_translation()[::4])


def test_slerp_takes_the_short_way_round():
    skeleton = cmu_expmap_skeleton()
    rotations = identity_poses(skeleton, 2)
    rotations[:, 1] = Rotation.from_euler("z", [[170], [-170]], degrees=True).as_matrix()
    clip = motion_from_rotations(skeleton, rotations, None, 1 / FPS)
    middle = resample(clip, 2 * FPS)[0][1, 1]
    assert Rotation.from_matrix(middle).magnitude() == pytest.approx(np.pi)  # 180, not 0


@pytest.mark.parametrize("fps", [50.0, 45.0, 7.0])
def test_resampling_keeps_the_duration_to_within_a_frame(fps):
    clip = walking_clip()  # 0.5 s
    frames = len(resample(clip, fps)[0])
    seconds = (frames - 1) / fps
    assert seconds <= 0.5 + 1e-9 and 0.5 - seconds < 1 / fps


# -- the checks that come before anny ------------------------------------------------------


def test_toes_without_end_sites_are_refused_in_one_line():
    cmu = cmu_expmap_skeleton()
    sites = [
        None if n == "LeftToeBase" else s for n, s in zip(cmu.names, cmu.end_sites, strict=True)
    ]
    skeleton = Skeleton(cmu.names, cmu.parents, cmu.offsets, cmu.channels, sites)
    with pytest.raises(InvalidInputError, match="no End Site after LeftToeBase") as info:
        check_retargetable(skeleton, "clip.bvh")
    assert "\n" not in str(info.value)


def test_a_clip_declaring_too_many_frames_is_refused_before_its_frames_are_read():
    text = "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\nMOTION\n"
    text += "Frames: 1000000\nFrame Time: 0.01\n0\n"
    with pytest.raises(InvalidInputError, match="1000000 frames, more than the 1000 read"):
        parse_bvh(text, "big.bvh", max_frames=1000)
    with pytest.raises(InvalidInputError, match="truncated"):
        parse_bvh(text, "big.bvh")


def test_too_many_frames_written_are_refused():
    from shapemetric.human.export import MAX_FRAMES, check_clip

    clip = walking_clip()
    check_clip(clip, 100 * FPS)
    with pytest.raises(InvalidInputError, match=f"more than the {MAX_FRAMES} written"):
        check_clip(clip, MAX_FRAMES * 3.0)


# -- on a body (anny) ---------------------------------------------------------------------

pygltflib = pytest.importorskip("pygltflib")


def _glb(path):
    """Animation of a written .glb: key times (T,), each node's local (T, N, 4, 4) and world
    (T, N, 4, 4) transforms, the skin's pieces, and the node names."""
    from tests.human.test_retarget import _accessor

    document = pygltflib.GLTF2().load(str(path))
    (animation,) = document.animations
    times = _accessor(document, animation.samplers[0].input)[:, 0].astype(np.float64)
    bones = document.skins[0].joints
    n, t = len(bones), len(times)
    rotation = np.array([document.nodes[k].rotation for k in bones], dtype=np.float64)
    translation = np.array([document.nodes[k].translation for k in bones], dtype=np.float64)
    rotation, translation = np.tile(rotation, (t, 1, 1)), np.tile(translation, (t, 1, 1))
    for channel in animation.channels:
        values = _accessor(document, animation.samplers[channel.sampler].output)
        track = rotation if channel.target.path == "rotation" else translation
        track[:, channel.target.node] = values
    local = np.tile(np.eye(4), (t, n, 1, 1))
    local[..., :3, :3] = Rotation.from_quat(rotation.reshape(-1, 4)).as_matrix().reshape(t, n, 3, 3)
    local[..., :3, 3] = translation
    world = local.copy()
    for k in range(n):
        for child in document.nodes[k].children or []:
            world[:, child] = world[:, k] @ local[:, child]  # depth-first: parents first
    primitive = document.meshes[0].primitives[0]
    sets = [k for k in range(8) if getattr(primitive.attributes, f"JOINTS_{k}", None) is not None]
    joints = np.concatenate(
        [_accessor(document, getattr(primitive.attributes, f"JOINTS_{k}")) for k in sets], 1
    ).astype(np.int64)
    weights = np.concatenate(
        [_accessor(document, getattr(primitive.attributes, f"WEIGHTS_{k}")) for k in sets], 1
    ).astype(np.float64)
    positions = _accessor(document, primitive.attributes.POSITION).astype(np.float64)
    inverse_bind = _accessor(document, document.skins[0].inverseBindMatrices).reshape(-1, 4, 4)
    skin = (positions, joints, weights, inverse_bind.transpose(0, 2, 1).astype(np.float64))
    names = [document.nodes[k].name for k in bones]
    return times, world, skin, names


def _skinned(world, skin):
    """(T, V, 3) vertices as the glTF specification skins them, every frame."""
    positions, joints, weights, inverse_bind = skin
    transforms = world @ inverse_bind
    points = np.c_[positions, np.ones(len(positions))]
    out = np.zeros((len(world), len(points), 3))
    for k in range(weights.shape[1]):
        moved = np.einsum("fvij,vj->fvi", transforms[:, joints[:, k]], points)[..., :3]
        out += weights[None, :, k, None] * moved
    return out


@pytest.fixture(scope="module")
def written(anny, anny_bodies, tmp_path_factory):
    """The walking clip on body 0, as .glb at its own rate and at 50 fps, and as .bvh."""
    from shapemetric.human.export import retarget_clip

    bodies, _ = anny_bodies
    folder = tmp_path_factory.mktemp("retarget")
    clip = walking_clip()
    out = {}
    for name, fps in (("clip.glb", None), ("clip50.glb", 50.0), ("clip.bvh", None)):
        summary = retarget_clip(
            folder / name, clip, bodies.vertices[0], bodies.faces, fps=fps, model=anny
        )
        out[name] = (folder / name, summary)
    return clip, out


def test_the_glb_has_the_clips_frames_and_duration(written):
    clip, out = written
    times = _glb(out["clip.glb"][0])[0]
    assert len(times) == clip.n_frames == out["clip.glb"][1]["frames"]
    assert np.allclose(times, np.arange(clip.n_frames) / clip.fps, atol=1e-6)
    assert times[-1] == pytest.approx(0.5, abs=1e-6)
    times = _glb(out["clip50.glb"][0])[0]
    assert len(times) == 26 and np.allclose(times, np.arange(26) / 50, atol=1e-6)
    summary = out["clip50.glb"][1]
    assert summary["fps"] == 50 and summary["seconds"] == pytest.approx(0.5)
    assert summary["joints_mapped"] == 25 and summary["clip_frames"] == clip.n_frames


def test_the_lowest_point_of_the_whole_animation_is_on_the_floor(written):
    _, out = written
    for name in ("clip.glb", "clip50.glb"):
        _, world, skin, _ = _glb(out[name][0])
        lowest = _skinned(world, skin)[..., 1].min(axis=1)  # glTF: y up
        assert lowest.min() == pytest.approx(0.0, abs=1e-4)  # float32 file
        assert lowest.max() > 0.005  # a foot off the floor: the floor is the whole motion's


def test_root_motion_is_kept_as_the_retargeting_scales_it(written, anny_bodies):
    from shapemetric.human.gltf import GLTF_FROM_ANNY
    from shapemetric.human.retarget import Retargeter

    clip, out = written
    _, world, _, names = _glb(out["clip.glb"][0])
    pelvis = world[:, names.index("root"), :3, 3]
    rig = anny_bodies[1][0]
    expected = Retargeter(clip.skeleton, rig).root_offsets(clip.root_translation())
    expected = expected @ GLTF_FROM_ANNY[:3, :3].T
    travel = pelvis - pelvis[0]
    assert np.abs(travel - (expected - expected[0])).max() < 1e-5
    assert np.linalg.norm(travel[-1, [0, 2]]) > 0.1  # it walks tens of centimetres
    # CMU and glTF are both y up and facing +z: the travel is the clip's, scaled
    source = clip.root_translation()[-1] - clip.root_translation()[0]
    scale = np.linalg.norm(travel[-1, [0, 2]]) / np.linalg.norm(source[[0, 2]])
    assert np.allclose(travel[-1, [0, 2]], scale * source[[0, 2]], atol=1e-5)


def test_the_body_faces_and_turns_as_the_clip_does(written):
    clip, out = written
    _, world, _, names = _glb(out["clip.glb"][0])
    positions = clip.joint_positions()
    at = clip.skeleton.names.index

    def unit(v):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    left = unit(positions[:, at("LeftUpLeg")] - positions[:, at("RightUpLeg")])
    body_left = unit(
        world[:, names.index("upperleg01.L"), :3, 3] - world[:, names.index("upperleg01.R"), :3, 3]
    )
    assert np.min(np.sum(left * body_left, axis=1)) > 0.999
    up = unit(world[:, names.index("head"), :3, 3] - world[:, names.index("root"), :3, 3])
    assert np.min(up[:, 1]) > 0.95  # upright: the head above the pelvis


def test_the_bvh_is_the_glbs_animation_on_the_bodys_skeleton(written):
    from shapemetric.human.bvh import read_bvh

    clip, out = written
    _, world, _, names = _glb(out["clip.glb"][0])
    motion = read_bvh(out["clip.bvh"][0])
    assert motion.n_frames == clip.n_frames and motion.fps == pytest.approx(clip.fps)
    assert list(motion.skeleton.names) == names
    joints = motion.joint_positions()  # the bones' heads
    assert np.abs(joints - world[..., :3, 3]).max() < 1e-5


def test_a_body_written_on_the_floor_is_read_back_where_anny_puts_it(anny, anny_bodies, tmp_path):
    import trimesh

    from shapemetric.human.export import floor_offset, read_body

    bodies, _ = anny_bodies
    body = bodies.vertices[1].astype(np.float64)
    path = tmp_path / "body.ply"
    trimesh.Trimesh(body + floor_offset(body), bodies.faces, process=False).export(path)
    vertices, faces = read_body(path, anny)
    assert np.abs(vertices - body).max() < 1e-5  # float32 file
    assert np.array_equal(faces, bodies.faces)


def test_a_posed_body_or_another_mesh_is_refused(anny, anny_bodies, tmp_path):
    import trimesh

    from shapemetric.human.export import read_body

    bodies, _ = anny_bodies
    posed = bodies.vertices[0].copy()
    posed[posed[:, 0] > 0.3, 2] += 0.2  # the left hand lifted
    trimesh.Trimesh(posed, bodies.faces, process=False).export(tmp_path / "posed.ply")
    with pytest.raises(InvalidInputError, match="not an anny body in its rest pose"):
        read_body(tmp_path / "posed.ply", anny)
    trimesh.creation.icosphere().export(tmp_path / "sphere.ply")
    with pytest.raises(InvalidInputError, match="13718 vertices, this one 642"):
        read_body(tmp_path / "sphere.ply", anny)
