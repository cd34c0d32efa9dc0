"""The chapter 3 method end to end: invariances, a known answer, determinism."""

import numpy as np
import pytest
import trimesh

from shapemetric import InvalidInputError, SaliencyParameters, compute_saliency, load_shape
from shapemetric.data import BUNNY
from shapemetric.evaluate import roc_auc
from tests.shapes import random_rotation


def lcc(a, b):
    return np.corrcoef(a, b)[0, 1]


@pytest.fixture(scope="module")
def reference(bumpy_sphere):
    vertices, faces, _ = bumpy_sphere
    return compute_saliency(vertices, faces)


def test_protrusions_are_salient(bumpy_sphere, reference):
    _, _, height = bumpy_sphere
    assert roc_auc(reference.vertex_saliency, height > 0.1) >= 0.9


def test_result_respects_the_problem_constraints(reference):
    phi = reference.sample_saliency
    assert np.all(phi >= 0)
    assert np.linalg.norm(phi) == pytest.approx(1.0)
    assert np.count_nonzero(phi) <= 0.2 * len(phi)
    assert reference.converged
    assert reference.vertex_saliency.max() == pytest.approx(1.0)
    assert reference.vertex_saliency.min() >= 0.0
    assert set(reference.timings) == {"descriptors", "saliency", "interpolation", "total"}


def test_invariant_to_rotation_scale_and_translation(bumpy_sphere, reference):
    vertices, faces, _ = bumpy_sphere
    moved = 0.01 * vertices @ random_rotation(5).T + np.array([100.0, 3.0, -7.0])
    assert lcc(compute_saliency(moved, faces).vertex_saliency, reference.vertex_saliency) >= 0.9


def test_invariant_to_retessellation(bumpy_sphere, reference):
    vertices, faces, _ = bumpy_sphere
    finer = trimesh.Trimesh(vertices, faces, process=False).subdivide()
    np.testing.assert_array_equal(finer.vertices[: len(vertices)], vertices)
    result = compute_saliency(finer.vertices, finer.faces)
    assert lcc(result.vertex_saliency[: len(vertices)], reference.vertex_saliency) >= 0.9


def test_same_seed_same_output_other_seed_other_samples(bumpy_sphere, reference):
    vertices, faces, _ = bumpy_sphere
    again = compute_saliency(vertices, faces)
    np.testing.assert_array_equal(again.vertex_saliency, reference.vertex_saliency)
    other = compute_saliency(vertices, faces, seed=1)
    assert not np.array_equal(other.sample_points, reference.sample_points)


def test_point_cloud_input_finds_the_protrusions(bumpy_sphere):
    vertices, _, height = bumpy_sphere
    result = compute_saliency(vertices, None, n_samples=2000)
    assert result.vertex_saliency.shape == (len(vertices),)
    assert roc_auc(result.vertex_saliency, height > 0.1) >= 0.9


def test_sparsity_concentrates_the_map(bumpy_sphere):
    vertices, faces, _ = bumpy_sphere
    dense = compute_saliency(vertices, faces, sparsity=1.0, n_samples=2000, grid=128)
    sparse = compute_saliency(vertices, faces, sparsity=0.1, n_samples=2000, grid=128)
    assert sparse.gini > dense.gini


def test_continuation_reaches_at_least_the_thesis_objective():
    shape = load_shape(BUNNY)
    thesis = compute_saliency(shape, n_samples=2000, grid=128)
    continued = compute_saliency(shape, n_samples=2000, grid=128, continuation=0.9)
    assert continued.objective >= thesis.objective
    assert lcc(continued.vertex_saliency, thesis.vertex_saliency) > 0.5


def test_unreferenced_vertices_get_values_and_are_counted(bumpy_sphere):
    vertices, faces, _ = bumpy_sphere
    extra = np.vstack([vertices, [[50.0, 50.0, 50.0]]])
    result = compute_saliency(extra, faces, n_samples=1000, grid=64)
    assert result.unreferenced_vertices == 1
    assert result.vertex_saliency.shape == (len(extra),)
    assert np.all(np.isfinite(result.vertex_saliency))


@pytest.mark.parametrize(
    "field, value",
    [
        ("n_samples", 3),
        ("sparsity", 0.0),
        ("sparsity", 1.5),
        ("sigma", 0.0),
        ("grid", 8),
        ("scales", ()),
        ("scales", (0.05, -0.1)),
        ("continuation", 1.0),
    ],
)
def test_bad_parameters_are_refused(field, value):
    with pytest.raises(InvalidInputError, match=field):
        SaliencyParameters(**{field: value})


def test_result_summary_is_json_ready(reference):
    import json

    summary = json.loads(json.dumps(reference.summary()))
    for key in ("n_vertices", "n_samples", "gini", "iterations", "timings"):
        assert key in summary
    assert 0.0 < summary["gini"] < 1.0


def test_the_field_grid_is_coarsened_only_on_a_coarse_mesh():
    from shapemetric.saliency.parameters import EDGE_VOXELS, GRID
    from shapemetric.saliency.sparse_metric import field_grid

    # a unit square of n x n cells: median edge 1 / n (the diagonals are longer)
    def square(n):
        x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
        points = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        a = (i * (n + 1) + j).ravel()
        faces = np.concatenate(
            [np.stack([a, a + n + 1, a + 1], 1), np.stack([a + 1, a + n + 1, a + n + 2], 1)]
        )
        return points, faces

    assert field_grid(*square(100)) == GRID  # an edge spans 2.6 voxels at 256
    assert field_grid(*square(20)) == int(np.ceil(EDGE_VOXELS * 20))  # 120 voxels, 6 an edge
    assert field_grid(*square(2)) == 64  # never below LEAST_GRID
    assert field_grid(square(2)[0], None) == GRID  # a point cloud keeps the thesis' grid


def test_a_coarse_mesh_records_its_grid_and_keeps_its_map():
    """The bundled 1,839-vertex bunny gets a coarser field; its map stays that of the 256 grid
    (same seed) far closer than two seeds' maps are to each other (0.93)."""
    shape = load_shape(BUNNY)
    chosen = compute_saliency(shape)
    thesis = compute_saliency(shape, grid=256)
    assert 150 < chosen.parameters.grid < 256 and chosen.summary()["grid"] == chosen.parameters.grid
    assert thesis.summary()["grid"] == 256
    assert lcc(chosen.vertex_saliency, thesis.vertex_saliency) > 0.96
