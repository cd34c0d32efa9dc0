"""Landmark reshaping (eq. 5.9), beautification, shape transfer and averaging."""

from pathlib import Path

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.face import (
    average_shape,
    beautify_landmarks,
    beautify_metric,
    build_prior,
    part_indices,
    part_weights,
    projection_metric,
    read_pts,
    reshape_landmarks,
    transfer_shape,
)
from tests.face.test_synthetic import make_faces, random_affine

FACES_300W = Path("/work/shared/data/faces/300w_prior")


@pytest.fixture(scope="module")
def faces():
    return make_faces(150, seed=8)


@pytest.fixture(scope="module")
def prior(faces):
    return build_prior(faces, source="synthetic")


@pytest.fixture(scope="module")
def outlier():
    return make_faces(1, seed=9, centre=[1.15, 0.9, 1.2, 0.9, 1.15, 1.1, 0.9])[0]


def test_weight_zero_returns_input_exactly(prior, outlier):
    m_star = beautify_metric(outlier, prior).metric_star
    assert np.array_equal(reshape_landmarks(outlier, m_star, np.zeros(68)), outlier)
    w = part_weights({"jawline": 0, "nose": 0})
    out = reshape_landmarks(outlier, m_star, w)
    fixed = np.concatenate([part_indices("jawline"), part_indices("nose")])
    assert np.array_equal(out[fixed], outlier[fixed])
    assert np.abs(out - outlier).max() > 1e-3


def test_weight_one_with_own_metric_returns_input(outlier):
    out = reshape_landmarks(outlier, projection_metric(outlier), np.ones(68))
    np.testing.assert_allclose(out, outlier, rtol=0, atol=1e-9)


def test_uniform_weights_match_literal_eq_5_9(prior, outlier):
    m = projection_metric(outlier)
    m_star = beautify_metric(outlier, prior).metric_star
    p = np.column_stack([outlier, np.ones(68)])
    for c in (1.0, 0.6):
        w = np.full(68, c)
        big_w = np.outer(w, w)
        literal = ((1 - big_w) * m + big_w * m_star) @ p
        np.testing.assert_allclose(literal[:, 2], 1.0, atol=1e-12)  # homogeneous stays 1
        np.testing.assert_allclose(reshape_landmarks(outlier, m_star, w), literal[:, :2], atol=1e-9)


def test_part_weights_divide_by_homogeneous_coordinate(prior, outlier):
    """With part weights the literal coordinate drifts; dividing keeps affine equivariance."""
    w = part_weights({"jawline": 0.2, "eyes": 0.7})
    m_star = beautify_metric(outlier, prior).metric_star
    m = projection_metric(outlier)
    p = np.column_stack([outlier, np.ones(68)])
    big_w = np.outer(w, w)
    literal = ((1 - big_w) * m + big_w * m_star) @ p
    assert np.abs(literal[:, 2] - 1).max() > 1e-8  # it does drift
    np.testing.assert_allclose(
        reshape_landmarks(outlier, m_star, w), literal[:, :2] / literal[:, 2:], atol=1e-9
    )
    a, t = random_affine(np.random.default_rng(1), scale=3.0)
    moved = outlier @ a.T + t
    np.testing.assert_allclose(
        beautify_landmarks(moved, prior, w),
        beautify_landmarks(outlier, prior, w) @ a.T + t,
        atol=1e-6,
    )


def test_beautification_moves_towards_the_collection(prior, outlier):
    result = beautify_metric(outlier, prior)
    assert result.converged
    assert np.array_equal(result.coefficients_star[:2], result.coefficients[:2])
    # The thesis' reconstruction plus the input's PCA residual.
    residual = result.metric - prior.reconstruct(result.coefficients)
    np.testing.assert_allclose(
        result.metric_star, prior.reconstruct(result.coefficients_star) + residual, atol=1e-12
    )
    density_before = np.linalg.norm(prior.coefficients[:, 2:] - result.coefficients[2:], axis=1)
    density_after = np.linalg.norm(prior.coefficients[:, 2:] - result.coefficients_star[2:], axis=1)
    assert np.sort(density_after)[:10].mean() < np.sort(density_before)[:10].mean()
    out = beautify_landmarks(outlier, prior)
    new_coefficients = prior.project(projection_metric(out))
    assert np.linalg.norm(new_coefficients[2:] - result.coefficients_star[2:]) < np.linalg.norm(
        result.coefficients[2:] - result.coefficients_star[2:]
    )


def test_same_input_same_output_and_input_untouched(prior, outlier):
    before = outlier.copy()
    a = beautify_landmarks(outlier, prior)
    b = beautify_landmarks(outlier, prior)
    assert np.array_equal(a, b)
    assert np.array_equal(outlier, before)


def test_transfer_onto_itself_changes_nothing(prior, faces):
    assert np.array_equal(transfer_shape(faces[0], faces[0], prior), faces[0])
    # The same face under another affine map has the same metric, hence the same shape.
    a, t = random_affine(np.random.default_rng(2))
    np.testing.assert_allclose(
        transfer_shape(faces[0], faces[0] @ a.T + t, prior), faces[0], atol=1e-6
    )


def test_transfer_takes_the_source_coefficients(prior, faces):
    out = transfer_shape(faces[0], faces[1], prior)
    lam_out = prior.project(projection_metric(out))
    lam_src = prior.project(projection_metric(faces[1]))
    lam_tgt = prior.project(projection_metric(faces[0]))
    assert np.linalg.norm(lam_out[2:] - lam_src[2:]) < 0.2 * np.linalg.norm(
        lam_tgt[2:] - lam_src[2:]
    )
    np.testing.assert_allclose(average_shape(faces[0], [faces[1]], prior), out, atol=1e-12)
    mean_out = average_shape(faces[0], faces[1:40], prior)
    lam_mean = prior.project(projection_metric(mean_out))
    target_mean = np.mean([prior.project(projection_metric(f))[2:] for f in faces[1:40]], axis=0)
    assert np.linalg.norm(lam_mean[2:] - target_mean) < 0.2 * np.linalg.norm(
        lam_tgt[2:] - target_mean
    )


@pytest.mark.parametrize(
    ("metric", "weights", "message"),
    [
        (2 * np.eye(68), None, "sum to 1"),
        (np.full((68, 68), 1 / 68) + np.triu(np.full((68, 68), 1e-3), 1), None, "symmetric"),
        (np.full((67, 67), 1 / 67), None, "shape"),
        (None, np.full(68, 1.5), r"\[0, 1\]"),
        (None, np.ones(60), "shape"),
    ],
)
def test_reshape_rejects(outlier, metric, weights, message):
    metric = projection_metric(outlier) if metric is None else metric
    with pytest.raises(InvalidInputError, match=message):
        reshape_landmarks(outlier, metric, weights)


@pytest.mark.skipif(not FACES_300W.is_dir(), reason=f"300-W landmark folder {FACES_300W} absent")
def test_300w_prior_is_compact_and_beautification_is_small():
    files = sorted(FACES_300W.rglob("*.pts"))
    assert len(files) > 300
    prior = build_prior([read_pts(f) for f in files[:300]], source="300-W, first 300 files")
    assert 3 <= prior.n_components <= 30
    held_out = read_pts(files[300])
    result = beautify_metric(held_out, prior)
    assert result.converged
    out = reshape_landmarks(held_out, result.metric_star)
    size = np.linalg.norm(np.ptp(held_out, axis=0))  # bounding-box diagonal, pixels
    shift = np.linalg.norm(out - held_out, axis=1) / size
    assert 1e-4 < shift.mean() < 0.05 and shift.max() < 0.15
