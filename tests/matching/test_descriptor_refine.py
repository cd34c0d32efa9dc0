"""The descriptor refinement of the final map: it leaves a right map alone, pulls a wrong one
onto what the descriptors say, is plain ZoomOut at weight zero, and weighs each term by how
badly the start map fits it."""

from __future__ import annotations

import numpy as np
import pytest

from shapemetric.matching.correspond import _unit_area
from shapemetric.matching.descriptor_refine import BALANCE, balanced_weight, descriptor_refine
from shapemetric.matching.embedding import mesh_embedding
from shapemetric.matching.zoomout import zoomout_sampled
from tests.shapes import make_bumpy_sphere


@pytest.fixture(scope="module")
def shape():
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)  # 642 vertices
    return _unit_area(mesh_embedding(vertices * [1.3, 1.0, 0.8], faces, m=30)), vertices


def _unit_rows(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def test_a_shape_against_itself_stays_itself_at_any_weight(shape):
    embedding, vertices = shape
    features = _unit_rows(np.random.default_rng(0).normal(size=(embedding.n, 8)))
    identity = np.arange(embedding.n)
    for weight in (0.0, 1.0, 10.0, None):
        refined = descriptor_refine(embedding, embedding, identity, features, features, weight)
        np.testing.assert_array_equal(refined, identity)


def test_descriptors_that_know_the_truth_pull_a_scrambled_map_onto_it(shape):
    """Each vertex's own random descriptor identifies it: a map with a tenth of its
    vertices sent elsewhere comes back to the identity."""
    embedding, _ = shape
    rng = np.random.default_rng(1)
    features = _unit_rows(rng.normal(size=(embedding.n, 16)))
    wrong = np.arange(embedding.n)
    moved = rng.choice(embedding.n, embedding.n // 10, replace=False)
    wrong[moved] = rng.permutation(moved)
    assert (wrong != np.arange(embedding.n)).sum() > 50
    refined = descriptor_refine(embedding, embedding, wrong, features, features, weight=10.0)
    np.testing.assert_array_equal(refined, np.arange(embedding.n))


def test_at_weight_zero_it_is_plain_zoomout_at_the_final_size(shape):
    embedding, _ = shape
    rng = np.random.default_rng(2)
    features = _unit_rows(rng.normal(size=(embedding.n, 4)))
    start = np.arange(embedding.n)
    start[rng.choice(embedding.n, 100, replace=False)] = rng.integers(0, embedding.n, 100)
    refined = descriptor_refine(embedding, embedding, start, features, features, 0.0, rounds=2)
    k = embedding.m
    expected = zoomout_sampled(embedding, embedding, start, k, k)
    expected = zoomout_sampled(embedding, embedding, expected, k, k)
    np.testing.assert_array_equal(refined, expected)


def test_the_weight_balances_the_residuals_of_the_start_map(shape):
    """Doubling every descriptor difference halves the weight; descriptors that agree
    everywhere get none; a right map's zero spectral residual gives none either."""
    embedding, _ = shape
    rng = np.random.default_rng(3)
    features = _unit_rows(rng.normal(size=(embedding.n, 8)))
    start = np.arange(embedding.n)
    start[rng.choice(embedding.n, 200, replace=False)] = rng.integers(0, embedding.n, 200)
    w = balanced_weight(embedding, embedding, start, features, features)
    assert w > 0
    w2 = balanced_weight(embedding, embedding, start, 2.0 * features, 2.0 * features)
    assert w2 == pytest.approx(w / 2.0, rel=1e-9)
    same = np.ones((embedding.n, 8)) / np.sqrt(8)
    assert balanced_weight(embedding, embedding, start, same, same) == 0.0
    identity = np.arange(embedding.n)
    assert balanced_weight(embedding, embedding, identity, features, features) < 1e-6
    # the formula, by hand, on the start map
    from shapemetric.matching.zoomout import fit_map

    C = fit_map(embedding, embedding, start, identity, embedding.m)
    mass = embedding.mass / embedding.mass.sum()
    spectral = mass @ ((embedding.basis[start] @ C.T - embedding.basis) ** 2).sum(axis=1)
    described = mass @ ((features[start] - features) ** 2).sum(axis=1)
    assert w == pytest.approx(np.sqrt(BALANCE * spectral / described), rel=1e-9)
