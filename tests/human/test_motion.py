"""Motion through the pose latent space: smooth, deterministic, through its keys."""

from pathlib import Path

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError

torch = pytest.importorskip("torch")

from shapemetric.human import motion as M  # noqa: E402

EXPMAP = Path(__file__).resolve().parents[2].parent / "shared/data/human/cmu_expmap"


@pytest.fixture(scope="module")
def prior():
    import shapemetric.models
    from shapemetric.human.prior import read_prior

    return read_prior(shapemetric.models.default("human"))[0]


def test_frame_steps_measure_the_largest_joint_change():
    from scipy.spatial.transform import Rotation

    poses = np.tile(np.eye(3), (3, 4, 1, 1))
    poses[1, 2] = Rotation.from_euler("x", 10, degrees=True).as_matrix()
    poses[2, 2] = Rotation.from_euler("x", 25, degrees=True).as_matrix()
    poses[2, 1] = Rotation.from_euler("y", 5, degrees=True).as_matrix()
    assert np.allclose(M.frame_steps(poses), [10, 15])
    assert np.allclose(M.frame_steps(poses, [0, 1]), [0, 5])


def test_step_bound_interpolates_the_measured_rates():
    assert M.step_bound(30) == pytest.approx(M.MOCAP_STEP_P99_DEG[30.0])
    assert M.step_bound(120) < M.step_bound(45) < M.step_bound(30)
    assert M.step_bound(1000) == pytest.approx(M.MOCAP_STEP_P99_DEG[120.0])


def test_motion_has_no_jumps_and_independent_samples_do(prior):
    motion = M.animate(prior, 60, fps=30, seed=3)
    assert motion.rotations.shape == (60, prior.skeleton.n_joints, 3, 3)
    steps = M.frame_steps(motion.rotations, prior.joint_mask)
    assert steps.max() <= M.step_bound(30) and motion.max_step_deg == pytest.approx(steps.max())
    assert np.ptp(steps) < 0.5 * steps.mean()  # frames at (nearly) equal steps of the path
    # the same number of independent samples, one a frame, would jump
    jumpy = M.frame_steps(prior.sample_poses(60, seed=3), prior.joint_mask)
    assert jumpy.max() > M.step_bound(30)


def test_motion_is_deterministic_and_seeded(prior):
    a, b = M.animate(prior, 20, seed=1), M.animate(prior, 20, seed=1)
    assert np.array_equal(a.rotations, b.rotations)
    assert not np.allclose(a.rotations, M.animate(prior, 20, seed=2).rotations)


def test_short_motions_are_shortened_not_sped_up(prior):
    motion = M.animate(prior, 4, fps=30, keys=5, seed=0)
    assert motion.max_step_deg <= M.step_bound(30)
    assert motion.key_frames[0] == 0
    assert (motion.key_frames <= 3 + 1e-9).sum() < 5  # not every key reached in the 4 frames


def test_given_key_poses_are_passed_in_order(prior):
    keys = prior.sample_poses(3, seed=4)
    motion = M.animate(prior, 120, key_poses=keys)
    decoded = M.decode_latents(prior, M.encode_poses(prior, keys))
    assert np.allclose(motion.rotations[0], decoded[0], atol=1e-5)
    assert np.allclose(motion.rotations[-1], decoded[-1], atol=1e-5)
    assert np.all(np.diff(motion.key_frames) > 0) and motion.key_frames[-1] == pytest.approx(119)
    with pytest.raises(InvalidInputError, match="too few to pass through the 3 given poses"):
        M.animate(prior, 3, key_poses=keys)
    with pytest.raises(InvalidInputError, match="on the model's skeleton"):
        M.animate(prior, 30, key_poses=np.tile(np.eye(3), (2, 5, 1, 1)))


@pytest.mark.parametrize("frames", [0, 1, -4, 2.5])
def test_a_motion_needs_two_frames(prior, frames):
    with pytest.raises(InvalidInputError, match="at least 2 frames"):
        M.animate(prior, frames)


@pytest.mark.skipif(not EXPMAP.is_dir(), reason="the shared CMU exp-map data is not here")
def test_the_bound_is_the_mocap_percentile():
    from shapemetric.human.poses import load_poses, split_poses

    poses = split_poses(load_poses(EXPMAP / "cmu_expmap_38clips.npz", fps=30), "train")
    assert M.mocap_step_percentile(poses) == pytest.approx(M.MOCAP_STEP_P99_DEG[30.0], abs=0.01)


@pytest.mark.parametrize("frames, seed", [(1500, 0), (1500, 1), (3000, 0)])
def test_long_motions_keep_their_own_step_bound(prior, frames, seed):
    """A joint crossing its limit is a jump no spacing of the frames smooths: the keys beside
    it are drawn again, so that every step stays within the bound the motion reports."""
    from shapemetric.human.motion import animate, frame_steps

    motion = animate(prior, frames, seed=seed)
    steps = frame_steps(motion.rotations, prior.joint_mask)
    assert len(motion.rotations) == frames
    assert steps.max() <= motion.bound_deg and motion.max_step_deg == pytest.approx(steps.max())
    again = animate(prior, frames, seed=seed)
    np.testing.assert_array_equal(again.rotations, motion.rotations)  # same seed, same motion


def _half_check(prior):
    """Refuses a pose whose first moving joint turns more than the prior's median does."""
    from scipy.spatial.transform import Rotation

    joint = int(np.flatnonzero(prior.joint_mask)[0])
    angle = lambda r: Rotation.from_matrix(r[:, joint]).magnitude()  # noqa: E731
    median = float(np.median(angle(prior.sample_poses(400, seed=11))))
    calls = []

    def check(rotations):
        calls.append(len(rotations))
        return angle(rotations) <= median

    return check, calls


def test_sampled_keys_a_check_refuses_are_drawn_again(prior):
    check, calls = _half_check(prior)
    motion = M.animate(prior, 90, seed=4, keys=6, key_check=check)
    assert motion.redrawn_keys > 0 and calls[0] == 6
    assert check(M.decode_latents(prior, motion.keys)).all()  # every key passes
    steps = M.frame_steps(motion.rotations, prior.joint_mask)
    assert steps.max() <= motion.bound_deg
    again = M.animate(prior, 90, seed=4, keys=6, key_check=_half_check(prior)[0])
    np.testing.assert_array_equal(again.rotations, motion.rotations)  # seeded
    # a check that accepts everything changes nothing
    plain = M.animate(prior, 90, seed=4, keys=6)
    accepting = M.animate(prior, 90, seed=4, keys=6, key_check=lambda r: np.ones(len(r), bool))
    np.testing.assert_array_equal(accepting.rotations, plain.rotations)
    assert accepting.redrawn_keys == plain.redrawn_keys == 0


def test_a_check_that_refuses_every_key_ends_the_motion(prior):
    with pytest.raises(InvalidInputError, match="refused"):
        M.animate(prior, 30, seed=0, key_check=lambda r: np.zeros(len(r), bool))
    with pytest.raises(InvalidInputError, match="answers"):
        M.animate(prior, 30, seed=0, key_check=lambda r: np.ones(1, bool))
