"""BVH reading and writing: fixtures, exact round trips, Euler conventions, bad input."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shapemetric.errors import InvalidInputError
from shapemetric.human.bvh import (
    Motion,
    Skeleton,
    format_bvh,
    motion_from_rotations,
    parse_bvh,
    read_bvh,
    write_bvh,
)

FIXTURES = Path("/usr/share/assimp/models/BVH")
needs_fixtures = pytest.mark.skipif(
    not FIXTURES.is_dir(), reason="Debian assimp-testmodels is not installed (no BVH fixtures)"
)

ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Leg
  {
    OFFSET 1.5 -2 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 -3 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 0 0 0 10 20 30
4 5 6 90 0 0 -10 -20 -30
"""


def small_path(tmp_path, text=SMALL, name="clip.bvh") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def mixed_skeleton() -> Skeleton:
    """Joints with 6, 3, 0, 2, 1 and position-only channels, two End Sites."""
    return Skeleton(
        names=["Root", "A", "B", "C", "D", "E"],
        parents=np.array([-1, 0, 1, 2, 0, 4]),
        offsets=np.array([[0, 1, 0], [1, 0, 0], [0, 2, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0.5]]),
        channels=[
            ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
            ("Yrotation", "Xrotation", "Zrotation"),
            (),
            ("Xrotation", "Zrotation"),
            ("Yrotation",),
            ("Yposition", "Xrotation", "Yrotation", "Zrotation"),
        ],
        end_sites=[None, None, None, np.array([0, 0.5, 0]), None, np.array([1, 1, 1])],
    )


def representable_rotations(skeleton: Skeleton, n: int, seed: int) -> np.ndarray:
    """Random rotations each joint's channels can hold: (n, J, 3, 3)."""
    rng = np.random.default_rng(seed)
    out = np.broadcast_to(np.eye(3), (n, skeleton.n_joints, 3, 3)).copy()
    for j in range(skeleton.n_joints):
        order = skeleton.rotation_order(j)
        if order:
            angles = rng.uniform(-80, 80, size=(n, len(order)))
            out[:, j] = Rotation.from_euler(order, angles, degrees=True).as_matrix()
    return out


# ---------------------------------------------------------------------------- fixtures


@needs_fixtures
def test_cmu_fixture_hierarchy_and_frames():
    motion = read_bvh(FIXTURES / "01_01.bvh")
    sk = motion.skeleton
    assert sk.n_joints == 31
    assert motion.n_frames == 2752
    assert motion.frame_time == pytest.approx(1 / 120, abs=1e-6)
    assert sk.names[0] == "Hips" and sk.parents[0] == -1
    assert sk.channels[0] == (
        "Xposition",
        "Yposition",
        "Zposition",
        "Zrotation",
        "Yrotation",
        "Xrotation",
    )
    assert all(ch == ("Zrotation", "Yrotation", "Xrotation") for ch in sk.channels[1:])
    assert sk.n_channels == 6 + 30 * 3 == motion.values.shape[1]
    assert sum(site is not None for site in sk.end_sites) == 7
    assert sk.names[sk.parents[sk.names.index("LeftLeg")]] == "LeftUpLeg"
    np.testing.assert_allclose(sk.offsets[sk.names.index("LeftLeg")], [2.44811, -6.72613, 0])
    np.testing.assert_array_equal(motion.values[0, :3], [9.3722, 17.8693, -17.3198])
    np.testing.assert_array_equal(motion.root_translation()[0], [9.3722, 17.8693, -17.3198])


@needs_fixtures
def test_zxy_fixture_and_its_extra_frame_line():
    motion = read_bvh(FIXTURES / "Boxing_Toes.bvh")
    assert motion.skeleton.rotation_order(0) == "ZXY"
    assert motion.frame_time == pytest.approx(0.01)
    assert motion.n_frames == 3069  # the file has one line more than its Frames: says
    # the root's first frame: Z X Y rotation channels 1.327254 -1.993820 179.842245
    expected = Rotation.from_euler("ZXY", [1.327254, -1.993820, 179.842245], degrees=True)
    np.testing.assert_allclose(motion.local_rotations()[0, 0], expected.as_matrix(), atol=1e-12)


@needs_fixtures
@pytest.mark.parametrize("name", ["01_01.bvh", "Boxing_Toes.bvh"])
def test_fixture_write_then_read_is_identical(tmp_path, name):
    motion = read_bvh(FIXTURES / name)
    write_bvh(tmp_path / "copy.bvh", motion)
    again = read_bvh(tmp_path / "copy.bvh")
    assert again.skeleton.same_hierarchy(motion.skeleton)
    np.testing.assert_array_equal(again.skeleton.offsets, motion.skeleton.offsets)
    np.testing.assert_array_equal(again.values, motion.values)
    assert again.frame_time == motion.frame_time


