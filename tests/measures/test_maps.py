"""Saliency-map measures and interest-point evaluation: known answers."""

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.evaluate import (
    approximate_diameter,
    auc_blur_curve,
    detection_curve,
    euclidean_distance,
    gaussian_blur,
    ground_truth_points,
    lcc,
    nss,
)
from shapemetric.mesh.interpolate import gaussian_interpolate


def sphere_points(n: int, seed: int = 0) -> np.ndarray:
    """n points uniform on the unit sphere."""
    p = np.random.default_rng(seed).normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


@pytest.fixture(scope="module")
def sphere():
    points = sphere_points(3000)
    rng = np.random.default_rng(1)
    values = points[:, 2] + 0.5 * points[:, 0] ** 2 + 0.3 * rng.normal(size=len(points))
    return points, values


# --- LCC and NSS ---------------------------------------------------------------------------


def test_lcc_of_a_map_with_itself_is_one_and_with_its_negative_minus_one():
    a = np.random.default_rng(0).exponential(size=500)
    assert lcc(a, a) == pytest.approx(1.0, abs=1e-12)
    assert lcc(a, -a) == pytest.approx(-1.0, abs=1e-12)


def test_lcc_is_invariant_to_positive_affine_rescaling_and_equals_pearson():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=400), rng.normal(size=400)
    b = 0.6 * a + b
    r = lcc(a, b)
    assert r == pytest.approx(np.corrcoef(a, b)[0, 1], abs=1e-12)
    assert lcc(3.0 * a + 7.0, 0.01 * b - 2.0) == pytest.approx(r, abs=1e-12)
    assert lcc(-a, b) == pytest.approx(-r, abs=1e-12)


def test_nss_of_the_fixation_indicator_has_a_closed_form():
    # k of n fixated: z = (1 - p) / sqrt(p (1 - p)) at fixated points, p = k / n
    n, k = 1000, 50
    fixated = np.zeros(n, dtype=bool)
    fixated[np.random.default_rng(3).choice(n, k, replace=False)] = True
    score = nss(fixated.astype(float), fixated)
    assert score > 0
    assert score == pytest.approx(np.sqrt((n - k) / k), rel=1e-12)
    assert nss(-fixated.astype(float), fixated) == pytest.approx(-score, rel=1e-12)


def test_nss_of_a_random_map_is_near_zero_and_scale_free():
    rng = np.random.default_rng(4)
    values = rng.normal(size=20000)
    fixated = rng.uniform(size=20000) < 0.05
    assert abs(nss(values, fixated)) < 0.1
    assert nss(5 * values + 1, fixated) == pytest.approx(nss(values, fixated), rel=1e-12)


def test_a_constant_map_scores_chance_not_an_error():
    fixated = np.arange(10) < 3
    for constant in (np.zeros(10), np.full(10, 0.1)):
        assert lcc(constant, np.arange(10.0)) == 0.0
        assert nss(constant, fixated) == 0.0


@pytest.mark.parametrize(
    "call",
    [
        lambda: lcc([1.0, 2.0], [1.0, 2.0, 3.0]),
        lambda: lcc([1.0, np.nan], [1.0, 2.0]),
        lambda: nss(np.arange(4.0), np.zeros(4, dtype=bool)),
        lambda: nss(np.arange(4.0), np.array([1, 0, 0, 0])),
        lambda: nss(np.arange(4.0), np.ones(3, dtype=bool)),
    ],
)
def test_lcc_and_nss_reject_bad_input(call):
    with pytest.raises(InvalidInputError):
        call()


# --- Gaussian blur ---------------------------------------------------------------------------


def test_blur_at_scale_zero_is_a_copy(sphere):
    points, values = sphere
    out = gaussian_blur(points, values, 0.0)
    assert np.array_equal(out, values) and out is not values
    out[0] += 1
    assert values[0] != out[0]


