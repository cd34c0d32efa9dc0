"""The metric core: matrix-free operator, principal and sparse principal eigenvectors."""

from itertools import combinations

import numpy as np
import pytest

from shapemetric.metric import (
    SquaredDistanceMetric,
    principal_eigenpair,
    truncated_power_method,
)


def test_operator_equals_dense_metric():
    rng = np.random.default_rng(0)
    features = rng.normal(size=(37, 11))
    op = SquaredDistanceMetric(features)
    dense = ((features[:, None, :] - features[None, :, :]) ** 2).sum(-1)
    np.testing.assert_allclose(op.dense(), dense, atol=1e-10)
    v = rng.normal(size=37)
    np.testing.assert_allclose(op @ v, dense @ v, rtol=1e-10, atol=1e-9)
    block = rng.normal(size=(37, 4))
    np.testing.assert_allclose(op @ block, dense @ block, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(op.T @ v, dense @ v, rtol=1e-10, atol=1e-9)


def test_sum_of_scale_metrics_is_metric_of_concatenation():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(20, 3)), rng.normal(size=(20, 5))
    total = SquaredDistanceMetric(a).dense() + SquaredDistanceMetric(b).dense()
    np.testing.assert_allclose(SquaredDistanceMetric(np.hstack([a, b])).dense(), total, atol=1e-10)


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((0, 3)), np.array([[np.nan, 1.0]])])
def test_operator_rejects_bad_features(bad):
    with pytest.raises(ValueError):
        SquaredDistanceMetric(bad)


def test_principal_eigenpair_matches_dense_solver():
    rng = np.random.default_rng(2)
    op = SquaredDistanceMetric(rng.normal(size=(60, 4)))
    values, vectors = np.linalg.eigh(op.dense())
    pair = principal_eigenpair(op)
    assert pair.value == pytest.approx(values[-1], rel=1e-9)
    assert abs(pair.vector @ vectors[:, -1]) == pytest.approx(1.0, abs=1e-8)
    assert np.all(pair.vector > -1e-12)  # Perron vector of a positive matrix


def test_truncated_power_method_keeps_at_most_k_and_leaves_input_untouched():
    rng = np.random.default_rng(3)
    dense = SquaredDistanceMetric(rng.normal(size=(50, 6))).dense()
    dense_copy = dense.copy()
    start = rng.random(50)
    start_copy = start.copy()
    result = truncated_power_method(dense, k=7, start=start, shift=np.linalg.eigvalsh(dense)[-1])
    np.testing.assert_array_equal(dense, dense_copy)
    np.testing.assert_array_equal(start, start_copy)
    assert np.count_nonzero(result.vector) <= 7
    assert np.all(result.vector >= 0)
    assert np.linalg.norm(result.vector) == pytest.approx(1.0)
    np.testing.assert_array_equal(result.support, np.flatnonzero(result.vector))
    assert result.converged
    assert result.objective == pytest.approx(result.vector @ dense @ result.vector)


def test_planted_block_of_mutually_distant_points_is_found():
    rng = np.random.default_rng(4)
    n, k = 60, 6
    features = rng.normal(scale=0.05, size=(n, 8))
    planted = rng.choice(n, size=k, replace=False)
    features[planted] += 10.0 * np.eye(8)[:k]  # far from the crowd and from each other
    result = truncated_power_method(SquaredDistanceMetric(features), k=k)
    np.testing.assert_array_equal(result.support, np.sort(planted))


def _brute_force_optimum(dense: np.ndarray, k: int) -> float:
    """max over supports S, |S| = k, of the largest eigenvalue of M_SS (its Perron vector
    is non-negative, so this is the exact optimum of problem 3.1 for a non-negative M)."""
    return max(
        np.linalg.eigvalsh(dense[np.ix_(s, s)])[-1] for s in combinations(range(len(dense)), k)
    )


def _random_small_metric(seed: int) -> np.ndarray:
    rng = np.random.default_rng(100 + seed)
    return SquaredDistanceMetric(rng.normal(size=(13, 2 + seed % 3))).dense()


@pytest.mark.parametrize("seed", range(12))
def test_continuation_is_near_the_brute_force_optimum(seed):
    dense = _random_small_metric(seed)
    result = truncated_power_method(dense, k=4, continuation=0.9)
    assert result.objective >= 0.95 * _brute_force_optimum(dense, 4)


def test_one_shot_truncation_is_near_the_optimum_on_average():
    ratios = []
    for seed in range(24):
        dense = _random_small_metric(seed)
        ratios.append(truncated_power_method(dense, k=4).objective / _brute_force_optimum(dense, 4))
    assert np.mean(ratios) >= 0.95
    assert min(ratios) >= 0.75
    assert max(ratios) <= 1.0 + 1e-12  # never above the optimum: the brute force is right


def test_same_input_same_output():
    rng = np.random.default_rng(5)
    op = SquaredDistanceMetric(rng.normal(size=(300, 10)))
    a, b = truncated_power_method(op, k=60), truncated_power_method(op, k=60)
    np.testing.assert_array_equal(a.vector, b.vector)
    assert a.iterations == b.iterations


@pytest.mark.parametrize("k", [0, 11])
def test_k_out_of_range_is_refused(k):
    with pytest.raises(ValueError, match="k should be"):
        truncated_power_method(np.ones((10, 10)), k=k)
