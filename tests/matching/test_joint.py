"""Joint refinement of a map in two pairs of embeddings (matching.joint)."""

from __future__ import annotations

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.matching.correspond import match
from shapemetric.matching.embedding import Embedding, mesh_embedding
from shapemetric.matching.joint import joint_refine
from shapemetric.matching.zoomout import zoomout
from tests.shapes import make_bumpy_sphere, random_rotation

#: these tests exercise the matcher's intrinsic engine on purpose
pytestmark = pytest.mark.filterwarnings(
    "ignore::shapemetric.matching.correspond.IntrinsicMatchWarning"
)


@pytest.fixture(scope="module")
def pair():
    """A bumpy sphere and a rotated, vertex-permuted copy (new vertex j = old perm[j]), with
    a second embedding each: the first 12 eigenvectors of the other's ordering, i.e. any
    second basis on the same vertices, carried by the same permutation."""
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    rng = np.random.default_rng(7)
    perm = rng.permutation(len(vertices))
    moved = (vertices @ random_rotation(4).T)[perm]
    new_faces = np.argsort(perm)[faces]
    source, target = mesh_embedding(vertices, faces), mesh_embedding(moved, new_faces)
    extra = mesh_embedding(vertices, faces, m=12)
    mixed = extra.basis @ rng.normal(size=(12, 12))  # another basis of the same space
    q, _ = np.linalg.qr(np.sqrt(extra.mass)[:, None] * mixed)  # orthonormal in the mass
    second = Embedding(q / np.sqrt(extra.mass)[:, None], extra.eigenvalues, extra.mass)
    carried = Embedding(second.basis[perm], second.eigenvalues, target.mass)
    return source, target, second, carried, perm


def _perturbed(perm: np.ndarray, seed: int) -> np.ndarray:
    """The true map with about 30 % of its entries replaced by random vertices."""
    rng = np.random.default_rng(seed)
    start = perm.copy()
    wrong = rng.random(len(start)) < 0.3
    start[wrong] = rng.integers(0, len(perm), wrong.sum())
    return start


def test_weight_zero_is_zoomout_at_a_fixed_size(pair):
    source, target, second, carried, perm = pair
    start = _perturbed(perm, 0)
    one_round = joint_refine(source, target, start, second, carried, weight=0.0, rounds=1)
    assert np.array_equal(one_round, zoomout(source, target, start, source.m, source.m))


def test_a_perturbed_true_map_is_recovered_with_both_pairs(pair):
    source, target, second, carried, perm = pair
    start = _perturbed(perm, 1)
    for weight in (0.5, 1.0, 2.0):
        assert (joint_refine(source, target, start, second, carried, weight) == perm).all()


def test_the_second_pair_decides_where_the_first_cannot(pair):
    """Two vertices with one row of the first basis are told apart by the second only."""
    source, *_ = pair
    basis = source.basis.copy()
    basis[1] = basis[0]  # vertices 0 and 1 look alike to the first embedding
    alike = Embedding(basis, source.eigenvalues, source.mass)
    root = np.sqrt(source.mass)[:, None]
    q, _ = np.linalg.qr(root * np.random.default_rng(2).normal(size=(source.n, 3)))
    second = Embedding(q / root, np.ones(3), source.mass)  # orthonormal in the same mass
    start = np.arange(source.n)
    start[[0, 1]] = [1, 0]  # swapped: as good as the truth in the first embedding
    fixed = joint_refine(alike, alike, start, second, second, weight=1.0)
    assert fixed[0] == 0 and fixed[1] == 1
    alone = joint_refine(alike, alike, start, second, second, weight=0.0)
    assert alone[0] == alone[1]  # a tie: both go to one of the two


def test_match_with_second_embeddings_refines_the_spectral_map(pair):
    source, target, second, carried, perm = pair
    assert (match(source, target, source_extra=second, target_extra=carried) == perm).all()
    assert (
        match(source, source, source_extra=second, target_extra=second) == np.arange(source.n)
    ).all()


def test_joint_refine_bad_input_one_line(pair):
    source, target, second, carried, perm = pair
    cases = [
        (
            dict(
                source_extra=carried.truncated(3),
                target_extra=Embedding(carried.basis[:10], carried.eigenvalues, carried.mass[:10]),
            ),
            "vertices of the first",
        ),
        (dict(weight=-1.0), "weight"),
        (dict(weight=float("nan")), "weight"),
        (dict(rounds=0), "rounds"),
        (dict(rounds=1.5), "rounds"),
        (dict(weight=None), "weight"),
        (dict(weight="1"), "weight"),
        (
            dict(target_extra=Embedding(carried.basis, carried.eigenvalues, 2 * carried.mass)),
            "inner product",
        ),
        (dict(p2p=perm[:5]), "source vertex ids"),
        (dict(p2p=perm + source.n), "source vertex ids"),
    ]
    for changes, words in cases:
        kwargs = dict(
            source=source, target=target, p2p=perm, source_extra=second, target_extra=carried
        )
        kwargs.update(changes)
        with pytest.raises(InvalidInputError, match=words) as caught:
            joint_refine(**kwargs)
        assert "\n" not in str(caught.value)
    with pytest.raises(InvalidInputError, match="both shapes or for neither"):
        match(source, target, source_extra=second)
    with pytest.raises(InvalidInputError, match="weight"):  # before any matching is done
        match(source, target, source_extra=second, target_extra=carried, extra_weight=None)


def test_match_refines_jointly_at_its_final_size(pair):
    source, target, second, carried, perm = pair
    spectral = match(source, target, k_final=10)
    expected = joint_refine(
        source.truncated(10), target.truncated(10), spectral, second, carried, weight=1.0
    )
    got = match(source, target, k_final=10, source_extra=second, target_extra=carried)
    assert np.array_equal(got, expected)