def test_blur_of_a_constant_is_the_constant(sphere):
    points, _ = sphere
    for sigma in (0.05, 0.3, 1.0):
        out = gaussian_blur(points, np.full(len(points), 2.5), sigma, max_sources=500)
        assert np.allclose(out, 2.5, rtol=0, atol=1e-12)


def test_blur_equals_the_interpolation_filter_of_eq_3_2(sphere):
    points, values = sphere
    expected = gaussian_interpolate(points, values, points, 0.05)
    assert np.allclose(gaussian_blur(points, values, 0.05), expected, rtol=0, atol=1e-12)


def test_blur_preserves_the_mean_and_reduces_the_spread(sphere):
    points, values = sphere
    out = gaussian_blur(points, values, 0.1)
    assert out.mean() == pytest.approx(values.mean(), abs=0.02 * values.std())
    assert out.std() < values.std()


def test_pooled_blur_is_close_to_the_exact_blur(sphere):
    points, values = sphere
    exact = gaussian_blur(points, values, 0.5, max_sources=len(points))
    pooled = gaussian_blur(points, values, 0.5, max_sources=600)  # ~1690 within 3 sigma > 600
    assert not np.array_equal(pooled, exact)  # the approximation really ran
    assert np.abs(pooled - exact).max() < 0.02 * np.ptp(exact)
    assert lcc(pooled, exact) > 0.999
    np.testing.assert_array_equal(gaussian_blur(points, values, 0.5, max_sources=600), pooled)
    stacked = gaussian_blur(points, np.stack([values, 2 * values], axis=1), 0.5, max_sources=600)
    np.testing.assert_allclose(stacked, np.stack([pooled, 2 * pooled], axis=1))


@pytest.mark.parametrize(
    "call",
    [
        lambda p, v: gaussian_blur(p, v, -0.1),
        lambda p, v: gaussian_blur(p, v, np.nan),
        lambda p, v: gaussian_blur(p, v[:-1], 0.1),
        lambda p, v: gaussian_blur(p[:, :2], v, 0.1),
        lambda p, v: gaussian_blur(p, v, 0.1, max_sources=0),
    ],
)
def test_blur_rejects_bad_input(sphere, call):
    points, values = sphere
    with pytest.raises(InvalidInputError):
        call(points, values)


# --- AUC blur curve --------------------------------------------------------------------------


def test_blur_curve_of_perfect_reversed_and_random_maps(sphere):
    points, _ = sphere
    positives = points[:, 2] > 0.8  # a polar cap, 10 % of the points
    perfect = auc_blur_curve(points, positives.astype(float), positives)
    assert perfect.auc[0] == 1.0
    assert perfect.peak_auc == 1.0 and perfect.peak_scale == 0.0
    reversed_ = auc_blur_curve(points, -positives.astype(float), positives)
    assert reversed_.auc[0] == 0.0
    noise = np.random.default_rng(5).uniform(size=len(points))
    random = auc_blur_curve(points, noise, positives, scales=[0.0])
    assert random.auc[0] == pytest.approx(0.5, abs=0.05)


def test_blur_curve_scales_and_peak(sphere):
    points, _ = sphere
    positives = points[:, 2] > 0.8
    # the height above the cap's edge, spoiled by noise: blurring averages the noise out
    noisy = points[:, 2] + np.random.default_rng(6).normal(scale=1.0, size=len(points))
    curve = auc_blur_curve(points, noisy, positives, scales=np.linspace(0, 0.2, 5))
    assert curve.scales.tolist() == pytest.approx([0, 0.05, 0.1, 0.15, 0.2])
    assert curve.auc.shape == (5,)
    assert curve.peak_auc == curve.auc.max() and curve.peak_scale > 0
    assert curve.auc[0] < curve.peak_auc


@pytest.mark.parametrize(
    "positives",
    [np.zeros(3000, dtype=bool), np.ones(3000, dtype=bool), np.zeros(3000), np.zeros(10, bool)],
)
def test_blur_curve_rejects_bad_positives(sphere, positives):
    points, values = sphere
    with pytest.raises(InvalidInputError):
        auc_blur_curve(points, values, positives)


