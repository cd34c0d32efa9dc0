"""Distance field, spherical-harmonic shell descriptors and their invariances."""

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from shapemetric.mesh.descriptors import (
    THESIS_SCALES,
    band_amplitudes,
    quadrature_for,
    shell_descriptors,
    shell_radii,
    sphere_quadrature,
)
from shapemetric.mesh.distance_field import TRUNCATION, gaussian_distance_field
from tests.shapes import make_bumpy_sphere, random_rotation


def test_quadrature_basis_is_orthonormal():
    for quad in (sphere_quadrature(8), quadrature_for(8, 1000)):
        assert quad.weights.sum() == pytest.approx(4 * np.pi)
        y = quad.basis / quad.weights[:, None]  # basis = Y w, so basis' Y = I
        np.testing.assert_allclose(quad.basis.T @ y, np.eye(64), atol=1e-10)
        assert np.bincount(quad.band).tolist() == [2 * ell + 1 for ell in range(8)]
    assert len(sphere_quadrature(8).directions) == 86
    assert len(quadrature_for(8, 1000).directions) >= 1000


def test_band_amplitudes_of_a_pure_harmonic():
    quad = sphere_quadrature(8)
    y = quad.basis / quad.weights[:, None]
    column = np.flatnonzero(quad.band == 5)[2]
    amplitudes = band_amplitudes(3.0 * y[:, column], quad)
    expected = np.zeros(8)
    expected[5] = 3.0
    np.testing.assert_allclose(amplitudes, expected, atol=1e-10)


def test_band_amplitudes_are_rotation_invariant_for_band_limited_functions():
    quad = sphere_quadrature(8)
    rng = np.random.default_rng(0)
    coefficients = rng.normal(size=(4, 4, 4))  # a polynomial of degree 3 < 8

    def cubic(directions):
        x = np.concatenate([np.ones((len(directions), 1)), directions], axis=1)
        return np.einsum("ijk,ni,nj,nk->n", coefficients, x, x, x)

    rotation = random_rotation(7)
    original = band_amplitudes(cubic(quad.directions), quad)
    rotated = band_amplitudes(cubic(quad.directions @ rotation.T), quad)
    np.testing.assert_allclose(rotated, original, atol=1e-9)


def test_thesis_scales_share_shells():
    radii, index = shell_radii(THESIS_SCALES, 8)
    assert len(radii) == 24  # 40 (scale, shell) pairs, 24 distinct radii
    expected = np.outer(THESIS_SCALES, np.arange(1, 9) / 8)
    np.testing.assert_allclose(radii[index], expected, rtol=1e-12)


def test_field_matches_the_gaussian_of_the_exact_distance_to_a_sphere():
    sphere = trimesh.creation.icosphere(subdivisions=6)  # 41k vertices, faceting < 1e-3
    radius = 0.6
    field = gaussian_distance_field(np.asarray(sphere.vertices) * radius, sphere.faces, 128, 0.1)
    grid = np.stack(np.indices(field.values.shape), axis=-1) * field.spacing + field.origin
    distance = np.abs(np.linalg.norm(grid, axis=-1) - radius)
    exact = np.exp(-0.5 * (distance / field.width) ** 2)
    exact[distance >= TRUNCATION * field.width] = 0.0
    band = distance < (TRUNCATION - 0.3) * field.width
    assert np.abs(field.values - exact)[band].max() < 0.05
    assert np.abs(field.values - exact)[band].mean() < 0.005
    assert np.all(field.values[distance > (TRUNCATION + 0.3) * field.width] == 0.0)


def test_field_near_sharp_edges_of_a_box():
    box = trimesh.creation.box(extents=(0.8, 0.6, 0.5))
    field = gaussian_distance_field(np.asarray(box.vertices), box.faces, 128, 0.1)
    grid = np.stack(np.indices(field.values.shape), axis=-1) * field.spacing + field.origin
    excess = np.abs(grid) - np.array([0.4, 0.3, 0.25])  # exact distance to a box surface
    distance = np.abs(
        np.linalg.norm(np.maximum(excess, 0.0), axis=-1) + np.minimum(excess.max(axis=-1), 0.0)
    )
    exact = np.exp(-0.5 * (distance / field.width) ** 2)
    band = distance < (TRUNCATION - 0.3) * field.width
    error = np.abs(field.values - exact)[band]
    assert np.percentile(error, 99) < 0.1
    assert error.mean() < 0.005


