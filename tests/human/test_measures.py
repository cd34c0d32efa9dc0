"""The measures of generated samples: APD, d_NN, the Fréchet distance, C2ST, precision and
recall."""

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.human.measures import (
    C2ST_FOLDS,
    average_pairwise_distance,
    classifier_two_sample_test,
    frechet_distance,
    generative_report,
    nearest_joint_distances,
    precision_recall,
    set_measures,
)


def test_apd_is_the_mean_joint_distance_over_pairs():
    rng = np.random.default_rng(0)
    poses = rng.normal(size=(6, 5, 3))
    slow = np.mean(
        [np.linalg.norm(poses[i] - poses[j], axis=1).mean() for i in range(6) for j in range(i)]
    )
    assert average_pairwise_distance(poses) == pytest.approx(slow)
    assert average_pairwise_distance(np.repeat(poses[:1], 4, axis=0)) == 0  # collapse
    assert average_pairwise_distance(2 * poses) == pytest.approx(2 * slow)
    with pytest.raises(InvalidInputError):
        average_pairwise_distance(poses[:1])


def test_frechet_distance_of_gaussians():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(4000, 3))
    assert frechet_distance(a, a) == pytest.approx(0, abs=1e-8)
    shift = np.array([1.0, -2.0, 0.5])
    assert frechet_distance(a, a + shift) == pytest.approx(shift @ shift, rel=1e-6)
    # N(0, I) against N(0, 4 I): tr(I + 4I - 2 * 2I) = 3
    assert frechet_distance(a, 2 * a) == pytest.approx(3 * np.var(a, ddof=1), rel=0.05)
    with pytest.raises(InvalidInputError):
        frechet_distance(a, a[:, :2])


def test_precision_and_recall_separate_a_collapsed_generator_from_a_spread_one():
    rng = np.random.default_rng(2)
    real = rng.normal(size=(400, 4))
    same = rng.normal(size=(400, 4))
    collapsed = 0.05 * rng.normal(size=(400, 4))
    far = rng.normal(size=(400, 4)) + 10
    good = precision_recall(real, same)
    assert good["precision"] > 0.8 and good["recall"] > 0.8
    narrow = precision_recall(real, collapsed)
    assert narrow["precision"] == 1.0 and narrow["recall"] < 0.2
    assert precision_recall(real, far)["precision"] == 0.0


def test_generative_report_takes_precision_and_recall_in_the_space_asked():
    rng = np.random.default_rng(3)
    real, generated = rng.normal(size=(50, 3)), rng.normal(size=(60, 3))
    other = (generated + 10, real + 10)  # the same samples elsewhere: all in
    plain = generative_report(generated, real, real)
    spaced = generative_report(generated, real, real, pr_space=(other[0] - 10, other[1]))
    assert plain["precision"] == precision_recall(real, generated[:50])["precision"]
    assert spaced["precision"] == 0.0  # measured in pr_space, where the sets are 10 apart
    assert spaced["nearest_heldout"] == plain["nearest_heldout"]  # distances unchanged


def test_apd_of_identical_poses_is_zero():
    poses = np.repeat(np.random.default_rng(4).normal(size=(1, 7, 3)), 50, axis=0)
    assert average_pairwise_distance(poses) == 0


def test_d_nn_is_the_mean_joint_distance_to_the_nearest_real_pose():
    rng = np.random.default_rng(5)
    real = rng.normal(size=(40, 6, 3))
    assert np.all(nearest_joint_distances(real, real) == 0)  # a set against itself
    generated = rng.normal(size=(9, 6, 3))
    slow = [
        min(np.linalg.norm(g - r, axis=1).mean() for r in real) for g in generated
    ]  # the obvious reference
    assert np.allclose(nearest_joint_distances(generated, real, block=4), slow)
    shifted = real[:5] + np.array([0.0, 0.0, 1e-3])  # far closer to their own than to others
    assert np.allclose(nearest_joint_distances(shifted, real), 1e-3)
    with pytest.raises(InvalidInputError):
        nearest_joint_distances(generated, real[:, :5])


def test_frechet_distance_of_two_gaussians_has_its_closed_form():
    # N(m1, S1) and N(m2, S2) with commuting covariances: |m1 - m2|^2 + sum (s1 + s2 -
    # 2 sqrt(s1 s2)) over the eigenvalues
    rng = np.random.default_rng(6)
    white = rng.normal(size=(200_000, 2))
    white = (white - white.mean(0)) @ np.linalg.inv(np.linalg.cholesky(np.cov(white.T))).T
    a = white * np.sqrt([1.0, 4.0])
    b = white * np.sqrt([9.0, 1.0]) + np.array([3.0, 0.0])
    expected = 9.0 + (1 + 9 - 2 * 3) + (4 + 1 - 2 * 2)
    assert frechet_distance(a, b) == pytest.approx(expected, rel=1e-3)


def test_c2st_cannot_tell_a_set_from_itself_and_always_tells_separated_gaussians():
    rng = np.random.default_rng(7)
    one = rng.normal(size=(600, 5))
    halves = classifier_two_sample_test(one[:300], one[300:], seed=0)
    assert halves["n"] == 300 and len(halves["folds"]) == C2ST_FOLDS
    assert halves["accuracy"] == pytest.approx(0.5, abs=0.08)
    far = classifier_two_sample_test(one[:300], rng.normal(size=(300, 5)) + 6.0, seed=0)
    assert far["accuracy"] > 0.99
    # seeded: the same seed, the same score; joint positions (n, J, 3) are flattened
    poses = rng.normal(size=(100, 4, 3))
    again = classifier_two_sample_test(poses, poses + 0.5, seed=3)
    assert again == classifier_two_sample_test(poses, poses + 0.5, seed=3)
    with pytest.raises(InvalidInputError):
        classifier_two_sample_test(one[:5], one[5:10])


def test_set_measures_take_each_set_and_give_mean_and_spread():
    rng = np.random.default_rng(8)
    real = rng.normal(size=(300, 4, 3))
    sets = [real[:100], real[100:200], real[200:]]
    out = set_measures(sets, real, real)
    assert out["sets"] == 3 and out["size"] == 100
    assert out["dnn_train"] == {"mean": 0.0, "std": 0.0}  # each set is part of the real one
    apds = [average_pairwise_distance(s) for s in sets]
    assert out["apd"]["mean"] == pytest.approx(np.mean(apds))
    assert out["apd"]["std"] == pytest.approx(np.std(apds))
    assert 0 < out["fid"]["mean"] < 3  # subsets of the held-out set: near it