# --- interest points (Dutagaci et al. 2012) --------------------------------------------------


@pytest.fixture(scope="module")
def grid():
    """A flat 40 x 40 grid of spacing 1 (Euclidean = grid distance along rows)."""
    x, y = np.meshgrid(np.arange(40.0), np.arange(40.0))
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])


def vertex(x: int, y: int) -> int:
    return 40 * y + x


def test_ground_truth_needs_enough_subjects_and_merges_nearby_marks(grid):
    subjects = [
        [vertex(10, 10), vertex(30, 30)],
        [vertex(11, 10), vertex(30, 31)],
        [vertex(10, 11)],
        [vertex(2, 35)],  # marked by one subject only
    ]
    truth = ground_truth_points(grid, subjects, radius=2.0, min_subjects=2)
    assert sorted(truth.vertices.tolist()) == sorted([vertex(10, 10), vertex(30, 30)])
    assert dict(zip(truth.vertices.tolist(), truth.subjects.tolist(), strict=True)) == {
        vertex(10, 10): 3,  # the medoid of the three marks around (10, 10)
        vertex(30, 30): 2,
    }
    strict = ground_truth_points(grid, subjects, radius=2.0, min_subjects=3)
    assert strict.vertices.tolist() == [vertex(10, 10)]
    loose = ground_truth_points(grid, subjects, radius=2.0, min_subjects=1)
    assert vertex(2, 35) in loose.vertices.tolist() and len(loose.vertices) == 3


def test_marks_of_one_subject_count_once(grid):
    subjects = [[vertex(5, 5), vertex(5, 6), vertex(6, 5)], [vertex(20, 20)]]
    truth = ground_truth_points(grid, subjects, radius=2.0, min_subjects=2)
    assert truth.vertices.size == 0


def test_ground_truth_points_are_distinct_marks_each_with_enough_subjects(grid):
    rng = np.random.default_rng(7)
    subjects = [rng.choice(grid.shape[0], 30, replace=False) for _ in range(8)]
    truth = ground_truth_points(grid, subjects, radius=4.0, min_subjects=3)
    assert truth.vertices.size > 1
    assert len(set(truth.vertices.tolist())) == truth.vertices.size
    assert set(truth.vertices.tolist()) <= set(np.concatenate(subjects).tolist())
    assert np.all(truth.subjects >= 3) and np.all(np.diff(truth.subjects) <= 0)
    # every mark is merged into at most one point: votes never exceed the marks
    assert truth.subjects.sum() <= sum(len(s) for s in subjects)


def test_f_measure_of_exact_points_is_one_at_every_threshold(grid):
    truth = np.array([vertex(3, 3), vertex(20, 5), vertex(35, 30)])
    thresholds = np.linspace(0.0, 5.0, 11)
    for matching in ("greedy", "maximum"):
        curve = detection_curve(grid, truth, truth, thresholds, matching=matching)
        assert np.all(curve.f_measure == 1.0)
        assert np.all(curve.recall == 1.0) and np.all(curve.precision == 1.0)


def test_points_far_away_score_zero(grid):
    truth = [vertex(0, 0), vertex(1, 0)]
    far = [vertex(39, 39), vertex(38, 39), vertex(39, 38)]
    curve = detection_curve(grid, far, truth, [0.0, 1.0, 10.0])
    assert np.all(curve.f_measure == 0) and np.all(curve.recall == 0)
    assert np.all(curve.precision == 0)


def test_recall_and_precision_grow_with_the_threshold(grid):
    rng = np.random.default_rng(8)
    truth = rng.choice(grid.shape[0], 25, replace=False)
    detected = rng.choice(grid.shape[0], 60, replace=False)
    thresholds = np.linspace(0, 12, 25)
    greedy = detection_curve(grid, detected, truth, thresholds)
    best = detection_curve(grid, detected, truth, thresholds, matching="maximum")
    for curve in (greedy, best):
        assert np.all(np.diff(curve.recall) >= 0) and np.all(np.diff(curve.precision) >= 0)
        assert curve.recall[-1] == 1.0  # every truth point has a detection within 12
        assert np.all(curve.matched <= min(25, 60))
    assert np.all(best.matched >= greedy.matched)
    assert greedy.n_ground_truth == 25 and greedy.n_detected == 60