def test_fast_field_sampling_equals_scipy_trilinear_interpolation():
    vertices, faces, _ = make_bumpy_sphere(3)
    field = gaussian_distance_field(vertices / 1.5, faces, 64, 0.1)
    rng = np.random.default_rng(1)
    points = rng.uniform(-0.9, 0.9, size=(5000, 3))
    slow = ndimage.map_coordinates(
        field.values, ((points - field.origin) / field.spacing).T, order=1, prefilter=False
    )
    np.testing.assert_allclose(field.sample(points), slow, atol=1e-5)
    offsets = rng.normal(scale=0.05, size=(7, 3))
    around = field.sample_around(points[:100], offsets)
    np.testing.assert_allclose(
        around, field.sample((points[:100, None] + offsets[None]).reshape(-1, 3)).reshape(100, 7)
    )


def test_descriptor_unchanged_when_the_shape_rotates_about_the_point():
    vertices, faces, _ = make_bumpy_sphere(5)
    vertices = vertices / 1.6  # roughly radius 1, as after normalisation
    center = vertices[np.argmax(vertices[:, 2])]  # a point on a bump
    rotation = random_rotation(3)
    rotated = (vertices - center) @ rotation.T + center
    a = shell_descriptors(gaussian_distance_field(vertices, faces, 256, 0.1), center[None])
    b = shell_descriptors(gaussian_distance_field(rotated, faces, 256, 0.1), center[None])
    per_scale = np.linalg.norm((a - b).reshape(5, 64), axis=1) / np.linalg.norm(
        a.reshape(5, 64), axis=1
    )
    assert per_scale.max() < 0.04


def test_descriptor_layout_and_progress():
    vertices, faces, _ = make_bumpy_sphere(3)
    field = gaussian_distance_field(vertices / 1.6, faces, 64, 0.1)
    points = vertices[:10] / 1.6
    done = []
    descriptor = shell_descriptors(field, points, (0.05, 0.1), 4, 6, chunk=3, progress=done.append)
    assert descriptor.shape == (10, 2 * 4 * 6)
    assert sum(done) == pytest.approx(10)
    # (scale 0.05, shell 4) and (scale 0.1, shell 2) are the same sphere of radius 0.05
    blocks = descriptor.reshape(10, 2, 4, 6)
    np.testing.assert_array_equal(blocks[:, 0, 3], blocks[:, 1, 1])
    assert np.all(descriptor >= 0)


@pytest.mark.parametrize("bands", [1, 4, 8, 12])
def test_quadrature_exists_for_supported_bands(bands):
    quad = sphere_quadrature(bands)
    assert quad.basis.shape[1] == bands**2
    assert quadrature_for(bands, 10**6).basis.shape[1] == bands**2  # capped at the largest rule


def test_a_cached_sphere_rule_is_the_computed_one_bit_for_bit(tmp_path, monkeypatch):
    from shapemetric.mesh import descriptors

    monkeypatch.setenv("SHAPEMETRIC_CACHE", str(tmp_path))
    descriptors.sphere_quadrature.cache_clear()
    try:
        first = descriptors.sphere_quadrature(8, 21)  # computed, then stored
        stored = list((tmp_path / "sphere").glob("sh8_lebedev21_*.npz"))
        assert len(stored) == 1
        descriptors.sphere_quadrature.cache_clear()
        again = descriptors.sphere_quadrature(8, 21)  # read back from the cache
        slow = descriptors.computed_sphere_quadrature(8, 21)
        for name in ("directions", "weights", "basis", "band"):
            assert np.array_equal(getattr(again, name), getattr(slow, name))
            assert np.array_equal(getattr(first, name), getattr(slow, name))
        stored[0].write_bytes(b"damaged")  # a damaged file is recomputed, not trusted
        descriptors.sphere_quadrature.cache_clear()
        assert np.array_equal(descriptors.sphere_quadrature(8, 21).basis, slow.basis)
    finally:
        descriptors.sphere_quadrature.cache_clear()


def test_descriptors_do_not_depend_on_the_order_of_the_points():
    """Points are visited block by block of the field (locality_order): each row is still its
    own point's descriptor, in the caller's order (to float32 rounding: the projections are
    single-precision products, whose last bits depend on a row's place in its block)."""
    vertices, faces, _ = make_bumpy_sphere(3)
    field = gaussian_distance_field(vertices / 1.5, faces, 64, 0.1)
    points = np.random.default_rng(3).normal(size=(300, 3))
    points = 0.66 * points / np.linalg.norm(points, axis=1, keepdims=True)
    shuffled = np.random.default_rng(4).permutation(len(points))
    at_once = shell_descriptors(field, points)
    assert np.abs(at_once).max() > 0.1  # the points see the surface
    np.testing.assert_allclose(
        shell_descriptors(field, points[shuffled]),
        at_once[shuffled],
        rtol=1e-5,
        atol=1e-5 * np.abs(at_once).max(),
    )
    one_by_one = np.concatenate([shell_descriptors(field, p[None]) for p in points[:20]])
    np.testing.assert_allclose(
        one_by_one, at_once[:20], rtol=1e-5, atol=1e-5 * np.abs(at_once).max()
    )
