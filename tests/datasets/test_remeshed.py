"""Ground truth between re-meshed copies: located points, the vertex truth, the mirror map."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from shapemetric.datasets.remeshed import corresponding_vertices, locate, mirror_map
from shapemetric.errors import InvalidInputError
from tests.shapes import make_bumpy_sphere, make_mirror_symmetric_sphere


def _stretched(vertices: np.ndarray) -> np.ndarray:
    """A non-isometric copy: stretched along x, squashed along z, moved."""
    return vertices * [1.4, 1.0, 0.7] + [0.3, -2.0, 0.5]


def test_locate_recovers_triangles_and_coordinates():
    vertices, faces, _ = make_bumpy_sphere(3)
    rng = np.random.default_rng(0)
    triangles = rng.integers(0, len(faces), 300)
    weights = rng.dirichlet([2.0, 2.0, 2.0], 300)
    points = np.einsum("pk,pkd->pd", weights, vertices[faces[triangles]])
    found = locate(points, vertices, faces)
    np.testing.assert_array_equal(found.triangles, triangles)
    np.testing.assert_allclose(found.barycentric, weights, atol=1e-9)
    np.testing.assert_allclose(found.distances, 0.0, atol=1e-12)
    np.testing.assert_allclose(found.positions(vertices, faces), points, atol=1e-12)


def test_locate_off_the_surface_measures_the_gap():
    mesh = trimesh.creation.icosphere(subdivisions=3)
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    centres = vertices[faces].mean(axis=1)
    normals = np.asarray(mesh.face_normals)
    found = locate(centres + 0.01 * normals, vertices, faces)
    np.testing.assert_array_equal(found.triangles, np.arange(len(faces)))
    np.testing.assert_allclose(found.distances, 0.01, rtol=1e-9)
    np.testing.assert_allclose(found.barycentric, 1 / 3, atol=1e-9)


def test_shuffled_copies_map_to_the_same_original_vertex():
    """Re-meshings that only reorder the vertices: the truth is the shared original vertex,
    even though the target copy is stretched and moved (not isometric)."""
    vertices, faces, _ = make_bumpy_sphere(3)
    rng = np.random.default_rng(1)
    source_order = rng.permutation(len(vertices))  # source copy's vertex j = original vertex
    target_order = rng.permutation(len(vertices))
    target_original = _stretched(vertices)
    source = locate(vertices[source_order], vertices, faces)
    target = locate(target_original[target_order], target_original, faces)
    truth = corresponding_vertices(target, source, faces, vertices)
    np.testing.assert_array_equal(source_order[truth], target_order)


def test_subdivided_target_keeps_its_corners_and_splits_its_edges():
    """A midpoint subdivision of the target: its old vertices find the same source vertex,
    each new (edge midpoint) vertex one of its edge's two ends."""
    vertices, faces, _ = make_bumpy_sphere(2)
    target_original = _stretched(vertices)
    fine, _ = trimesh.remesh.subdivide(target_original, faces)
    target = locate(fine, target_original, faces)
    source = locate(vertices, vertices, faces)
    truth = corresponding_vertices(target, source, faces, vertices)
    n = len(vertices)
    np.testing.assert_array_equal(truth[:n], np.arange(n))
    edges = trimesh.Trimesh(target_original, faces, process=False).edges_unique
    midpoints = (target_original[edges[:, 0]] + target_original[edges[:, 1]]) / 2
    gap, edge = cKDTree(midpoints).query(fine[n:])
    assert gap.max() < 1e-9
    assert np.all((truth[n:] == edges[edge, 0]) | (truth[n:] == edges[edge, 1]))


def test_mirror_map_is_the_reflection_and_an_involution():
    vertices, _, expected = make_mirror_symmetric_sphere(3)
    mirror = mirror_map(vertices)
    np.testing.assert_array_equal(mirror, expected)
    np.testing.assert_array_equal(mirror[mirror], np.arange(len(vertices)))
    reflected = vertices * [-1.0, 1.0, 1.0]
    np.testing.assert_allclose(vertices[mirror], reflected, atol=1e-9)


def test_mirror_map_refuses_an_asymmetric_mesh():
    vertices, _, _ = make_bumpy_sphere(3)  # its bumps are not symmetric about x = 0
    with pytest.raises(InvalidInputError, match="not symmetric"):
        mirror_map(vertices)
    with pytest.raises(InvalidInputError, match="axis"):
        mirror_map(vertices, axis=3)


def test_mirror_truth_is_the_reflected_vertex():
    vertices, faces, expected = make_mirror_symmetric_sphere(3)
    target_original = vertices * [1.0, 1.3, 0.8]  # stretched, still symmetric about x = 0
    source = locate(vertices, vertices, faces)
    target = locate(target_original, target_original, faces)
    mirror = mirror_map(vertices)
    truth = corresponding_vertices(target, source, faces, vertices, mirror=mirror)
    np.testing.assert_array_equal(truth, expected)
    np.testing.assert_array_equal(
        corresponding_vertices(target, source, faces, vertices), np.arange(len(vertices))
    )


def test_bad_input_is_named():
    vertices, faces, _ = make_bumpy_sphere(1)
    with pytest.raises(InvalidInputError, match="points should have shape"):
        locate(vertices[:, :2], vertices, faces)
    with pytest.raises(InvalidInputError, match="faces should hold vertex ids"):
        locate(vertices, vertices, faces + len(vertices))
    found = locate(vertices, vertices, faces)
    with pytest.raises(InvalidInputError, match="mirror map"):
        corresponding_vertices(found, found, faces, vertices, mirror=np.full(len(vertices), -1))


def _anny_model():
    """anny's model, or a skip when anny is missing or its cache is not built here."""
    pytest.importorskip("anny", reason="anny is not installed (pip install 'shapemetric[human]')")
    from tests.human.conftest import _anny_is_quick

    if not _anny_is_quick():
        pytest.skip("anny's cache is not built (minutes); set SHAPEMETRIC_ANNY_TESTS=1 to build it")
    from shapemetric.human.bodies import anny_model

    return anny_model()


def test_anny_template_mirror_map_swaps_left_and_right():
    model = _anny_model()
    template = model.template_vertices.detach().cpu().numpy().astype(np.float64)
    mirror = mirror_map(template)  # anny's left side is +x
    np.testing.assert_array_equal(mirror[mirror], np.arange(len(template)))
    np.testing.assert_allclose(template[mirror], template * [-1.0, 1.0, 1.0], atol=1e-6)
    left = template[:, 0] > 1e-3
    assert left.sum() > len(template) / 3
    assert np.all(template[mirror[left], 0] < -1e-3)
    faces = model.get_triangular_faces().cpu().numpy()
    mirrored = np.sort(mirror[faces], axis=1)  # a reflected triangle is a triangle
    assert {tuple(f) for f in mirrored} == {tuple(f) for f in np.sort(faces, axis=1)}
