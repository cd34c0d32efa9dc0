"""Saliency-weighted quadric-error simplification: plain decimation with zero weights (a flat
grid to a few faces with no error, a cube keeps its corners), the target reached, a manifold
output with no flipped face, more detail kept where the weights are high, Lee et al.'s
weights, bad input refused, the same output for the same input."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shapemetric import load_shape
from shapemetric.data import BUNNY
from shapemetric.errors import InvalidInputError
from shapemetric.mesh.closest import point_surface_distances
from shapemetric.saliency import saliency_weights, simplify_mesh, simplify_shape
from shapemetric.saliency.simplify import face_target
from tests.shapes import make_bumpy_sphere


def grid(n: int = 16):
    """The unit square in z = 0 as an n x n grid of squares, two triangles each."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    b, c, d = a + n + 1, a + n + 2, a + 1
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return vertices, faces


def cube(n: int = 6):
    """The cube [-1, 1]^3, each side an n x n grid (outward faces), merged at the edges."""
    box = trimesh.creation.box(extents=(2, 2, 2))
    for _ in range(int(np.log2(n))):
        box = box.subdivide()
    return np.asarray(box.vertices), np.asarray(box.faces)


def areas(vertices, faces):
    e1 = vertices[faces[:, 1]] - vertices[faces[:, 0]]
    e2 = vertices[faces[:, 2]] - vertices[faces[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)


def assert_manifold(faces, closed: bool):
    """Every edge in one or two faces (two when closed), each directed edge once (one
    orientation), no face twice, no repeated corner."""
    assert np.all(faces[:, 0] != faces[:, 1]) and np.all(faces[:, 1] != faces[:, 2])
    assert np.all(faces[:, 0] != faces[:, 2])
    assert len(np.unique(np.sort(faces, axis=1), axis=0)) == len(faces)
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed), "an edge is used twice one way"
    _, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    assert counts.max() <= 2
    if closed:
        assert counts.min() == 2


def euler(vertices, faces) -> int:
    edges = np.unique(
        np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1),
        axis=0,
    )
    return len(np.unique(faces)) - len(edges) + len(faces)


def test_a_flat_grid_goes_down_to_a_few_faces_with_no_error():
    vertices, faces = grid(16)
    result = simplify_mesh(vertices, faces, 4)
    assert result.reached and len(result.faces) <= 4
    assert np.all(result.vertices[:, 2] == 0.0)
    assert areas(result.vertices, result.faces).sum() == pytest.approx(1.0, abs=1e-12)
    for corner in ([0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]):
        assert np.min(np.linalg.norm(result.vertices - corner, axis=1)) < 1e-12, corner
    assert_manifold(result.faces, closed=False)


def test_a_cube_keeps_its_corners_and_its_surface():
    vertices, faces = cube(8)
    result = simplify_mesh(vertices, faces, 12, weights=np.zeros(len(vertices)))
    assert result.reached and len(result.faces) <= 12
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    for corner in corners:
        assert np.min(np.linalg.norm(result.vertices - corner, axis=1)) < 1e-9, corner
    # every vertex on the surface, and the surface whole: its area is the cube's
    assert np.allclose(np.abs(result.vertices).max(axis=1), 1.0, atol=1e-9)
    assert areas(result.vertices, result.faces).sum() == pytest.approx(24.0, rel=1e-9)
    assert_manifold(result.faces, closed=True)


def test_zero_weights_are_plain_decimation():
    shape = load_shape(BUNNY)
    plain = simplify_mesh(shape.vertices, shape.faces, 500)
    zero = simplify_mesh(shape.vertices, shape.faces, 500, weights=np.zeros(len(shape.vertices)))
    np.testing.assert_array_equal(plain.vertices, zero.vertices)
    np.testing.assert_array_equal(plain.faces, zero.faces)


@pytest.mark.parametrize("target", [2000, 500, 100, 20])
def test_the_target_is_reached_and_the_mesh_stays_manifold(target):
    shape = load_shape(BUNNY)
    result = simplify_mesh(shape.vertices, shape.faces, target)
    assert result.reached
    assert target - 1 <= len(result.faces) <= target
    assert_manifold(result.faces, closed=True)
    assert euler(result.vertices, result.faces) == euler(shape.vertices, shape.faces)
    assert len(result.vertices) == len(np.unique(result.faces))  # no vertex left without faces
    before = trimesh.Trimesh(shape.vertices, shape.faces, process=False).volume
    after = trimesh.Trimesh(result.vertices, result.faces, process=False).volume
    assert after > 0 and after == pytest.approx(before, rel=0.5)


def test_no_face_flips_on_a_bumpy_sphere():
    vertices, faces, _ = make_bumpy_sphere(4)
    surface = trimesh.Trimesh(vertices, faces, process=False)
    for target in (2000, 300, 60):
        result = simplify_mesh(vertices, faces, target)
        corners = result.vertices[result.faces]
        normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        # each face turned the way of the input surface nearest its centre
        _, _, nearest = trimesh.proximity.closest_point_naive(surface, corners.mean(axis=1))
        facing = np.einsum("ij,ij->i", normal, surface.face_normals[nearest])
        assert np.all(facing > 0), target
        assert_manifold(result.faces, closed=True)


