"""APD and the Fréchet distance of pose priors."""

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.human.measures import (
    average_pairwise_distance,
    frechet_distance,
    generative_report,
    precision_recall,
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
