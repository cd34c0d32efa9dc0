"""Written bodies stand on the floor: lowest point at height 0, origin between the feet."""

import numpy as np
import pytest

from shapemetric.human.export import FEET_HEIGHT, floor_offset


def _figure(lift_left: float = 0.0):
    """Two 'feet' (boxes of points) under a 'body', z up, off the origin."""
    rng = np.random.default_rng(0)
    left = rng.uniform([0.05, -0.1, 0.0], [0.15, 0.1, 0.05], (200, 3)) + [0, 0, lift_left]
    right = rng.uniform([-0.15, -0.1, 0.0], [-0.05, 0.1, 0.05], (200, 3))
    body = rng.uniform([-0.2, -0.1, 0.3], [0.2, 0.1, 1.7], (2000, 3))
    return np.r_[left, right, body] + [3.0, -2.0, 0.8]


def test_a_standing_body_is_put_on_the_floor_between_its_feet():
    points = _figure()
    moved = points + floor_offset(points)
    assert moved[:, 2].min() == pytest.approx(0.0)
    assert moved[:400, :2].mean(0) == pytest.approx([0.0, 0.0], abs=0.01)


def test_a_raised_foot_leaves_the_body_on_its_lowest_foot():
    points = _figure(lift_left=0.3 + FEET_HEIGHT)
    moved = points + floor_offset(points)
    assert moved[:, 2].min() == pytest.approx(0.0)
    assert moved[200:400, 2].min() == pytest.approx(0.0)  # the right foot is on the floor
    assert np.abs(moved[200:400, :2].mean(0)).max() < 0.02  # and under the origin


def test_the_offset_of_a_body_on_the_floor_is_zero():
    points = _figure()
    points = points + floor_offset(points)
    assert np.allclose(floor_offset(points), 0.0, atol=1e-9)


def test_sampled_rest_bodies_are_written_on_the_floor(tmp_path):
    pytest.importorskip("torch")
    import trimesh

    from shapemetric.human import load_prior, write_samples

    write_samples(tmp_path / "s", load_prior(), 2, seed=1)
    for path in sorted((tmp_path / "s" / "bodies").glob("*.ply")):
        vertices = trimesh.load(path, process=False).vertices
        assert vertices[:, 2].min() == pytest.approx(0.0, abs=1e-5)
        assert abs(vertices[:, 0].mean()) < 0.1 and abs(vertices[:, 1].mean()) < 0.2
