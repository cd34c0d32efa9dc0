"""The pose set: 4 fps sampling, root excluded, moving-joint mask, sources, representations."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shapemetric.errors import InvalidInputError
from shapemetric.human.bvh import Motion, Skeleton, read_bvh, write_bvh
from shapemetric.human.kinematics import forward_kinematics
from shapemetric.human.poses import (
    CMU_JOINT_NAMES,
    EXPMAP_SOURCE_FPS,
    EXPMAP_VALUES,
    FEATURE_SIZE,
    REPRESENTATIONS,
    angles_within,
    clamp_to_ranges,
    cmu_expmap_skeleton,
    decode,
    encode,
    expmap_rotations,
    gram_schmidt,
    joint_angle_ranges,
    load_poses,
    read_cmu_expmap,
    sample_indices,
)

FIXTURES = Path("/usr/share/assimp/models/BVH")
EXPMAP = Path(__file__).resolve().parents[3] / "shared/data/human/cmu_expmap/cmu_expmap_38clips.npz"
needs_fixtures = pytest.mark.skipif(
    not FIXTURES.is_dir(), reason="Debian assimp-testmodels is not installed (no BVH fixtures)"
)
needs_expmap = pytest.mark.skipif(
    not EXPMAP.exists(), reason=f"the CMU exp-map set is not at {EXPMAP} (../shared/data)"
)

ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]


def toy_skeleton() -> Skeleton:
    """Root (6 channels), a moving joint, a joint without channels, one that never moves."""
    zyx = ("Zrotation", "Yrotation", "Xrotation")
    return Skeleton(
        names=["Root", "Moving", "Rigid", "Still"],
        parents=np.array([-1, 0, 1, 0]),
        offsets=np.array([[0, 0, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0]]),
        channels=[
            ("Xposition", "Yposition", "Zposition") + zyx,
            zyx,
            (),
            ("Xrotation", "Yrotation", "Zrotation"),
        ],
        end_sites=[None, None, np.array([0, 1, 0]), np.array([1, 0, 0])],
    )


def toy_motion(n_frames: int, frame_time: float = 1 / 120, seed: int = 0) -> Motion:
    sk = toy_skeleton()
    values = np.zeros((n_frames, sk.n_channels))
    rng = np.random.default_rng(seed)
    values[:, :6] = rng.uniform(-60, 60, size=(n_frames, 6))  # root moves and turns
    values[:, 6:9] = rng.uniform(-60, 60, size=(n_frames, 3))
    return Motion(sk, values, frame_time)


# ---------------------------------------------------------------------------- sampling


def test_sampling_a_120_fps_clip_at_4_fps_takes_every_30th_frame():
    np.testing.assert_array_equal(sample_indices(121, 120, 4), [0, 30, 60, 90, 120])
    np.testing.assert_array_equal(sample_indices(120, 120, 4), [0, 30, 60, 90])
    assert len(sample_indices(2752, 1 / 0.0083333, 4)) == 1 + 2751 // 30
    # a rate that does not divide: nearest frames to 0, 0.25, 0.5, ... seconds at 30 fps
    np.testing.assert_array_equal(sample_indices(31, 30, 4), [0, 8, 15, 23, 30])
    np.testing.assert_array_equal(sample_indices(3, 30, None), [0, 1, 2])
    with pytest.raises(InvalidInputError, match="exceeds"):
        sample_indices(10, 30, 60)


def test_load_one_bvh_excludes_the_root_and_masks_fixed_joints(tmp_path):
    motion = toy_motion(121)
    write_bvh(tmp_path / "toy.bvh", motion)
    poses = load_poses(tmp_path / "toy.bvh")
    assert len(poses) == 5
    np.testing.assert_array_equal(poses.joint_mask, [False, True, False, False])
    np.testing.assert_allclose(poses.rotations[:, 0], np.broadcast_to(np.eye(3), (5, 3, 3)))
    expected = motion.local_rotations()[[0, 30, 60, 90, 120]]
    np.testing.assert_allclose(poses.rotations[:, 1:], expected[:, 1:], atol=1e-12)
    assert poses.source["clips"] == [{"name": "toy.bvh", "frames": 121, "fps": 120.0, "poses": 5}]
    assert poses.source["sampling_fps"] == 4.0 and poses.source["format"] == "bvh"
    np.testing.assert_array_equal(poses.clip, 0)
    assert len(load_poses(tmp_path / "toy.bvh", fps=None)) == 121
    assert len(load_poses(tmp_path / "toy.bvh", source_fps=60.0)) == 1 + 120 // 15


def test_folder_is_recursive_sorted_and_of_one_hierarchy(tmp_path):
    (tmp_path / "b").mkdir()
    write_bvh(tmp_path / "b" / "two.bvh", toy_motion(61, seed=2))
    write_bvh(tmp_path / "a.bvh", toy_motion(121, seed=1))
    (tmp_path / "notes.txt").write_text("not a clip")
    poses = load_poses(tmp_path)
    assert [c["name"] for c in poses.source["clips"]] == ["a.bvh", "b/two.bvh"]
    assert [c["poses"] for c in poses.source["clips"]] == [5, 3]
    np.testing.assert_array_equal(poses.clip, [0, 0, 0, 0, 0, 1, 1, 1])
    assert poses.source["format"] == "bvh folder"

    odd = toy_motion(10)
    odd.skeleton.names = ("Root", "Moving", "Rigid", "Other")
    write_bvh(tmp_path / "b" / "odd.bvh", odd)
    with pytest.raises(InvalidInputError) as info:
        load_poses(tmp_path)
    message = str(info.value)
    assert message.startswith(str(tmp_path / "b" / "odd.bvh")) and "\n" not in message
    assert "joint 3 is Other, not Still" in message


@pytest.mark.parametrize("case", ["empty folder", "missing", "suffix"])
def test_bad_sources(tmp_path, case):
    path = {
        "empty folder": tmp_path,
        "missing": tmp_path / "nothing.bvh",
        "suffix": tmp_path / "x.csv",
    }[case]
    if case == "suffix":
        path.write_text("1,2,3")
    with pytest.raises(InvalidInputError) as info:
        load_poses(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


@needs_fixtures
def test_cmu_fixture_poses():
    poses = load_poses(FIXTURES / "01_01.bvh")
    motion = read_bvh(FIXTURES / "01_01.bvh")
    assert poses.rotations.shape == (92, 31, 3, 3)
    # a joint moves if a rotation channel is nonzero in some sampled frame
    sampled = motion.values[sample_indices(motion.n_frames, motion.fps, 4.0)]
    moving = [
        j > 0 and bool(np.any(sampled[:, motion.skeleton.channel_slice(j)] != 0)) for j in range(31)
    ]
    np.testing.assert_array_equal(poses.joint_mask, moving)
    assert not poses.joint_mask[[0, 1, 6]].any()  # Hips, LHipJoint, RHipJoint


@needs_fixtures
def test_fixture_folder_refuses_the_odd_skeleton():
    with pytest.raises(
        InvalidInputError, match=r"Boxing_Toes.bvh: its hierarchy differs .*21 joints"
    ):
        load_poses(FIXTURES)


def test_sampled_poses_write_as_bvh_and_read_back(tmp_path):
    write_bvh(tmp_path / "toy.bvh", toy_motion(121))
    poses = load_poses(tmp_path / "toy.bvh")
    write_bvh(tmp_path / "poses.bvh", poses.to_motion())
    again = read_bvh(tmp_path / "poses.bvh")
    assert again.frame_time == 0.25 and again.n_frames == 5
    np.testing.assert_allclose(again.local_rotations(), poses.rotations, atol=1e-10)
    np.testing.assert_array_equal(again.root_translation(), 0)


# ---------------------------------------------------------------------------- exp-map set


def test_expmap_skeleton_is_cmu_bvh_shaped():
    sk = cmu_expmap_skeleton()
    assert sk.names == tuple(CMU_JOINT_NAMES) and sk.n_joints == 31
    assert sum(site is not None for site in sk.end_sites) == 7
    assert sk.names[sk.parents[sk.names.index("LeftForeArm")]] == "LeftArm"
    np.testing.assert_allclose(sk.offsets[sk.names.index("LeftLeg")], [2.5972, -7.13576, 0])


def test_expmap_rows_become_transposed_rodrigues_rotations():
    rows = np.zeros((2, EXPMAP_VALUES))
    rows[:, :3] = [1, 2, 3]
    v = np.array([0.3, -0.2, 0.5])
    rows[1, 3 + 3 * 3 : 3 + 3 * 4] = v  # exp-map joint 3 is LeftLeg, BVH joint 3 too
    rotations, translation = expmap_rotations(rows)
    assert rotations.shape == (2, 31, 3, 3)
    np.testing.assert_array_equal(translation, [[1, 2, 3], [1, 2, 3]])
    np.testing.assert_allclose(rotations[1, 3], Rotation.from_rotvec(v).as_matrix().T)
    np.testing.assert_allclose(rotations[0], np.broadcast_to(np.eye(3), (31, 3, 3)))


@pytest.mark.parametrize("case", ["missing key", "shape", "lengths", "corrupt"])
def test_bad_expmap_npz(tmp_path, case):
    path = tmp_path / "set.npz"
    data = np.zeros((10, EXPMAP_VALUES), np.float32)
    arrays = {"data": data, "clip_names": np.array(["a", "b"]), "clip_lengths": np.array([4, 6])}
    if case == "missing key":
        arrays.pop("clip_lengths")
    elif case == "shape":
        arrays["data"] = np.zeros((10, 99), np.float32)
    elif case == "lengths":
        arrays["clip_lengths"] = np.array([4, 5])
    np.savez(path, **arrays)
    if case == "corrupt":
        path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(InvalidInputError) as info:
        load_poses(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


@needs_expmap
def test_expmap_set_loads_at_4_fps_with_plausible_legs():
    poses = load_poses(EXPMAP)
    with np.load(EXPMAP) as npz:
        lengths = npz["clip_lengths"]
        names = list(npz["clip_names"])
    assert len(poses) == sum(1 + (int(n) - 2) // 30 for n in lengths)  # frame 0 left out
    assert poses.rotations.shape[1:] == (31, 3, 3)
    assert [c["frames"] for c in poses.source["clips"]] == list(lengths - 1)
    assert poses.source["clips"][0]["name"] == names[0] and poses.source["clips"][0]["fps"] == 120
    fixed = {poses.skeleton.names[j] for j in np.flatnonzero(~poses.joint_mask)}
    assert fixed == {"Hips", "LHipJoint", "RHipJoint", "LeftShoulder", "RightShoulder"}
    # the convention: knees flex backwards (shin behind the thigh; toes point along +z)
    sk = poses.skeleton
    walking = [i for i, c in enumerate(poses.source["clips"]) if "walking" in c["name"]]
    p = forward_kinematics(sk.offsets, sk.parents, poses.rotations[np.isin(poses.clip, walking)])
    hip, knee, ankle = (sk.names.index(n) for n in ("LeftUpLeg", "LeftLeg", "LeftFoot"))
    flexion = np.cross(p[:, knee] - p[:, hip], p[:, ankle] - p[:, knee])[:, 0]
    assert np.all(flexion > -1e-3)  # never bent forwards (about 0 when the leg is straight)
    assert np.mean(flexion > 1) > 0.9


@needs_expmap
def test_expmap_walking_stands_on_the_floor_and_has_a_human_gait_at_120_fps():
    with np.load(EXPMAP) as npz:
        names, lengths = list(npz["clip_names"]), npz["clip_lengths"]
        start = int(np.sum(lengths[: names.index("data/cmu/train/walking/walking_1.txt")]))
        rows = npz["data"][start : start + 344]
    rotations, translation = expmap_rotations(rows)
    sk = cmu_expmap_skeleton()
    p = forward_kinematics(sk.offsets, sk.parents, rotations, translation)
    ankles = p[:, [sk.names.index("LeftFoot"), sk.names.index("RightFoot")], 1]
    assert abs(ankles.min()) < 0.5  # y up; units of 1/0.45 inch: within 3 cm of the floor
    # gait cycle from the knee angle's autocorrelation: about 1.1 s if the clip is 120 fps
    hip, knee, ankle = (p[:, sk.names.index(n)] for n in ("LeftUpLeg", "LeftLeg", "LeftFoot"))
    thigh, shin = knee - hip, ankle - knee
    angle = np.arccos(
        np.sum(thigh * shin, 1) / np.linalg.norm(thigh, axis=1) / np.linalg.norm(shin, axis=1)
    )
    a = angle - angle.mean()
    correlation = np.correlate(a, a, "full")[len(a) - 1 :]
    first_negative = int(np.argmax(correlation < 0))
    period = first_negative + int(np.argmax(correlation[first_negative : len(a) // 2]))
    assert 0.9 < period / EXPMAP_SOURCE_FPS < 1.4


def test_read_cmu_expmap_gives_one_motion_a_clip(tmp_path):
    data = np.zeros((7, EXPMAP_VALUES), np.float32)
    data[:, 1] = 18
    data[3, 3 + 3 * 16 : 3 + 3 * 17] = [0, 0, 0.5]  # exp-map joint 16 is Neck (BVH joint 14)
    path = tmp_path / "set.npz"
    np.savez(path, data=data, clip_names=np.array(["a", "b"]), clip_lengths=np.array([3, 4]))
    clips = read_cmu_expmap(path)
    assert [(name, m.n_frames) for name, m in clips] == [("a", 3), ("b", 4)]
    motion = clips[1][1]
    assert motion.frame_time == 1 / 120 and motion.skeleton.names[14] == "Neck"
    np.testing.assert_allclose(motion.root_translation()[:, 1], 18)
    expected = Rotation.from_rotvec([0, 0, -0.5]).as_matrix()  # transposed
    np.testing.assert_allclose(motion.local_rotations()[0, 14], expected, atol=1e-12)


@needs_expmap
@needs_fixtures
def test_expmap_skeleton_matches_the_cmu_bvh_hierarchy():
    assert cmu_expmap_skeleton().same_hierarchy(read_bvh(FIXTURES / "01_01.bvh").skeleton)


# ---------------------------------------------------------------------------- representations


@pytest.mark.parametrize("kind", REPRESENTATIONS)
def test_decode_encode_round_trip(kind):
    rotations = Rotation.random(300 * 4, random_state=5).as_matrix().reshape(300, 4, 3, 3)
    features = encode(rotations, kind)
    assert features.shape == (300, 4 * FEATURE_SIZE[kind])
    np.testing.assert_allclose(decode(features, kind), rotations, atol=1e-10)
    # leading axes are kept
    assert decode(encode(rotations.reshape(3, 100, 4, 3, 3), kind), kind).shape == (3, 100, 4, 3, 3)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_in_each_order_is_radians_in_channel_order(order):
    angles = np.random.default_rng(0).uniform(-1.4, 1.4, size=(50, 2, 3))  # gimbal-safe
    rotations = Rotation.from_euler(order, angles.reshape(-1, 3)).as_matrix().reshape(50, 2, 3, 3)
    np.testing.assert_allclose(encode(rotations, "euler", orders=order).reshape(50, 2, 3), angles)
    np.testing.assert_allclose(
        decode(encode(rotations, "euler", orders=order), "euler", orders=order), rotations
    )


def test_euler_orders_come_from_the_skeleton():
    sk = toy_skeleton()
    mask = np.array([False, True, False, True])  # Moving is ZYX, Still is XYZ
    rot = Rotation.from_euler("ZYX", [0.3, 0.2, 0.1]).as_matrix()
    rotations = np.stack([rot, rot])[None]
    features = encode(rotations, "euler", sk, mask)
    np.testing.assert_allclose(features[0, :3], [0.3, 0.2, 0.1])
    np.testing.assert_allclose(features[0, 3:], Rotation.from_matrix(rot).as_euler("XYZ"))
    np.testing.assert_allclose(decode(features, "euler", sk, mask), rotations)


def test_rot6d_is_two_columns_and_any_features_decode_to_rotations():
    rotation = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    np.testing.assert_allclose(
        encode(rotation[None, None], "rot6d")[0], [0, 1, 0, -1, 0, 0], atol=1e-15
    )
    raw = np.random.default_rng(1).normal(size=(200, 6))
    decoded = decode(raw, "rot6d")[:, 0]
    np.testing.assert_allclose(
        decoded @ np.swapaxes(decoded, 1, 2), np.broadcast_to(np.eye(3), (200, 3, 3)), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(decoded), 1)
    a1 = raw[:, :3] / np.linalg.norm(raw[:, :3], axis=1, keepdims=True)
    np.testing.assert_allclose(decoded[:, :, 0], a1)  # the first column keeps its direction
    np.testing.assert_allclose(gram_schmidt(raw[:, :3], raw[:, 3:]), decoded)


def test_pose_set_features_round_trip(tmp_path):
    write_bvh(tmp_path / "toy.bvh", toy_motion(241))
    poses = load_poses(tmp_path / "toy.bvh")
    for kind in REPRESENTATIONS:
        features = poses.features(kind)
        assert features.shape == (9, FEATURE_SIZE[kind])  # one moving joint
        np.testing.assert_allclose(
            poses.rotations_from_features(features, kind), poses.rotations, atol=1e-10
        )


def test_unknown_representation():
    with pytest.raises(InvalidInputError, match="unknown pose representation 'quat'"):
        encode(np.eye(3)[None, None], "quat")


# ---------------------------------------------------------------------------- plausibility


def test_angle_ranges_hold_the_data_and_catch_outliers(tmp_path):
    write_bvh(tmp_path / "toy.bvh", toy_motion(1201))
    poses = load_poses(tmp_path / "toy.bvh")
    ranges = joint_angle_ranges(poses)
    np.testing.assert_array_equal(ranges.joints, [1])
    assert ranges.low.shape == (1, 3) and np.all(ranges.low < ranges.high)
    assert np.all(ranges.high <= np.radians(60)) and np.all(ranges.low >= -np.radians(60))
    assert angles_within(ranges, poses.rotations) == 1.0
    outlier = poses.rotations[:2].copy()
    outlier[1, 1] = Rotation.from_euler("ZYX", [170, 0, 0], degrees=True).as_matrix()
    np.testing.assert_allclose(angles_within(ranges, outlier, per_pose=True), [1, 2 / 3])
    assert angles_within(ranges, outlier[:, [1]]) == pytest.approx(5 / 6)  # moving joints only
    assert angles_within(ranges, outlier, margin=np.pi) == 1.0


def test_clamping_to_joint_limits_keeps_every_angle_in_range_and_real_poses_as_they_are(
    tmp_path,
):
    write_bvh(tmp_path / "toy.bvh", toy_motion(1201))
    poses = load_poses(tmp_path / "toy.bvh")
    ranges = joint_angle_ranges(poses)
    np.testing.assert_allclose(clamp_to_ranges(ranges, poses.rotations), poses.rotations, atol=1e-9)
    wild = Rotation.random(50, random_state=0).as_matrix()
    full = np.tile(np.eye(3), (50, poses.skeleton.n_joints, 1, 1))
    full[:, 1] = wild
    full[:, 3] = wild  # a joint the ranges do not hold: left as it is
    clamped = clamp_to_ranges(ranges, full)
    assert angles_within(ranges, full) < 0.9
    assert angles_within(ranges, clamped) == 1.0
    np.testing.assert_array_equal(clamped[:, 3], wild)
    np.testing.assert_array_equal(clamped[:, 0], full[:, 0])
    assert np.allclose(np.linalg.det(clamped), 1.0)
    # moving joints only: the same clamp
    np.testing.assert_allclose(clamp_to_ranges(ranges, full[:, [1]])[:, 0], clamped[:, 1])
    # an angle inside its range is untouched, one outside goes to the nearest bound
    euler = encode(clamped[:, [1]], "euler", orders=ranges.orders).reshape(50, 3)
    inside = (euler > ranges.low + 1e-6) & (euler < ranges.high - 1e-6)
    original = encode(wild[:, None], "euler", orders="ZYX").reshape(50, 3)
    np.testing.assert_allclose(euler[inside], original[inside], atol=1e-9)


def test_a_hinge_and_a_held_joint_stay_exact_under_the_limits():
    from shapemetric.human.poses import AngleRanges

    ranges = AngleRanges(
        np.array([0, 1]),
        ["ZYX", "ZYX"],
        np.array([[0.0, 0.0, -1.0], [-0.124, 0.0, 0.0]]),
        np.array([[0.0, 0.0, 1.0], [-0.124, 0.0, 0.0]]),
    )
    noisy = Rotation.from_euler("ZYX", [[0.01, -0.02, 0.5], [-0.1, 0.003, 0.01]]).as_matrix()
    clamped = clamp_to_ranges(ranges, noisy[None])[0]
    np.testing.assert_allclose(Rotation.from_matrix(clamped[0]).as_euler("ZYX"), [0, 0, 0.5])
    np.testing.assert_allclose(
        Rotation.from_matrix(clamped[1]).as_euler("ZYX"), [-0.124, 0, 0], atol=1e-12
    )
    assert angles_within(ranges, clamped[None]) == 1.0
