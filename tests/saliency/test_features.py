"""Feature points: local maxima, threshold, geodesic separation."""

import numpy as np
import pytest
import trimesh

from shapemetric import InvalidInputError, validate_shape
from shapemetric.saliency.features import feature_points, local_maxima
from tests.shapes import BUMP_DIRECTIONS, make_bumpy_sphere


def test_bump_tips_are_the_feature_points_of_a_bump_map():
    vertices, faces, _ = make_bumpy_sphere(4)
    unit = vertices / np.linalg.norm(vertices, axis=1)[:, None]
    bumps = np.exp(-(np.arccos(np.clip(unit @ BUMP_DIRECTIONS.T, -1, 1)) ** 2) / 0.03)
    values = (bumps / bumps.max(axis=0)).sum(axis=1)  # each bump peaks at 1 on a vertex
    shape = validate_shape(vertices, faces)
    points = feature_points(shape, values, separation=0.15)
    # the map's maxima are the four bump tips, and nothing else passes the mean threshold
    assert points.vertices.size == 4
    tips = vertices[points.vertices] / np.linalg.norm(vertices[points.vertices], axis=1)[:, None]
    assert np.all(np.max(tips @ BUMP_DIRECTIONS.T, axis=1) > 0.99)
    assert np.all(np.diff(points.saliency) <= 0)  # most salient first
    np.testing.assert_array_equal(points.positions, vertices[points.vertices])


def test_separation_is_geodesic_and_respected():
    sphere = trimesh.creation.icosphere(subdivisions=4)
    v = np.asarray(sphere.vertices)
    values = np.cos(12 * v[:, 0]) * np.cos(12 * v[:, 1]) + 2  # many maxima
    shape = validate_shape(v, sphere.faces)
    for separation in (0.1, 0.3):
        points = feature_points(shape, values, separation)
        unit = v[points.vertices]
        # normalised radius 1 is half the box diagonal, sqrt(3) for the unit sphere
        arc = np.arccos(np.clip(unit @ unit.T, -1, 1)) / np.sqrt(3)
        np.fill_diagonal(arc, np.inf)
        assert arc.min() >= separation * 0.95  # heat-method distances are approximate
    assert feature_points(shape, values, 0.3).vertices.size < points.candidates


def test_local_maxima_of_a_point_cloud():
    vertices, faces, height = make_bumpy_sphere(3)
    shape = validate_shape(vertices, None)
    maxima = local_maxima(shape, height, vertices)
    assert 4 <= maxima.size <= 12
    assert height[maxima].min() > 0.2  # every maximum is on a bump
    assert feature_points(shape, height).vertices.size >= 3


def test_map_length_must_match():
    vertices, faces, height = make_bumpy_sphere(2)
    with pytest.raises(InvalidInputError, match="values but the shape has"):
        feature_points(validate_shape(vertices, faces), height[:-1])
