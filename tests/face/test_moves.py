"""Rigid groups and dense contours (`shapemetric.face.moves`)."""

import numpy as np
import pytest

from shapemetric.face.moves import GROUPS, MAX_STRETCH, dense_points, group_moves
from tests.face.test_synthetic import random_affine, template


def _closed_mouth(unit=None):
    """A template face (pixels) whose inner lips meet: points 61-63 on 67-65."""
    face = template() if unit is None else unit
    face[60:68, 1] = face[60:68, 1].mean()
    face[[61, 62, 63]] = face[[67, 66, 65]]
    return face * 100 + 300


def test_an_affine_move_of_a_group_is_kept_exactly():
    rng = np.random.default_rng(0)
    before = template() * 100 + 300
    a, t = random_affine(rng, scale=1.0)
    u, s, vt = np.linalg.svd(a)
    a = u @ np.diag([1.0, 1.04]) @ vt  # stretch ratio 1.04, under MAX_STRETCH
    after = before @ a.T + t
    assert np.allclose(group_moves(before, after), after)


def test_groups_keep_their_shape_and_a_closed_mouth_stays_closed():
    rng = np.random.default_rng(1)
    before = _closed_mouth()
    after = before + rng.normal(0.0, 6.0, before.shape)  # every point its own way
    out = group_moves(before, after)
    assert np.array_equal(out[[61, 62, 63]], out[[67, 66, 65]])  # the lips still meet
    others = np.setdiff1d(np.arange(68), np.concatenate([list(g) for g in GROUPS.values()]))
    assert np.array_equal(out[others], after[others])
    for indices in GROUPS.values():
        idx = list(indices)
        # the group's image is an affine image of its points, stretch ratio within the limit
        x = np.column_stack([before[idx], np.ones(len(idx))])
        coef, *_ = np.linalg.lstsq(x, out[idx], rcond=None)
        assert np.allclose(x @ coef, out[idx], atol=1e-9)
        s = np.linalg.svd(coef[:2].T, compute_uv=False)
        assert s[0] / s[1] <= MAX_STRETCH + 1e-9


def test_a_mirrored_group_is_not_mirrored():
    before = template() * 100 + 300
    after = before.copy()
    mouth = list(GROUPS["mouth"])
    centre = before[mouth].mean(axis=0)
    after[mouth, 0] = 2 * centre[0] - before[mouth, 0]  # the mouth flipped left to right
    out = group_moves(before, after)
    x = np.column_stack([before[mouth], np.ones(len(mouth))])
    coef, *_ = np.linalg.lstsq(x, out[mouth], rcond=None)
    assert np.linalg.det(coef[:2]) > 0


def test_dense_points_follow_the_curves_and_are_linear():
    face = template() * 100 + 300
    dense = dense_points(face, per_segment=2)
    segments = 16 + 4 + 4 + 3 + 4 + 6 + 6 + 12 + 8
    assert dense.shape == (2 * segments, 2)
    # linear in the landmarks: the points of a move are the move of the points
    other = face + np.random.default_rng(2).normal(0, 5, face.shape)
    assert np.allclose(dense_points(other) - dense_points(face), dense_points(other - face))
    # on evenly spaced points of a straight line, the points fall on the line, evenly
    line = face.copy()
    line[27:31] = np.column_stack([np.full(4, 10.0), [0.0, 3.0, 6.0, 9.0]])
    bridge = dense_points(line)[2 * (16 + 8) : 2 * (16 + 8 + 3)]
    assert np.allclose(bridge, np.column_stack([np.full(6, 10.0), [1, 2, 4, 5, 7, 8]]))


def test_dense_points_reject_other_layouts():
    with pytest.raises(ValueError):
        dense_points(np.zeros((5, 2)))
