"""The classic saliency baselines of thesis §3.4: MC, MS and SI."""

import numpy as np
import pytest
import robust_laplacian
import scipy.linalg
import trimesh

from shapemetric import validate_shape
from shapemetric.evaluate import roc_auc
from shapemetric.mesh.curvature import mean_curvature_magnitude
from shapemetric.mesh.neighbourhoods import gaussian_neighbourhood_averages
from shapemetric.saliency.mean_curvature import mean_curvature_saliency
from shapemetric.saliency.multiscale_contrast import multiscale_contrast_saliency
from shapemetric.saliency.spectral_irregularity import (
    farthest_point_sample,
    spectral_irregularity,
    spectral_irregularity_saliency,
    spectral_saliency,
)
from tests.shapes import make_bumpy_sphere, random_rotation

METHODS = {
    "mc": mean_curvature_saliency,
    "ms": multiscale_contrast_saliency,
    "si": spectral_irregularity_saliency,
}


def lcc(a, b):
    return np.corrcoef(a, b)[0, 1]


@pytest.fixture(scope="module")
def bumpy_shape(bumpy_sphere):
    vertices, faces, _ = bumpy_sphere
    return validate_shape(vertices, faces)


@pytest.fixture(scope="module")
def reference(bumpy_shape):
    return {name: method(bumpy_shape) for name, method in METHODS.items()}


def check_contract(values, n):
    assert values.shape == (n,)
    assert values.dtype == np.float64
    assert np.all(np.isfinite(values))
    assert values.min() >= 0.0
    assert values.max() == 1.0


@pytest.mark.parametrize("name", METHODS)
def test_output_contract_and_determinism(name, bumpy_shape, reference):
    check_contract(reference[name], len(bumpy_shape.vertices))
    np.testing.assert_array_equal(METHODS[name](bumpy_shape), reference[name])


@pytest.mark.parametrize("name", METHODS)
def test_invariant_to_rotation_scale_and_translation(name, bumpy_sphere, reference):
    vertices, faces, _ = bumpy_sphere
    moved = 0.01 * vertices @ random_rotation(5).T + np.array([100.0, 3.0, -7.0])
    values = METHODS[name](validate_shape(moved, faces))
    assert lcc(values, reference[name]) >= 0.99


@pytest.mark.parametrize("name", METHODS)
def test_values_follow_the_input_order(name, bumpy_sphere, reference):
    vertices, faces, _ = bumpy_sphere
    order = np.random.default_rng(3).permutation(len(vertices))
    position = np.empty_like(order)
    position[order] = np.arange(len(order))
    values = METHODS[name](validate_shape(vertices[order], position[faces]))
    # MC and MS see the same neighbourhoods in any order; SI's simplification and Lanczos
    # start depend on the order a little
    assert lcc(values, reference[name][order]) >= 0.99
    if name != "si":
        np.testing.assert_allclose(values, reference[name][order], atol=1e-9)


@pytest.mark.parametrize("name", METHODS)
def test_unreferenced_vertex_takes_its_nearest_neighbours_value(name, bumpy_sphere, reference):
    vertices, faces, _ = bumpy_sphere
    stray = vertices[17] * 1.001 + 1e-4
    shape = validate_shape(np.vstack([vertices, stray]), faces)
    assert shape.unreferenced[-1]
    values = METHODS[name](shape)
    check_contract(values, len(vertices) + 1)
    np.testing.assert_allclose(values[:-1], reference[name], atol=1e-9)
    assert values[-1] == values[17]


@pytest.mark.parametrize("name", METHODS)
def test_degenerate_faces_and_duplicate_points_give_no_nan(name, bumpy_sphere):
    vertices, faces, _ = bumpy_sphere
    extra = np.array([[2.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 0.0, 1e-9]])
    n = len(vertices)
    sliver = np.array([[0, 1, 1], [n, n + 1, n + 2], [n, n + 2, 5]])
    shape = validate_shape(np.vstack([vertices, extra]), np.vstack([faces, sliver]))
    check_contract(METHODS[name](shape), n + 3)


@pytest.mark.parametrize("name, minimum", [("mc", 0.9), ("ms", 0.8), ("si", 0.8)])
def test_bumps_are_salient(name, minimum, bumpy_sphere, reference):
    _, _, height = bumpy_sphere
    # measured: MC 1.00, MS 0.96, SI 0.99
    assert roc_auc(reference[name], height > 0.1) >= minimum


@pytest.mark.parametrize("name", METHODS)
def test_point_clouds(name, bumpy_sphere):
    vertices, _, height = bumpy_sphere
    values = METHODS[name](validate_shape(vertices))
    check_contract(values, len(vertices))
    # measured: MC 1.00, MS 0.93, SI 0.99
    assert roc_auc(values, height > 0.1) >= 0.8
    moved = validate_shape(3.0 * vertices @ random_rotation(2).T - 1.0)
    assert lcc(METHODS[name](moved), values) >= 0.99


@pytest.mark.parametrize("name", METHODS)
def test_bad_parameters_are_refused(name, bumpy_shape):
    bad = {"mc": {"smoothing": -1.0}, "ms": {"epsilon": 0.0}, "si": {"n_eigen": 0}}[name]
    with pytest.raises(ValueError):
        METHODS[name](bumpy_shape, **bad)


# --- MC: the discrete mean curvature -------------------------------------------------------