def test_matching_is_one_to_one(grid):
    # one detection between two truth points matches only one of them
    truth = [vertex(10, 10), vertex(12, 10)]
    curve = detection_curve(grid, [vertex(11, 10)], truth, [1.0])
    assert curve.matched.tolist() == [1]
    assert curve.recall[0] == 0.5 and curve.precision[0] == 1.0
    assert curve.f_measure[0] == pytest.approx(2 / 3)


def test_the_euclidean_default_gives_straight_line_distances(grid):
    d = euclidean_distance(grid)(np.array([vertex(0, 0), vertex(3, 4)]))
    assert d.shape == (2, grid.shape[0])
    assert d[0, vertex(3, 4)] == pytest.approx(5.0) and d[1, vertex(3, 4)] == 0.0


def test_a_geodesic_distance_callable_is_used():
    # points on the unit circle: geodesic (arc) distance > chord distance
    angle = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    circle = np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])

    def arc(sources):
        diff = np.abs(angle[sources][:, None] - angle[None, :])
        return np.minimum(diff, 2 * np.pi - diff)

    truth, detected = [0], [180]  # opposite points: chord 2, arc pi
    assert detection_curve(circle, detected, truth, [2.5]).recall[0] == 1.0
    assert detection_curve(circle, detected, truth, [2.5], distance=arc).recall[0] == 0.0
    assert approximate_diameter(circle) == pytest.approx(2.0, abs=1e-3)
    assert approximate_diameter(circle, distance=arc) == pytest.approx(np.pi, abs=1e-2)


@pytest.mark.parametrize(
    "call",
    [
        lambda g: detection_curve(g, [0], [], [1.0]),
        lambda g: detection_curve(g, [0], [g.shape[0]], [1.0]),
        lambda g: detection_curve(g, [-1], [0], [1.0]),
        lambda g: detection_curve(g, [0], [0], [-1.0]),
        lambda g: detection_curve(g, [0], [0], [1.0], matching="best"),
        lambda g: detection_curve(g, [0], [0], [1.0], distance=lambda s: np.zeros((1, 3))),
        lambda g: ground_truth_points(g, [[0.5]], radius=1.0, min_subjects=1),
        lambda g: ground_truth_points(g, [[0]], radius=-1.0, min_subjects=1),
        lambda g: ground_truth_points(g, [[0]], radius=1.0, min_subjects=0),
    ],
)
def test_interest_point_evaluation_rejects_bad_input(grid, call):
    with pytest.raises(InvalidInputError):
        call(grid)


def test_no_detection_scores_zero(grid):
    curve = detection_curve(grid, [], [vertex(1, 1)], [0.0, 3.0])
    assert curve.n_detected == 0 and np.all(curve.f_measure == 0) and np.all(curve.precision == 0)


def test_curves_of_several_maps_equal_one_curve_per_map():
    from shapemetric.evaluate import auc_blur_curve, auc_blur_curves

    rng = np.random.default_rng(42)
    points = rng.normal(size=(1500, 3))
    points /= np.linalg.norm(points, axis=1)[:, None]
    positives = points[:, 2] > 0.8
    maps = np.stack([points[:, 2], rng.uniform(size=1500), -points[:, 0]], axis=1)
    scales = (0.0, 0.05, 0.3)
    together = auc_blur_curves(points, maps, positives, scales, max_sources=500)
    for column, curve in zip(maps.T, together, strict=True):
        alone = auc_blur_curve(points, column, positives, scales, max_sources=500)
        np.testing.assert_allclose(curve.auc, alone.auc, atol=1e-12)
        assert curve.peak_scale == alone.peak_scale
