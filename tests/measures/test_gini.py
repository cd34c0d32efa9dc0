"""Measures with known answers."""

import numpy as np
import pytest

from shapemetric.evaluate import gini_index, lorenz_curve, roc_auc


def test_gini_of_uniform_is_zero_and_of_one_hot_is_nearly_one():
    assert gini_index(np.ones(1000)) == pytest.approx(0.0, abs=1e-12)
    one_hot = np.zeros(1000)
    one_hot[17] = 3.0
    assert gini_index(one_hot) == pytest.approx(1.0 - 1.0 / 1000)


def test_gini_of_a_linear_ramp():
    # values 1..n: Gini = (n - 1) / (3 n) for the trapezoid Lorenz area
    n = 500
    assert gini_index(np.arange(1, n + 1)) == pytest.approx((n - 1) / (3 * n), rel=1e-9)


def test_gini_is_scale_and_order_invariant():
    rng = np.random.default_rng(0)
    v = rng.exponential(size=300)
    assert gini_index(7 * v) == pytest.approx(gini_index(v))
    assert gini_index(rng.permutation(v)) == pytest.approx(gini_index(v))


def test_lorenz_curve_runs_from_origin_to_one_and_is_convex():
    fraction, share = lorenz_curve(np.random.default_rng(1).uniform(size=100))
    assert (fraction[0], share[0], fraction[-1], share[-1]) == (0.0, 0.0, 1.0, pytest.approx(1.0))
    assert np.all(np.diff(share, 2) >= -1e-12)


@pytest.mark.parametrize("bad", [[], [1.0, -1.0], [0.0, 0.0], [np.nan, 1.0]])
def test_lorenz_rejects_bad_maps(bad):
    with pytest.raises(ValueError):
        lorenz_curve(bad)


def test_auc_known_answers():
    labels = np.arange(100) >= 90
    scores = np.arange(100, dtype=float)
    assert roc_auc(scores, labels) == 1.0
    assert roc_auc(-scores, labels) == 0.0
    assert roc_auc(np.ones(100), labels) == 0.5
    random = np.random.default_rng(2).uniform(size=20000)
    assert roc_auc(random, np.random.default_rng(3).uniform(size=20000) > 0.9) == pytest.approx(
        0.5, abs=0.02
    )
