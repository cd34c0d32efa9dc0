"""The face prior (PCA of metrics, bandwidths, .npz files) and the mean-shift of eq. 5.5."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from shapemetric.errors import InvalidInputError
from shapemetric.face import FacePrior, build_prior, mean_shift, projection_metric
from shapemetric.face.meanshift import beautify_coefficients, shift_once
from shapemetric.face.prior import (
    FORMAT_KIND,
    adaptive_bandwidths,
    metric_to_vector,
    neighbour_count,
    vector_to_metric,
)
from tests.face.test_synthetic import make_faces


@pytest.fixture(scope="module")
def faces():
    return make_faces(150, seed=2)


@pytest.fixture(scope="module")
def prior(faces):
    return build_prior(faces, source="synthetic test faces")


def test_vectorisation_preserves_frobenius_distance():
    rng = np.random.default_rng(0)
    a, b = (x + x.T for x in rng.standard_normal((2, 68, 68)))
    va, vb = metric_to_vector(a), metric_to_vector(b)
    assert va.shape == (68 * 69 // 2,)
    assert np.linalg.norm(va - vb) == pytest.approx(np.linalg.norm(a - b, "fro"), rel=1e-13)
    np.testing.assert_allclose(vector_to_metric(va), a, atol=1e-13)


def test_pca_keeps_95_percent_and_is_minimal(prior, faces):
    assert prior.n_faces == 150 and prior.n_fixed == 2
    assert prior.explained_variance_ratio >= 0.95
    c = prior.n_components
    assert c >= 3
    assert prior.explained_variance[: c - 1].sum() / prior.total_variance < 0.95
    assert np.all(np.diff(prior.explained_variance) <= 0)
    np.testing.assert_allclose(prior.components @ prior.components.T, np.eye(c), atol=1e-12)
    # Slow obvious reference: a full SVD of the centred data (signs may differ).
    v = np.array([metric_to_vector(projection_metric(f)) for f in faces])
    _, s, vt = np.linalg.svd(v - v.mean(axis=0), full_matrices=False)
    np.testing.assert_allclose(prior.explained_variance, s[:c] ** 2 / 149, rtol=1e-9)
    np.testing.assert_allclose(np.abs(prior.components @ vt[:c].T), np.eye(c), atol=1e-8)
    assert prior.total_variance == pytest.approx((s**2).sum() / 149, rel=1e-12)


def test_pca_reconstructs_training_metrics(prior, faces):
    metrics = np.array([projection_metric(f) for f in faces])
    np.testing.assert_allclose(prior.project(metrics), prior.coefficients, atol=1e-12)
    recon = prior.reconstruct(prior.coefficients)
    residual = np.sum((recon - metrics) ** 2) / (149 * prior.total_variance)
    # The unexplained fraction is exactly what the dropped components carry, < 5 %.
    assert residual == pytest.approx(1 - prior.explained_variance_ratio, abs=1e-10)
    assert residual <= 0.05
    # Reconstructions are metrics of the prior's kind: symmetric, rows summing to 1.
    np.testing.assert_allclose(recon, np.swapaxes(recon, 1, 2), atol=0)
    np.testing.assert_allclose(recon.sum(axis=2), 1.0, atol=1e-12)


def test_bandwidths_are_knn_distances_in_optimised_space(prior):
    x = prior.coefficients[:, 2:]
    d = cdist(x, x)
    d.sort(axis=1)  # column 0 is each face itself
    for g, h in zip(prior.gammas, prior.bandwidths, strict=True):
        np.testing.assert_allclose(h, d[:, neighbour_count(g, 150)], rtol=1e-12)
    assert [neighbour_count(g, 1207) for g in prior.gammas] == [6, 12, 24, 48, 97]
    assert np.all(np.diff(prior.bandwidths, axis=0) >= 0)


def test_bandwidth_is_a_distance_so_mean_shift_commutes_with_scaling():
    """h_i scales like the coefficients: mean-shift of s * X from s * x0 ends at s * mode."""
    rng = np.random.default_rng(3)
    x = rng.standard_normal((200, 6))
    start = x[0] + 0.1
    mode = mean_shift(start, x, adaptive_bandwidths(x, [0.05])[0], tol=1e-10)
    for s in (1e-3, 50.0):
        scaled = mean_shift(s * start, s * x, adaptive_bandwidths(s * x, [0.05])[0], tol=1e-10)
        np.testing.assert_allclose(adaptive_bandwidths(s * x), s * adaptive_bandwidths(x))
        np.testing.assert_allclose(scaled.point, s * mode.point, rtol=1e-7, atol=1e-9 * s)
    # The squared distance of eq. 5.6 taken literally would not commute: its kernel widens
    # relative to the data as the data shrink (at s = 1e-3 it averages everything).
    h2 = adaptive_bandwidths(1e-3 * x, [0.05])[0] ** 2
    literal = mean_shift(1e-3 * start, 1e-3 * x, h2, tol=1e-10).point
    assert np.linalg.norm(literal - 1e-3 * mode.point) > 1e-5


def test_log_space_weights_match_naive_and_stay_finite():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((50, 3))
    h = rng.uniform(0.5, 2.0, 50)
    w = h**-3 * np.exp(-np.sum((x - 0.2) ** 2, axis=1) / (2 * h**2))
    np.testing.assert_allclose(shift_once(np.full(3, 0.2), x, h), w @ x / w.sum(), rtol=1e-12)
    big = rng.standard_normal((50, 60)) * 1e-25  # h^-60 ~ 1e1500: overflows if done naively
    out = shift_once(big[0], big, adaptive_bandwidths(big, [0.1])[0])
    assert np.all(np.isfinite(out))


def _cluster_prior(seed=5):
    rng = np.random.default_rng(seed)
    c, m = 6, 400
    means = np.zeros((2, c))
    means[0, 2:], means[1, 2:] = 5.0, -5.0
    coef = means[rng.integers(0, 2, m)] + 0.5 * rng.standard_normal((m, c))
    coef[:, :2] = 20 * rng.standard_normal((m, 2))  # wide pose/expression spread
    d = 68 * 69 // 2
    components = np.linalg.qr(rng.standard_normal((d, c)))[0].T
    prior = FacePrior(
        source="two clusters",
        n_landmarks=68,
        mean=np.zeros(d),
        components=components,
        coefficients=coef,
        explained_variance=np.var(coef, axis=0, ddof=1),
        total_variance=float(np.var(coef, axis=0, ddof=1).sum()),
        n_fixed=2,
        gammas=(0.005, 0.01, 0.02, 0.04, 0.08),
        bandwidths=adaptive_bandwidths(coef[:, 2:]),
    )
    return prior, coef, means


def test_mean_shift_moves_towards_nearby_cluster_and_keeps_leading_coefficients():
    prior, coef, means = _cluster_prior()
    start = np.array([7.0, -3.0, 3.5, 3.0, 4.0, 2.5])  # near cluster 0 (at +5)
    out, scales = beautify_coefficients(start, prior)
    assert np.array_equal(out[:2], start[:2])
    assert all(s.converged for s in scales) and len(scales) == 5
    members = coef[np.all(coef[:, 2:] > 0, axis=1), 2:]
    before = np.linalg.norm(start[2:] - members.mean(axis=0))
    after = np.linalg.norm(out[2:] - members.mean(axis=0))
    assert after < 0.25 * before
    assert np.linalg.norm(out[2:] - means[1, 2:]) > 15  # never pulled to the other cluster


def test_mode_is_a_fixed_point():
    prior, coef, _ = _cluster_prior()
    for h in prior.bandwidths:
        mode = mean_shift(coef[0, 2:], coef[:, 2:], h, tol=1e-10)
        assert mode.converged and mode.iterations < 500
        again = shift_once(mode.point, coef[:, 2:], h)
        assert np.linalg.norm(again - mode.point) < 1e-9 * np.median(h)
    # A centrally symmetric collection has its centre as a stationary point.
    x = np.random.default_rng(6).standard_normal((100, 4))
    sym = np.concatenate([x, -x])
    h = adaptive_bandwidths(sym, [0.1])[0]
    result = mean_shift(np.zeros(4), sym, h)
    assert result.iterations == 1 and np.abs(result.point).max() < 1e-12


def test_mean_shift_reports_non_convergence():
    x = np.random.default_rng(7).standard_normal((100, 3))
    result = mean_shift(x[0] + 1, x, adaptive_bandwidths(x, [0.5])[0], tol=1e-14, max_iter=2)
    assert not result.converged and result.iterations == 2 and result.last_step > 0


def test_save_load_round_trip(prior, tmp_path):
    path = tmp_path / "prior.npz"
    prior.save(path)
    back = FacePrior.load(path)
    assert back.source == "synthetic test faces" and back.gammas == prior.gammas
    for name in ("mean", "components", "coefficients", "explained_variance", "bandwidths"):
        assert np.array_equal(getattr(back, name), getattr(prior, name)), name
    assert back.total_variance == prior.total_variance and back.n_fixed == prior.n_fixed
    assert [p.name for p in tmp_path.iterdir()] == ["prior.npz"]  # no temporary left behind


def test_load_rejects_wrong_files(prior, tmp_path):
    good = tmp_path / "good.npz"
    prior.save(good)
    with np.load(good) as data:
        arrays = dict(data)
    np.savez(tmp_path / "kind.npz", **{**arrays, "kind": np.array("something.else")})
    np.savez(tmp_path / "version.npz", **{**arrays, "format_version": np.array(99)})
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    missing = {k: v for k, v in arrays.items() if k != "bandwidths"}
    np.savez(tmp_path / "missing.npz", **missing)
    (tmp_path / "text.npz").write_text("not a zip")
    cases = {
        "kind.npz": "something.else",
        "version.npz": "version 99",
        "other.npz": "not a face prior",
        "missing.npz": "bandwidths",
        "text.npz": "not a face prior",
        "absent.npz": "not found",
    }
    for name, message in cases.items():
        with pytest.raises(InvalidInputError, match=message):
            FacePrior.load(tmp_path / name)
    assert str(arrays["kind"]) == FORMAT_KIND


def test_build_prior_rejects(faces):
    bad = list(faces[:10])
    bad[3] = np.full((68, 2), 7.0)
    with pytest.raises(InvalidInputError, match="face 3: .*degenerate"):
        build_prior(bad, "x")
    with pytest.raises(InvalidInputError, match="face 1: expected 68"):
        build_prior([faces[0], faces[0][:60], faces[1], faces[2]], "x")
    with pytest.raises(InvalidInputError, match="at least 4 faces"):
        build_prior(faces[:3], "x")
    rng = np.random.default_rng(0)
    copies = [faces[0] @ rng.standard_normal((2, 2)) + 3 for _ in range(10)]
    with pytest.raises(InvalidInputError, match="affine copies"):
        build_prior(copies, "x")


def test_build_prior_is_deterministic(faces, prior):
    again = build_prior(faces, source="synthetic test faces")
    assert np.array_equal(again.components, prior.components)
    assert np.array_equal(again.bandwidths, prior.bandwidths)
