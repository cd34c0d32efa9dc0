"""Standing poses without root rotation over their feet (`human.balance`)."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shapemetric.errors import InvalidInputError
from shapemetric.human import balance as B
from shapemetric.human.kinematics import forward_kinematics

from .conftest import identity_poses, neutral_poses

EXPMAP = Path(__file__).resolve().parents[3] / "shared/data/human/cmu_expmap/cmu_expmap_38clips.npz"
UP = np.array([0.0, 1.0, 0.0])  # CMU's


def _lean(skeleton, rotations) -> np.ndarray:
    """The skeleton's torso lean, degrees: hips to neck from the vertical in the sagittal
    plane (CMU: left +x, up +y, front +z), positive back."""
    at = forward_kinematics(skeleton.offsets, skeleton.parents, rotations)
    index = skeleton.names.index
    axis = at[:, index("Neck")] - at[:, index("Hips")]
    left = at[:, index("LeftUpLeg")] - at[:, index("RightUpLeg")]
    left[:, 1] = 0
    left /= np.linalg.norm(left, axis=1, keepdims=True)
    front = np.cross(left, UP)
    return np.degrees(np.arctan2(-(axis * front).sum(1), axis @ UP))


def _horizontal_gap(skeleton, rotations) -> np.ndarray:
    gap = B.centre_of_mass(skeleton, rotations) - B.support_centre(skeleton, rotations)
    return np.linalg.norm(gap - np.outer(gap @ UP, UP), axis=1)


def _a_step(skeleton) -> np.ndarray:
    """One pose of the kind that leaned back with its root level: the standing (right) leg
    flexed forward at the hip, the left knee bent and its foot lifted behind (CMU's legs
    stand apart, so it stands over its right foot by leaning forward and to the right)."""
    pose = identity_poses(skeleton)
    turn = {"RightUpLeg": -25.0, "LeftUpLeg": 10.0, "LeftLeg": 90.0}
    for name, degrees in turn.items():
        pose[0, skeleton.names.index(name)] = Rotation.from_euler(
            "x", degrees, degrees=True
        ).as_matrix()
    return pose


def test_skeleton_up_is_cmu_y(cmu):
    assert np.array_equal(B.skeleton_up(cmu), UP)


def test_the_segment_masses_make_a_whole_body():
    assert sum(w for *_, w in B.SEGMENTS) == pytest.approx(1.0, abs=1e-3)


def test_a_balanced_pose_has_its_centre_of_mass_over_its_support(cmu):
    """The centre of mass ends above the support, the other joints keep their rotations, the
    root's turn is about a horizontal axis (the heading is kept), and the root the pose came
    with is ignored (the prior's is level; a recorded one is not the prior's)."""
    step = _a_step(cmu)
    leg = np.linalg.norm(cmu.offsets[cmu.names.index("LeftLeg")])
    assert _horizontal_gap(cmu, step)[0] > 0.1 * leg  # level, it falls backwards
    balanced = B.balance_roots(cmu, step)
    assert _horizontal_gap(cmu, balanced)[0] < 1e-6 * leg
    assert np.array_equal(balanced[:, 1:], step[:, 1:])
    assert np.array_equal(step[0, 0], np.eye(3))  # the input is not modified
    turn = Rotation.from_matrix(balanced[0, 0]).as_rotvec()
    assert abs(turn @ UP) < 1e-12
    # the level pose's standing leg points forward: the body leaned back by ~25 degrees
    # (the trunk's lean of a level pose is CMU's rest trunk's, whatever the legs do)
    assert _lean(cmu, step)[0] == pytest.approx(_lean(cmu, identity_poses(cmu))[0])
    assert _lean(cmu, step)[0] > _lean(cmu, balanced)[0] + 15
    yawed = step.copy()
    yawed[0, 0] = Rotation.from_euler("y", 70, degrees=True).as_matrix()
    assert np.allclose(B.balance_roots(cmu, yawed), balanced, atol=1e-12)


def test_a_symmetric_pose_only_pitches(cmu):
    """CMU's rest pose and its neutral trunk are left-right symmetric up to the trunk's small
    twist: their balancing turn is about the left axis (x), within a few hundredths of a
    degree of it, and small (the centre of mass of a level rest pose is near its feet)."""
    for pose in (identity_poses(cmu), neutral_poses(cmu)):
        turn = np.degrees(Rotation.from_matrix(B.balance_roots(cmu, pose)[0, 0]).as_rotvec())
        assert abs(turn[1]) < 1e-9 and abs(turn[2]) < 0.5
        assert 0 < abs(turn[0]) < 10


def test_one_lifted_foot_bears_no_weight(cmu):
    """With the left foot lifted the support is the right foot's middle alone; with both
    down, midway between the feet."""

    def middle(pose, side):
        at = forward_kinematics(cmu.offsets, cmu.parents, pose)[0]
        ankle, ball = (at[cmu.names.index(f"{side}{j}")] for j in ("Foot", "ToeBase"))
        return ankle + B.FOOT_MIDDLE * (ball - ankle)

    rest = identity_poses(cmu)
    both = (middle(rest, "Left") + middle(rest, "Right")) / 2
    assert np.allclose(B.support_centre(cmu, rest)[0], both, atol=1e-9)
    lifted = _a_step(cmu)
    lifted[0, cmu.names.index("RightUpLeg")] = np.eye(3)
    assert np.allclose(B.support_centre(cmu, lifted)[0], middle(lifted, "Right"), atol=1e-9)


def test_a_skeleton_without_cmu_feet_is_refused(cmu):
    from dataclasses import replace

    names = tuple("LeftAnkle" if n == "LeftFoot" else n for n in cmu.names)
    with pytest.raises(InvalidInputError, match="LeftFoot"):
        B.balance_roots(replace(cmu, names=names), identity_poses(cmu))
    with pytest.raises(InvalidInputError, match="rotations"):
        B.balance_roots(cmu, np.eye(3))


@pytest.mark.skipif(not EXPMAP.exists(), reason=f"the CMU exp-map set is not at {EXPMAP}")
def test_real_frames_balanced_lean_as_their_subjects_stood(cmu):
    """Training frames of the CMU set with their recorded root tilt (heading out) are the
    truth: balanced from a level root, half of them come within 2 degrees of their recorded
    lean and 90 % within 8 (with the root left level: 3.4 and 10.5)."""
    from shapemetric.human.bvh import rotations_from_values
    from shapemetric.human.poses import read_cmu_expmap, sample_indices

    frames = []
    for name, motion in read_cmu_expmap(EXPMAP):
        if "/train/" in f"/{name}":
            index = sample_indices(motion.n_frames - 1, 120.0, 4.0) + 1
            frames.append(rotations_from_values(motion.skeleton, motion.values[index]))
    recorded = np.concatenate(frames)
    root = Rotation.from_matrix(recorded[:, 0])
    front = root.apply([0.0, 0.0, 1.0])
    heading = np.arctan2(front[:, 0], front[:, 2])
    recorded[:, 0] = (Rotation.from_rotvec(np.outer(-heading, UP)) * root).as_matrix()
    truth = _lean(cmu, recorded)
    level = recorded.copy()
    level[:, 0] = np.eye(3)
    error = np.abs(_lean(cmu, B.balance_roots(cmu, level)) - truth)
    level_error = np.abs(_lean(cmu, level) - truth)
    assert np.median(error) < 2.0 and np.percentile(error, 90) < 8.0
    assert np.median(error) < np.median(level_error) - 1.0
