"""Point-to-surface distances against the obvious reference: every triangle measured
(trimesh's closest point on each), for points near, on and far from the surface."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shapemetric import load_shape
from shapemetric.data import BUNNY
from shapemetric.errors import InvalidInputError
from shapemetric.mesh.closest import point_surface_distances


def reference(points, vertices, faces):
    triangles = vertices[faces]
    out = []
    for p in points:
        nearest = trimesh.triangles.closest_point(triangles, np.repeat(p[None], len(faces), 0))
        out.append(np.sqrt(((nearest - p) ** 2).sum(axis=1).min()))
    return np.array(out)


def test_distances_match_every_triangle_measured():
    shape = load_shape(BUNNY)
    rng = np.random.default_rng(0)
    scale = np.ptp(shape.vertices, axis=0).max()
    near = shape.vertices[rng.integers(0, len(shape.vertices), 150)]
    points = np.concatenate(
        [
            near + rng.normal(0, 0.02 * scale, near.shape),
            near,  # on the surface
            rng.normal(0, 2 * scale, (20, 3)),  # far away
        ]
    )
    found = point_surface_distances(points, shape.vertices, shape.faces)
    np.testing.assert_allclose(found, reference(points, shape.vertices, shape.faces), atol=1e-12)
    assert np.all(found[150:300] < 1e-12)


def test_a_few_large_triangles_and_a_degenerate_one():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 2, 2]], float)
    faces = np.array([[0, 1, 2], [0, 1, 3], [4, 4, 4], [0, 2, 3]])
    points = np.random.default_rng(1).uniform(-1, 3, (200, 3))
    found = point_surface_distances(points, vertices, faces)
    np.testing.assert_allclose(found, reference(points, vertices, faces), atol=1e-12)


def test_bad_arrays_are_refused():
    with pytest.raises(InvalidInputError, match="points"):
        point_surface_distances(np.zeros((3, 2)), np.zeros((3, 3)), [[0, 1, 2]])
    with pytest.raises(InvalidInputError, match="index"):
        point_surface_distances(np.zeros((3, 3)), np.zeros((3, 3)), [[0, 1, 5]])
