"""Roughness of a map: known answers on the sphere, invariances, noise against smooth."""

import numpy as np
import pytest
import trimesh

from shapemetric.measures import map_roughness


@pytest.fixture(scope="module")
def sphere():
    mesh = trimesh.creation.icosphere(subdivisions=4)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


@pytest.mark.parametrize("cloud", [False, True])
def test_spherical_harmonics_read_their_eigenvalue(sphere, cloud):
    vertices, faces = sphere
    faces = None if cloud else faces
    x, y, z = vertices.T
    assert map_roughness(vertices, z, faces) == pytest.approx(2.0, rel=0.05)  # l = 1
    assert map_roughness(vertices, 3 * z**2 - 1, faces) == pytest.approx(6.0, rel=0.05)  # l = 2
    assert map_roughness(vertices, x * y, faces) == pytest.approx(6.0, rel=0.05)


def test_a_constant_map_is_smooth_and_scale_and_offset_do_not_matter(sphere):
    vertices, faces = sphere
    assert map_roughness(vertices, np.full(len(vertices), 4.2), faces) == 0.0
    f = np.sin(3 * vertices[:, 0]) + vertices[:, 1]
    assert map_roughness(vertices, 7.0 * f - 3.0, faces) == pytest.approx(
        map_roughness(vertices, f, faces), rel=1e-9
    )


def test_a_larger_shape_is_smoother_by_the_square_of_its_size(sphere):
    vertices, faces = sphere
    f = vertices[:, 2] ** 3
    assert map_roughness(2.0 * vertices, f, faces) == pytest.approx(
        map_roughness(vertices, f, faces) / 4.0, rel=1e-6
    )


def test_noise_between_neighbours_is_rougher_than_any_regional_map(sphere):
    vertices, faces = sphere
    noise = np.random.default_rng(0).random(len(vertices))
    regional = np.exp(-np.sum((vertices - [0, 0, 1]) ** 2, axis=1) / 0.1)
    assert map_roughness(vertices, noise, faces) > 20 * map_roughness(vertices, regional, faces)


def test_bad_values_are_refused(sphere):
    vertices, faces = sphere
    with pytest.raises(ValueError, match="should be"):
        map_roughness(vertices, np.zeros(3), faces)
    with pytest.raises(ValueError, match="finite"):
        map_roughness(vertices, np.full(len(vertices), np.nan), faces)