@pytest.mark.parametrize("radius", [0.01, 0.5, 2.0, 30.0])
def test_mean_curvature_of_a_sphere_is_one_over_its_radius(radius):
    sphere = trimesh.creation.icosphere(subdivisions=4)
    points = radius * np.asarray(sphere.vertices)
    for faces in (np.asarray(sphere.faces), None):
        scaled = radius * mean_curvature_magnitude(points, faces)
        assert np.median(scaled) == pytest.approx(1.0, abs=0.005)
        # all but the 12 valence-5 vertices of the icosphere and their rings
        assert np.mean(np.abs(scaled - 1.0) < 0.02) >= 0.95


def test_smoothing_zero_gives_raw_curvature(bumpy_sphere):
    vertices, faces, _ = bumpy_sphere
    raw = mean_curvature_magnitude(vertices, faces)
    values = mean_curvature_saliency(validate_shape(vertices, faces), smoothing=0.0)
    np.testing.assert_allclose(values, raw / raw.max(), rtol=1e-9)


# --- MS: Lee et al.'s neighbourhood averages -----------------------------------------------


def slow_gaussian_average(points, values, sigma, cutoff):
    result = np.empty(len(points))
    for i, p in enumerate(points):
        total = weight = 0.0
        for q, value in zip(points, values, strict=True):
            d2 = float(np.sum((p - q) ** 2))
            if d2 <= (cutoff * sigma) ** 2:
                w = np.exp(-d2 / (2 * sigma**2))
                total += w * value
                weight += w
        result[i] = total / weight
    return result


def test_neighbourhood_averages_equal_the_obvious_quadratic_loop():
    vertices, _, _ = make_bumpy_sphere(2)
    values = np.random.default_rng(0).random(len(vertices))
    sigmas = [0.05, 0.4, 0.15]  # unsorted, the first reaching only the point itself
    fast = gaussian_neighbourhood_averages(vertices, values, sigmas)
    for row, sigma in zip(fast, sigmas, strict=True):
        np.testing.assert_allclose(row, slow_gaussian_average(vertices, values, sigma, 2.0))
    np.testing.assert_allclose(fast[0], values)


def test_neighbourhood_average_of_a_constant_is_that_constant(bumpy_sphere):
    vertices, _, _ = bumpy_sphere
    averages = gaussian_neighbourhood_averages(vertices, np.full(len(vertices), 2.5), [0.1, 0.2])
    np.testing.assert_allclose(averages, 2.5)


# --- SI: the spectral irregularity ---------------------------------------------------------


def test_irregularity_of_a_regular_spectrum_is_zero_and_scale_free():
    # log-linear (geometric) eigenvalues: the moving mean of a straight line is the line
    eigenvalues = np.geomspace(1.0, 1e3, 60)
    residual = spectral_irregularity(eigenvalues)
    np.testing.assert_allclose(residual[4:-4], 0.0, atol=1e-12)
    bumped = eigenvalues.copy()
    bumped[30] *= 1.5
    irregular = spectral_irregularity(bumped)
    assert np.argmax(irregular) == 30
    np.testing.assert_allclose(spectral_irregularity(7.0 * bumped), irregular, atol=1e-12)


def test_spectral_row_sums_equal_the_explicit_hadamard_product():
    vertices, faces, _ = make_bumpy_sphere(2)
    n = len(vertices)
    fast = spectral_saliency(vertices, faces, n_eigen=n)
    L, M = robust_laplacian.mesh_laplacian(vertices, faces)
    L, mass = L.toarray(), M.diagonal()
    eigenvalues, phi = scipy.linalg.eigh(L, np.diag(mass))  # M-orthonormal
    eigenvalues, phi = eigenvalues[1:], phi[:, 1:]  # the constant mode has no logarithm
    saliency_matrix = phi @ np.diag(np.expm1(spectral_irregularity(eigenvalues))) @ phi.T
    weights = -(L - np.diag(np.diag(L)))
    np.testing.assert_allclose(fast, (saliency_matrix * weights).sum(axis=1), atol=1e-8)


def test_farthest_point_sample_is_pose_invariant_on_a_symmetric_shape():
    points = np.asarray(trimesh.creation.icosphere(subdivisions=3).vertices)
    chosen = farthest_point_sample(points, 100)
    assert len(np.unique(chosen)) == 100
    moved = farthest_point_sample(5.0 * points @ random_rotation(4).T, 100)
    np.testing.assert_array_equal(chosen, moved)
    # each new point is the farthest from those before it
    d_next = np.min(np.linalg.norm(points[chosen[:50]] - points[chosen[50]], axis=1))
    d_all = np.min(np.linalg.norm(points[:, None] - points[chosen[:50]][None], axis=2), axis=1)
    assert d_next == pytest.approx(d_all.max())


def test_simplified_path_keeps_the_bumps_and_the_invariance(bumpy_sphere):
    vertices, faces, height = bumpy_sphere
    small = spectral_irregularity_saliency(validate_shape(vertices, faces), n_vertices=800)
    moved = validate_shape(2.0 * vertices @ random_rotation(8).T + 5.0, faces)
    assert lcc(spectral_irregularity_saliency(moved, n_vertices=800), small) >= 0.99
    # measured 0.96 on 800 of the 2,562 vertices
    assert roc_auc(small, height > 0.1) >= 0.8


def test_ms_on_a_subset_when_pairs_would_not_fit(monkeypatch):
    from shapemetric.saliency import multiscale_contrast

    vertices, faces, height = make_bumpy_sphere(5)
    shape = validate_shape(vertices, faces)
    full = multiscale_contrast_saliency(shape)
    monkeypatch.setattr(multiscale_contrast, "MAX_PAIRS", 200_000)
    subset = multiscale_contrast.multiscale_contrast_saliency(shape)
    assert subset.shape == full.shape and subset.max() == 1.0
    assert np.corrcoef(subset, full)[0, 1] > 0.8
    assert roc_auc(subset, height > 0.1) > 0.8
