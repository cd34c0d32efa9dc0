"""The matcher's operators over a seeded subset of a large mesh's elements: exact below the
limit, the whole area kept, and close to the operators over every element above it."""

from __future__ import annotations

import numpy as np
import pytest

from shapemetric.matching import quadrature
from shapemetric.matching.embedding import mesh_embedding
from shapemetric.matching.functional_maps import multiplication_operators
from shapemetric.matching.orientation import orientation_operators, surface
from shapemetric.matching.quadrature import quadrature_subset
from tests.shapes import make_bumpy_sphere


@pytest.fixture(scope="module")
def shape():
    vertices, faces, _ = make_bumpy_sphere(subdivisions=5)  # 10,242 vertices, 20,480 faces
    vertices = vertices * [1.3, 1.0, 0.8]
    embedding = mesh_embedding(vertices, faces, m=10)
    functions = np.c_[vertices, vertices[:, 0] * vertices[:, 1], np.sin(3 * vertices[:, 2])]
    return vertices, faces, embedding, functions


def test_below_the_limit_every_element_is_used_as_it_is():
    areas = np.random.default_rng(1).random(50)
    chosen, kept = quadrature_subset(areas, limit=50)
    np.testing.assert_array_equal(chosen, np.arange(50))
    np.testing.assert_array_equal(kept, areas)


def test_above_the_limit_a_seeded_subset_keeps_the_whole_area():
    areas = np.random.default_rng(2).random(1000)
    chosen, kept = quadrature_subset(areas, limit=100)
    again, _ = quadrature_subset(areas, limit=100)
    assert len(np.unique(chosen)) == 100 and np.all(np.diff(chosen) > 0)
    np.testing.assert_array_equal(chosen, again)
    assert kept.sum() == pytest.approx(areas.sum(), rel=1e-12)
    # one element from each run of ten, drawn in proportion to its area
    np.testing.assert_array_equal(chosen // 10, np.arange(100))
    np.testing.assert_allclose(kept, areas.reshape(100, 10).sum(axis=1))


def test_the_sampled_sum_is_unbiased(monkeypatch):
    areas = np.random.default_rng(3).random(60)
    values = np.random.default_rng(4).normal(size=60)
    estimates = []
    for seed in range(400):
        monkeypatch.setattr(quadrature, "QUADRATURE_SEED", seed)
        chosen, weights = quadrature_subset(areas, limit=6)
        estimates.append(weights @ values[chosen])
    spread = np.std(estimates) / np.sqrt(len(estimates))
    assert abs(np.mean(estimates) - areas @ values) < 4 * spread


def _relative(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def test_the_sampled_operators_are_close_to_the_operators_over_every_element(shape, monkeypatch):
    vertices, faces, embedding, functions = shape
    oriented = surface(vertices, faces)
    whole = orientation_operators(oriented, embedding.basis, functions)
    products = multiplication_operators(embedding, functions, 10)
    monkeypatch.setattr(quadrature, "QUADRATURE_LIMIT", 4000)  # a fifth of the faces
    sampled = orientation_operators(oriented, embedding.basis, functions)
    sampled_products = multiplication_operators(embedding, functions, 10)
    assert _relative(sampled, whole) < 0.03
    assert _relative(sampled_products, products) < 0.03
    # and not equal: the subset is in use
    assert _relative(sampled, whole) > 1e-6
