"""The orientation term of the descriptor functional map (Ren et al. 2018): its operators'
identities, and the fast normal equations against the obvious Kronecker products."""

from __future__ import annotations

import numpy as np
import pytest

from shapemetric.matching.embedding import mesh_embedding
from shapemetric.matching.functional_maps import functional_map
from shapemetric.matching.orientation import orientation_operators, surface
from tests.shapes import make_bumpy_sphere


@pytest.fixture(scope="module")
def shape():
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    vertices = vertices * [1.3, 1.0, 0.8]
    embedding = mesh_embedding(vertices, faces, m=12)
    functions = np.c_[vertices, vertices[:, 0] * vertices[:, 1]]  # x, y, z, xy
    return vertices, faces, embedding, functions


def test_a_function_does_not_change_across_its_own_level_lines(shape):
    vertices, faces, _, functions = shape
    operators = orientation_operators(surface(vertices, faces), functions, functions)
    for f in range(functions.shape[1]):
        np.testing.assert_allclose(operators[f, :, f], 0.0, atol=1e-12)
    # <n x grad f, grad g> = -<n x grad g, grad f>
    np.testing.assert_allclose(operators[0, :, 1], -operators[1, :, 0], atol=1e-12)
    assert np.abs(operators[0, :, 1]).max() > 1e-3  # and it is not zero everywhere


def test_the_operators_flip_with_a_mirror_image_only(shape):
    vertices, faces, embedding, functions = shape
    basis = embedding.basis
    operators = orientation_operators(surface(vertices, faces), basis, functions)
    rewound = orientation_operators(surface(vertices, faces[:, ::-1]), basis, functions)
    larger = orientation_operators(surface(3.0 * vertices, faces), basis, functions)
    mirrored = vertices * [-1.0, 1.0, 1.0]
    mirror = orientation_operators(surface(mirrored, faces[:, ::-1]), basis, functions)
    np.testing.assert_allclose(rewound, operators, atol=1e-12)  # winding taken out
    np.testing.assert_allclose(larger, operators, atol=1e-12)  # no scale
    np.testing.assert_allclose(mirror, -operators, atol=1e-12)


def test_a_linear_function_on_a_flat_triangle_has_its_own_gradient():
    """Two triangles of a tetrahedron-free flat patch are not closed, so build a closed
    tetrahedron and check O_x(y) per face through single-face weights."""
    vertices = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])  # outward
    x, y = vertices[:, 0:1], vertices[:, 1:2]
    ones = np.ones((4, 1))
    # with the constant as the basis, O_x(y) sums a_F <n x e_x, e_y>, the bottom face (z = 0,
    # n = -z) gives <-z x x, y> = -1 times its area fraction; the other faces add the rest
    value = orientation_operators(surface(vertices, faces), np.c_[ones, y], x)[0, 0, 1]
    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    areas = np.linalg.norm(normals, axis=1)
    unit = normals / areas[:, None]
    expected = 0.0
    for n, a in zip(unit, areas / 2, strict=True):
        grad_x = np.array([1.0, 0, 0]) - n * n[0]  # the gradient on the face's plane
        grad_y = np.array([0, 1.0, 0]) - n * n[1]
        expected += a * np.dot(np.cross(n, grad_x), grad_y)
    assert value == pytest.approx(expected, abs=1e-12)


def _obvious(source, target, fs, ft, k, commutativity, operators, orientation):
    """The same energy with every Kronecker product written out."""
    a = source.truncated(k).project(fs)
    b = target.truncated(k).project(ft)
    ls = source.eigenvalues[:k] / source.eigenvalues[:k].max()
    lt = target.eigenvalues[:k] / target.eigenvalues[:k].max()
    gram = a @ a.T
    weight = commutativity * np.trace(gram) / k
    eye = np.eye(k)
    normal = np.kron(eye, gram) + weight * np.diag(((lt[:, None] - ls[None, :]) ** 2).ravel())
    s_ops, t_ops = (o[:, :k, :k] for o in operators)
    strength = orientation * np.trace(gram) / np.sum(s_ops**2)
    for s_op, t_op in zip(s_ops, t_ops, strict=True):
        m = np.kron(eye, s_op.T) - np.kron(t_op, eye)
        normal += strength * m.T @ m
    return np.linalg.solve(normal, (b @ a.T).ravel()).reshape(k, k)


