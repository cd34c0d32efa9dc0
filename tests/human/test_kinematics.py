"""Forward kinematics: known poses give known joint positions; vectorised; parents validated."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shapemetric.errors import InvalidInputError
from shapemetric.human.kinematics import (
    end_site_positions,
    forward_kinematics,
    global_transforms,
)

CHAIN_OFFSETS = np.array([[0.0, 0, 0], [1, 0, 0], [1, 0, 0]])
CHAIN_PARENTS = np.array([-1, 0, 1])


def rot_z(degrees: float) -> np.ndarray:
    return Rotation.from_euler("z", degrees, degrees=True).as_matrix()


def identity(n_joints: int, lead=()) -> np.ndarray:
    return np.broadcast_to(np.eye(3), tuple(lead) + (n_joints, 3, 3)).copy()


def test_zero_pose_gives_cumulative_offsets():
    offsets = np.array([[0.5, 1, 0], [0, 2, 0], [1, 0, 0], [0, 0, 3], [-1, 0, 0]])
    parents = np.array([-1, 0, 1, 2, 1])
    positions = forward_kinematics(offsets, parents, identity(5))
    np.testing.assert_allclose(
        positions, [[0.5, 1, 0], [0.5, 3, 0], [1.5, 3, 0], [1.5, 3, 3], [-0.5, 3, 0]]
    )


def test_two_bone_chain_bent_90_degrees_about_z():
    rotations = identity(3)
    rotations[1] = rot_z(90)  # the elbow: the second bone turns from +x to +y
    np.testing.assert_allclose(
        forward_kinematics(CHAIN_OFFSETS, CHAIN_PARENTS, rotations),
        [[0, 0, 0], [1, 0, 0], [1, 1, 0]],
        atol=1e-12,
    )
    rotations[0] = rot_z(90)  # and the root too: the whole arm turns, the bend stays
    np.testing.assert_allclose(
        forward_kinematics(CHAIN_OFFSETS, CHAIN_PARENTS, rotations, np.array([0, 0, 5])),
        [[0, 0, 5], [0, 1, 5], [-1, 1, 5]],
        atol=1e-12,
    )


def test_end_sites_follow_their_joint():
    rotations = identity(3)
    rotations[2] = rot_z(-90)
    g, t = global_transforms(CHAIN_OFFSETS, CHAIN_PARENTS, rotations)
    ends = end_site_positions(g, t, [None, np.array([0, 0, 1.0]), np.array([2.0, 0, 0])])
    np.testing.assert_allclose(ends, [[1, 0, 1], [2, -2, 0]], atol=1e-12)


def test_vectorised_over_leading_axes_matches_one_pose_at_a_time():
    rng = np.random.default_rng(0)
    parents = np.array([-1, 0, 1, 1, 0, 4, 5])
    offsets = rng.normal(size=(7, 3))
    rotations = Rotation.random(2 * 4 * 7, random_state=1).as_matrix().reshape(2, 4, 7, 3, 3)
    translation = rng.normal(size=(2, 4, 3))
    batch = forward_kinematics(offsets, parents, rotations, translation)
    assert batch.shape == (2, 4, 7, 3)
    for a in range(2):
        for b in range(4):
            one = forward_kinematics(offsets, parents, rotations[a, b], translation[a, b])
            np.testing.assert_allclose(batch[a, b], one, atol=1e-12)
    # rotations keep bone lengths
    bones = batch[..., 1:, :] - batch[..., parents[1:], :]
    np.testing.assert_allclose(
        np.linalg.norm(bones, axis=-1),
        np.broadcast_to(np.linalg.norm(offsets[1:], axis=-1), (2, 4, 6)),
    )


@pytest.mark.parametrize(
    "parents, message",
    [
        ([-1, 2, 0], "parents must precede"),
        ([-1, 0, -1], "only joint 0 may be a root"),
        ([0, 0, 1], "joint 0 should be the root"),
        ([-1, 0, 3], "parents must precede"),
        ([-1.0, 0.0, 1.0], "integers"),
    ],
)
def test_bad_parents(parents, message):
    with pytest.raises(InvalidInputError, match=message) as info:
        forward_kinematics(CHAIN_OFFSETS, np.array(parents), identity(3))
    assert "\n" not in str(info.value)


def test_shape_mismatch():
    with pytest.raises(InvalidInputError, match="rotations should have shape"):
        forward_kinematics(CHAIN_OFFSETS, CHAIN_PARENTS, identity(4))
    with pytest.raises(InvalidInputError, match="root_translation"):
        forward_kinematics(CHAIN_OFFSETS, CHAIN_PARENTS, identity(3), np.zeros(2))