def test_high_weights_keep_more_vertices_and_less_error_there():
    vertices, faces, height = make_bumpy_sphere(4)
    salient = height > 0.2  # the four bumps
    values = salient.astype(float)
    plain = simplify_mesh(vertices, faces, 500)
    weighted = simplify_shape(load_shape_of(vertices, faces), 500, values)
    kept_plain = salient[plain.source].sum()
    kept_weighted = salient[weighted.source].sum()
    assert kept_weighted > 1.5 * kept_plain
    error_plain = point_surface_distances(vertices[salient], plain.vertices, plain.faces)
    error_weighted = point_surface_distances(vertices[salient], weighted.vertices, weighted.faces)
    assert error_weighted.mean() < 0.8 * error_plain.mean()
    assert len(weighted.faces) <= 500


def load_shape_of(vertices, faces):
    from shapemetric import validate_shape

    return validate_shape(vertices, faces)


def test_values_are_carried_to_the_output_vertices():
    vertices, faces, _ = make_bumpy_sphere(3)
    values = vertices[:, 0] - vertices[:, 0].min()
    result = simplify_shape(load_shape_of(vertices, faces), 200, values)
    assert result.values.shape == (len(result.vertices),)
    unmoved = np.all(result.vertices == vertices[result.source], axis=1)
    assert unmoved.any()
    np.testing.assert_array_equal(result.values[unmoved], values[result.source][unmoved])
    assert result.values.min() >= values.min() and result.values.max() <= values.max()
    # a linear function stays near linear: off by about the edges moved
    offset = result.values - (result.vertices[:, 0] - vertices[:, 0].min())
    assert np.abs(offset).max() < 0.2


def test_the_same_input_gives_the_same_output():
    shape = load_shape(BUNNY)
    values = np.abs(shape.vertices[:, 1])
    first = simplify_shape(shape, 0.1, values)
    second = simplify_shape(shape, 0.1, values)
    np.testing.assert_array_equal(first.vertices, second.vertices)
    np.testing.assert_array_equal(first.faces, second.faces)
    np.testing.assert_array_equal(first.values, second.values)


def test_lee_et_al_weights():
    values = np.linspace(0.0, 2.0, 11)  # scaled by the largest: 0, 0.1, ..., 1
    weights = saliency_weights(values)
    s = values / 2.0
    alpha = np.percentile(s, 30)
    np.testing.assert_allclose(weights, np.where(s >= alpha, 100 * s, s))
    assert weights[1] == pytest.approx(0.1) and weights[-1] == pytest.approx(100.0)
    np.testing.assert_array_equal(saliency_weights(np.zeros(5)), np.zeros(5))
    with pytest.raises(InvalidInputError, match=">= 0"):
        saliency_weights([0.5, -1.0])
    with pytest.raises(InvalidInputError, match="finite"):
        saliency_weights([0.5, np.nan])


def test_the_target_is_a_count_or_a_share():
    shape = load_shape(BUNNY)
    assert face_target(shape, 1000) == 1000
    assert face_target(shape, 0.1) == round(0.1 * len(shape.faces))
    for bad in (len(shape.faces), 10**6, 3, 0.0001, 2.5, -1):
        with pytest.raises(InvalidInputError, match="target"):
            face_target(shape, bad)


def test_bad_input_is_refused():
    shape = load_shape(BUNNY)
    points = load_shape_of(shape.vertices, None)
    with pytest.raises(InvalidInputError, match="point cloud"):
        simplify_shape(points, 100)
    with pytest.raises(InvalidInputError, match="point cloud"):
        simplify_mesh(shape.vertices, None, 100)
    with pytest.raises(InvalidInputError, match="1839 vertices"):
        simplify_shape(shape, 100, np.ones(10))
    with pytest.raises(InvalidInputError, match="weights"):
        simplify_mesh(shape.vertices, shape.faces, 100, weights=-np.ones(len(shape.vertices)))
    with pytest.raises(InvalidInputError, match="faces_target"):
        simplify_mesh(shape.vertices, shape.faces, len(shape.faces))


def test_open_boundaries_keep_their_outline():
    vertices, faces, _ = make_bumpy_sphere(4)
    upper = np.all(vertices[faces][:, :, 2] > -0.2, axis=1)  # a cap with a boundary loop
    shape = load_shape_of(vertices, faces[upper])
    result = simplify_shape(shape, 300)
    assert_manifold(result.faces, closed=False)
    outline = trimesh.Trimesh(shape.vertices, shape.faces, process=False).outline()
    rim_points = outline.vertices[np.unique(np.concatenate([e.points for e in outline.entities]))]
    gap = point_surface_distances(rim_points, result.vertices, result.faces)
    assert gap.max() < 0.05