def test_the_fast_normal_equations_equal_the_written_out_ones(shape):
    vertices, faces, embedding, functions = shape
    rng = np.random.default_rng(0)
    moved = vertices + 0.01 * rng.standard_normal(vertices.shape)
    other = mesh_embedding(moved, faces, m=12)
    fs, ft = functions, np.c_[moved, moved[:, 0] * moved[:, 1]]
    operators = (
        orientation_operators(surface(vertices, faces), embedding.basis[:, :8], fs),
        orientation_operators(surface(moved, faces), other.basis[:, :8], ft),
    )
    for k in (5, 8):
        fast = functional_map(embedding, other, fs, ft, k, 0.1, operators, 3.0)
        np.testing.assert_allclose(
            fast, _obvious(embedding, other, fs, ft, k, 0.1, operators, 3.0), atol=1e-9
        )
    # without the term, the joint solve is the row-by-row one
    plain = functional_map(embedding, other, fs, ft, 8, 0.1)
    zero = functional_map(embedding, other, fs, ft, 8, 0.1, operators, 0.0)
    np.testing.assert_allclose(zero, plain, atol=1e-9)


def test_a_shape_matched_to_itself_gets_the_identity_and_to_its_mirror_image_not(shape):
    """The identity fits the descriptors and commutes with every operator, so it is the
    minimiser. The mirror image has the same embedding but operators of the other sign, so
    the identity there anti-commutes, and the term moves the map off it."""
    vertices, faces, embedding, functions = shape
    descriptors = functions**2
    own = orientation_operators(surface(vertices, faces), embedding.basis[:, :8], descriptors)
    mirror = orientation_operators(
        surface(vertices * [-1.0, 1.0, 1.0], faces[:, ::-1]), embedding.basis[:, :8], descriptors
    )
    itself = functional_map(embedding, embedding, descriptors, descriptors, 8, 0.1, (own, own))
    np.testing.assert_allclose(itself, np.eye(8), atol=1e-6)
    plain = functional_map(embedding, embedding, descriptors, descriptors, 8, 0.1)
    oriented = functional_map(
        embedding, embedding, descriptors, descriptors, 8, 0.1, (own, mirror), 10.0
    )

    def commutator(C):
        return sum(np.linalg.norm(C @ s - t @ C) for s, t in zip(own, mirror, strict=True))

    np.testing.assert_allclose(plain, np.eye(8), atol=1e-6)  # blind to the mirror
    assert commutator(oriented) < 0.5 * commutator(plain)


def test_the_operators_in_blocks_of_faces_equal_the_operators_at_once(shape, monkeypatch):
    from shapemetric.matching import orientation

    vertices, faces, embedding, functions = shape
    whole = orientation_operators(surface(vertices, faces), embedding.basis, functions)
    monkeypatch.setattr(orientation, "FACE_BLOCK", 97)
    blocks = orientation_operators(surface(vertices, faces), embedding.basis, functions)
    np.testing.assert_allclose(blocks, whole, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("limit", [None, 400])
def test_the_sum_per_vertex_equals_the_sum_over_faces(shape, monkeypatch, limit):
    """The per-vertex tensor (the fast route) gives the face sums' operators, its leading
    blocks those of fewer functions, on every face and on a quadrature subset alike."""
    from shapemetric.matching import quadrature
    from shapemetric.matching.orientation import face_operators, orientation_tensor

    if limit is not None:
        monkeypatch.setattr(quadrature, "QUADRATURE_LIMIT", limit)
    vertices, faces, embedding, functions = shape
    oriented = surface(vertices, faces)
    basis = embedding.basis
    descriptors = np.c_[functions, np.sin(3.0 * vertices)]
    by_faces = face_operators(oriented, basis, descriptors)
    tensor = orientation_tensor(oriented, basis)
    scale = np.abs(by_faces).max()
    np.testing.assert_allclose(tensor.operators(descriptors), by_faces, atol=1e-12 * scale)
    np.testing.assert_allclose(
        tensor.operators(descriptors, 5),
        face_operators(oriented, basis[:, :5], descriptors),
        atol=1e-12 * scale,
    )
    if limit is not None:
        assert len(tensor.rows) < len(vertices)  # only the vertices the subset touches
    np.testing.assert_allclose(
        orientation_operators(oriented, basis, descriptors), by_faces, atol=1e-12 * scale
    )