# ---------------------------------------------------------------------------- round trips


def test_small_file_values_and_positions(tmp_path):
    motion = read_bvh(small_path(tmp_path))
    assert motion.n_frames == 2 and motion.frame_time == 0.0333333
    np.testing.assert_array_equal(motion.values[1], [4, 5, 6, 90, 0, 0, -10, -20, -30])
    # frame 0: root unrotated at (1,2,3); the leg joint at root + offset
    positions, ends = motion.joint_positions(end_sites=True)
    np.testing.assert_allclose(positions[0], [[1, 2, 3], [2.5, 0, 3]])
    # frame 1: root turned 90 degrees about z maps offset (1.5,-2,0) to (2,1.5,0)
    np.testing.assert_allclose(positions[1, 1], [4 + 2, 5 + 1.5, 6], atol=1e-12)
    leg = Rotation.from_euler("ZYX", [-10, -20, -30], degrees=True).as_matrix()
    root = Rotation.from_euler("Z", 90, degrees=True).as_matrix()
    np.testing.assert_allclose(ends[1, 0], positions[1, 1] + root @ leg @ [0, -3, 0], atol=1e-12)


def test_euler_convention_is_intrinsic_in_channel_order(tmp_path):
    """Channels Zrotation Yrotation Xrotation with values (z, y, x) mean Rz(z) @ Ry(y) @ Rx(x)."""

    def axis(name, degrees):
        c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
        return {
            "X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
        }[name]

    rotations = read_bvh(small_path(tmp_path)).local_rotations()
    expected = axis("Z", -10) @ axis("Y", -20) @ axis("X", -30)
    np.testing.assert_allclose(rotations[1, 1], expected, atol=1e-12)
    np.testing.assert_allclose(rotations[1, 0] @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_mixed_channels_write_then_read(tmp_path):
    sk = mixed_skeleton()
    values = np.random.default_rng(0).uniform(-90, 90, size=(5, sk.n_channels))
    motion = Motion(sk, values, 1 / 30)
    write_bvh(tmp_path / "mixed.bvh", motion)
    again = read_bvh(tmp_path / "mixed.bvh")
    assert again.skeleton.same_hierarchy(sk)
    np.testing.assert_array_equal(again.values, values)
    np.testing.assert_array_equal(again.skeleton.offsets, sk.offsets)
    for a, b in zip(again.skeleton.end_sites, sk.end_sites, strict=True):
        assert (a is None and b is None) or np.array_equal(a, b)
    assert [p.name for p in tmp_path.iterdir()] == ["mixed.bvh"]  # no temporary left over


def test_fixed_precision_writes_rounded_values(tmp_path):
    motion = read_bvh(small_path(tmp_path))
    motion.values[0, 0] = 1.23456789
    write_bvh(tmp_path / "rounded.bvh", motion, precision=4)
    assert read_bvh(tmp_path / "rounded.bvh").values[0, 0] == 1.2346


@pytest.mark.parametrize("order", ORDERS)
def test_rotations_motion_rotations_every_order(tmp_path, order):
    channels = tuple(f"{a}rotation" for a in order)
    sk = Skeleton(
        names=["Root", "Mid", "Tip"],
        parents=np.array([-1, 0, 1]),
        offsets=np.array([[0, 0, 0], [0, 1, 0], [0, 1, 0]]),
        channels=[("Xposition", "Yposition", "Zposition") + channels, channels, channels],
        end_sites=[None, None, np.array([0, 1, 0])],
    )
    rotations = Rotation.random(200 * 3, random_state=7).as_matrix().reshape(200, 3, 3, 3)
    translation = np.random.default_rng(1).normal(size=(200, 3))
    motion = motion_from_rotations(sk, rotations, translation, 1 / 120)
    np.testing.assert_allclose(motion.local_rotations(), rotations, atol=1e-10)
    np.testing.assert_array_equal(motion.root_translation(), translation)
    write_bvh(tmp_path / "r.bvh", motion)
    np.testing.assert_allclose(
        read_bvh(tmp_path / "r.bvh").local_rotations(), rotations, atol=1e-10
    )


def test_partial_rotation_channels_round_trip_and_refuse_what_they_cannot_hold():
    sk = mixed_skeleton()
    rotations = representable_rotations(sk, 50, seed=3)
    motion = motion_from_rotations(sk, rotations, None, 0.1)
    np.testing.assert_allclose(motion.local_rotations(), rotations, atol=1e-10)

    bad = rotations.copy()
    bad[:, 3] = Rotation.from_euler("Y", 30, degrees=True).as_matrix()  # joint C has X, Z only
    with pytest.raises(InvalidInputError, match="joint C"):
        motion_from_rotations(sk, bad, None, 0.1)
    bad = rotations.copy()
    bad[7, 2] = Rotation.from_euler("X", 5, degrees=True).as_matrix()  # joint B has no rotation
    with pytest.raises(InvalidInputError, match="joint B has no rotation channels"):
        motion_from_rotations(sk, bad, None, 0.1)
    projected = motion_from_rotations(sk, bad, None, 0.1, project=True)
    np.testing.assert_allclose(projected.local_rotations()[7, 2], np.eye(3))


def test_translation_needs_root_position_channels():
    sk = Skeleton(["Root"], np.array([-1]), np.zeros((1, 3)), [("Zrotation",)], [None])
    rotations = np.broadcast_to(np.eye(3), (2, 1, 3, 3))
    with pytest.raises(InvalidInputError, match="no position channel"):
        motion_from_rotations(sk, rotations, np.ones((2, 3)), 0.1)
    assert motion_from_rotations(sk, rotations, np.zeros((2, 3)), 0.1).values.shape == (2, 1)


def test_skeleton_must_be_depth_first():
    with pytest.raises(InvalidInputError, match="depth-first"):
        Skeleton(
            ["R", "A", "B", "C"], np.array([-1, 0, 0, 1]), np.zeros((4, 3)), [()] * 4, [None] * 4
        )


# ---------------------------------------------------------------------------- bad input


# case: (text cut just before the last occurrence of a marker, expected message part)
CUT = {
    "truncated in the hierarchy": ("End Site", "ends inside the HIERARCHY"),
    "truncated frames": ("4 5 6", "truncated: 1 of 2 frames"),
    "truncated last line": ("-20", "frame 2 has 7 values"),
    "missing motion": ("MOTION", "no MOTION section"),
}
# case: (text replaced, replacement, expected message part)
REPLACED = {
    "too many values": ("1 2 3 0", "1 2 3 0 0", "frame 1 has 10 values"),
    "unknown channel": ("3 Zrotation", "3 Wrotation", "unknown channel name 'Wrotation'"),
    "bad euler order": ("3 Zrotation Yrotation", "3 Zrotation Zrotation", "bad Euler order"),
    "channel count": ("CHANNELS 3", "CHANNELS 4", "lists only 3 channel names"),
    "non-numeric value": ("-10 -20", "-10 abc", "value 'abc' is not a finite"),
    "nan value": ("-10 -20", "-10 nan", "value 'nan' is not a finite"),
    "non-numeric offset": ("OFFSET 1.5", "OFFSET one", "'one' is not a number"),
    "missing frames": ("Frames: 2\n", "", "expected 'Frames:'"),
    "missing frame time": ("Frame Time: 0.0333333\n", "", "expected 'Frame Time:'"),
    "zero frames": ("Frames: 2", "Frames: 0", "zero frames"),
    "bad frame count": ("Frames: 2", "Frames: two", "not a frame count"),
    "bad frame time": ("0.0333333", "-1", "not a positive number"),
    "not bvh": ("HIERARCHY", "ply", "not a BVH file"),
    "two roots": ("MOTION", "ROOT X\n{\nOFFSET 0 0 0\n}\nMOTION", "second ROOT"),
    "no offset": ("OFFSET 1.5 -2 0", "", "joint Leg has no OFFSET"),
}
BAD_FILES = {case: (SMALL[: SMALL.rindex(mark)], message) for case, (mark, message) in CUT.items()}
BAD_FILES |= {case: (SMALL.replace(a, b), message) for case, (a, b, message) in REPLACED.items()}
BAD_FILES["empty"] = ("", "empty file")


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_raises_one_line_naming_the_file(tmp_path, case):
    text, message = BAD_FILES[case]
    assert text != SMALL
    path = small_path(tmp_path, text)
    with pytest.raises(InvalidInputError) as info:
        read_bvh(path)
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(str(path))
    assert message in text


def test_missing_file_and_folder(tmp_path):
    for path in (tmp_path / "absent.bvh", tmp_path):
        with pytest.raises(InvalidInputError) as info:
            read_bvh(path)
        assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_format_parse_text_round_trip():
    motion = parse_bvh(SMALL)
    again = parse_bvh(format_bvh(motion))
    np.testing.assert_array_equal(again.values, motion.values)
    assert again.skeleton.same_hierarchy(motion.skeleton)
