"""Embeddings, the matcher and the Princeton-protocol evaluation (the torch-free half)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
import trimesh

from shapemetric.errors import InvalidInputError
from shapemetric.evaluate.matching import (
    THRESHOLDS,
    GeodesicDistances,
    MatchingCase,
    cumulative_curve,
    evaluate_pairs,
    geodesic_errors,
    markdown_table,
    summarise,
    surface_area,
    write_curve_plot,
    write_json,
    write_markdown,
)
from shapemetric.matching.correspond import match, wave_kernel_signature
from shapemetric.matching.embedding import (
    Embedding,
    cotangent_affinity,
    graph_laplacian,
    mesh_embedding,
    metric_embedding,
    salient_affinity,
    spectral_embedding,
)
from shapemetric.matching.functional_maps import functional_from_map
from shapemetric.matching.orientation import orientation_agreement, surface
from shapemetric.matching.zoomout import zoomout
from shapemetric.mesh.curvature import surface_laplacian
from tests.shapes import make_bumpy_sphere, make_mirror_symmetric_sphere, random_rotation

#: these tests exercise the matcher's intrinsic engine on purpose
pytestmark = pytest.mark.filterwarnings(
    "ignore::shapemetric.matching.correspond.IntrinsicMatchWarning"
)


@pytest.fixture(scope="module")
def sphere():
    """Bumpy icosphere, 642 vertices (no intrinsic symmetry), and its embedding."""
    vertices, faces, _ = make_bumpy_sphere(subdivisions=3)
    return vertices, faces, mesh_embedding(vertices, faces)


@pytest.fixture(scope="module")
def permuted(sphere):
    """The sphere rotated and with vertices and faces reordered; new vertex j = old perm[j]."""
    vertices, faces, _ = sphere
    rng = np.random.default_rng(3)
    perm = rng.permutation(len(vertices))
    inverse = np.argsort(perm)
    moved = (vertices @ random_rotation(1).T)[perm]
    new_faces = inverse[faces][rng.permutation(len(faces))]
    return moved, new_faces, perm, mesh_embedding(moved, new_faces)


def _grid(n: int = 9, spacing: float = 0.25):
    """Flat n x n grid of squares split into triangles: vertex (i, j) is i * n + j."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    vertices = np.c_[i.ravel() * spacing, j.ravel() * spacing, np.zeros(n * n)]
    a = (i[:-1, :-1] * n + j[:-1, :-1]).ravel()
    faces = np.r_[np.c_[a, a + n, a + 1], np.c_[a + 1, a + n, a + n + 1]]
    return vertices, faces


def _orthonormal(embedding: Embedding, atol=1e-8):
    basis, mass = embedding.basis, embedding.mass
    np.testing.assert_allclose(basis.T @ (mass[:, None] * basis), np.eye(embedding.m), atol=atol)
    np.testing.assert_allclose(basis.T @ mass, 0.0, atol=atol)


# --- embeddings ---------------------------------------------------------------------------


def test_mesh_embedding_is_mass_orthonormal_and_orthogonal_to_constants(sphere):
    _, _, e = sphere
    assert e.basis.shape == (642, 30) and e.eigenvalues.shape == (30,)
    _orthonormal(e)
    assert np.all(e.eigenvalues > 0) and np.all(np.diff(e.eigenvalues) >= 0)


def test_spectral_embedding_solves_the_generalised_eigenproblem(sphere):
    vertices, faces, e = sphere
    L, mass = surface_laplacian(vertices, faces)
    f = spectral_embedding(L, mass, m=30)
    np.testing.assert_allclose(f.basis, e.basis, atol=1e-8)
    residual = L @ f.basis - mass[:, None] * f.basis * f.eigenvalues
    assert np.abs(residual).max() < 1e-8 * f.eigenvalues.max()
    small, small_faces, _ = make_bumpy_sphere(subdivisions=2)
    L, mass = surface_laplacian(small, small_faces)
    dense = scipy.linalg.eigh(L.toarray(), np.diag(mass), eigvals_only=True)
    np.testing.assert_allclose(
        spectral_embedding(L, mass, m=20).eigenvalues, dense[1:21], rtol=1e-8
    )


def test_metric_embedding_with_theta_zero_is_the_spectral_embedding(sphere):
    vertices, faces, e = sphere
    L, mass = surface_laplacian(vertices, faces)
    C = cotangent_affinity(L)
    assert (C != C.T).nnz == 0 and C.data.min() >= 0 and C.diagonal().max() == 0
    baseline = metric_embedding(C, None, theta=0.0, m=30, mass=mass)
    np.testing.assert_allclose(baseline.basis, e.basis, atol=1e-8)
    np.testing.assert_allclose(baseline.eigenvalues, e.eigenvalues, rtol=1e-8)


def test_metric_embedding_matches_a_dense_eigensolver():
    vertices, faces, _ = make_bumpy_sphere(subdivisions=2)  # 162 vertices
    L, _ = surface_laplacian(vertices, faces)
    C = cotangent_affinity(L)
    distances = np.linalg.norm(vertices[:, None] - vertices[None], axis=-1)
    S = salient_affinity(distances / distances.max())
    assert np.all(np.diag(S) == 0) and S.min() >= 0
    e = metric_embedding(C, S, theta=0.1, m=10)
    _orthonormal(e)  # E^T E = I and E perp 1 (eq. 4.2c)
    A = 0.9 * C.toarray() + 0.1 * S
    reference = scipy.linalg.eigh(np.diag(A.sum(axis=1)) - A, eigvals_only=True)
    np.testing.assert_allclose(e.eigenvalues, reference[1:11], rtol=1e-8)
    assert abs(reference[0]) < 1e-9


def test_graph_laplacian_rows_sum_to_zero_sparse_and_dense():
    A = np.array([[5.0, 1, 2], [1, 0, 3], [2, 3, 7]])
    for given in (A, sp.csr_matrix(A)):
        K = graph_laplacian(given)
        K = K.toarray() if sp.issparse(K) else K
        np.testing.assert_allclose(K, [[3, -1, -2], [-1, 4, -3], [-2, -3, 5]])


def test_embedding_bad_input_one_line():
    square = np.eye(5)
    cases = [
        (lambda: spectral_embedding(np.ones((3, 4))), "square"),
        (lambda: spectral_embedding(np.array([[1.0, 2], [0, 1]])), "symmetric"),
        (lambda: spectral_embedding(square * np.nan), "NaN"),
        (lambda: spectral_embedding(np.eye(5), m=10), "at least"),
        (lambda: spectral_embedding(np.eye(5), m=0), "positive integer"),
        (lambda: spectral_embedding(np.eye(8), mass=-np.ones(8), m=2), "mass"),
        (lambda: metric_embedding(square, square, theta=1.5), "theta"),
        (lambda: metric_embedding(square, None, theta=0.1), "needs the salient"),
        (lambda: metric_embedding(square, np.eye(4), theta=0.1), "but S is"),
        (lambda: graph_laplacian(-np.ones((3, 3))), "negative"),
        (lambda: salient_affinity(2 * np.ones((3, 3))), "[0, 1]"),
        (lambda: cotangent_affinity(np.ones((3, 3))), "positive off-diagonal"),
    ]
    for call, words in cases:
        with pytest.raises(InvalidInputError) as info:
            call()
        assert words in str(info.value) and "\n" not in str(info.value)


# --- matching -----------------------------------------------------------------------------


def test_a_shape_matched_to_itself_maps_every_vertex_to_itself(sphere):
    _, _, e = sphere
    np.testing.assert_array_equal(match(e, e), np.arange(e.n))


def test_self_match_on_a_mesh_too_small_to_subsample():
    sphere = trimesh.creation.icosphere(subdivisions=1)  # 42 vertices for 30 eigenvectors
    e = mesh_embedding(np.asarray(sphere.vertices) * [1.0, 1.3, 0.8], sphere.faces, m=30)
    np.testing.assert_array_equal(match(e, e), np.arange(42))


def test_rotated_permuted_copy_recovers_the_permutation(sphere, permuted):
    _, _, e = sphere
    _, _, perm, moved = permuted
    assert (match(e, moved) == perm).mean() > 0.99  # target vertex j is old vertex perm[j]
    assert (match(moved, e) == np.argsort(perm)).mean() > 0.99


def test_matching_handles_flipped_and_mixed_eigenvectors(sphere, permuted):
    _, _, e = sphere
    _, _, perm, moved = permuted
    signs = np.where(np.random.default_rng(5).random(moved.m) < 0.5, -1.0, 1.0)
    flipped = Embedding(moved.basis * signs, moved.eigenvalues, moved.mass)
    assert (match(e, flipped) == perm).mean() > 0.99
    mixed = moved.basis.copy()  # a rotation inside the first, nearly repeated, triple
    mixed[:, :3] = mixed[:, :3] @ random_rotation(2)
    mixed = Embedding(mixed, moved.eigenvalues, moved.mass)
    assert (match(e, mixed) == perm).mean() > 0.99
    # the sign patterns alone cannot express that rotation; the WKS hypothesis can
    assert (match(e, mixed, wks=False) == perm).mean() < 0.5


def test_match_accepts_plain_arrays_and_an_initial_map(sphere):
    _, _, e = sphere
    plain = e.basis * np.sqrt(e.mass)[:, None]  # Euclidean-orthonormal for a plain array
    plain, _ = np.linalg.qr(plain)
    assert match(plain, plain).shape == (e.n,)
    start = np.arange(e.n)
    np.testing.assert_array_equal(match(e, e, initial_map=start, sign_search=0, wks=False), start)
    np.testing.assert_array_equal(zoomout(e, e, start, 2), start)
    np.testing.assert_allclose(functional_from_map(e, e, start, 5), np.eye(5), atol=1e-12)


def test_wave_kernel_signature_is_sign_free_and_unit_norm(sphere):
    _, _, e = sphere
    w = wave_kernel_signature(e)
    assert w.shape == (e.n, 100) and np.all(w >= 0)
    np.testing.assert_allclose(e.mass @ w**2, 1.0)
    flipped = Embedding(-e.basis, e.eigenvalues, e.mass)
    np.testing.assert_allclose(wave_kernel_signature(flipped), w)


@pytest.fixture(scope="module")
def symmetric():
    """A shape symmetric about x = 0 (``mirror``), its mirror image and their embeddings."""
    vertices, faces, mirror = make_mirror_symmetric_sphere()
    reflected = vertices * [-1.0, 1.0, 1.0]  # vertex i of the image is vertex i reflected
    image_faces = faces[:, ::-1]  # wound so that the image's normals point outward too
    return {
        "mirror": mirror,
        "shape": (vertices, faces),
        "image": (reflected, image_faces),
        "embedding": mesh_embedding(vertices, faces),
        "image_embedding": mesh_embedding(reflected, image_faces),
    }


def test_orientation_agreement_is_one_for_a_rotation_and_minus_one_for_a_reflection(symmetric):
    shape = surface(*symmetric["shape"])
    image = surface(*symmetric["image"])
    mirror, identity = symmetric["mirror"], np.arange(shape.n)
    # exact for bijections between closed meshes: the degree of the map
    assert orientation_agreement(identity, shape, shape) == pytest.approx(1.0)
    assert orientation_agreement(mirror, shape, shape) == pytest.approx(-1.0)
    assert orientation_agreement(identity, shape, image) == pytest.approx(-1.0)
    assert orientation_agreement(mirror, shape, image) == pytest.approx(1.0)
    rotated = surface(symmetric["shape"][0] @ random_rotation(4).T, symmetric["shape"][1])
    assert orientation_agreement(identity, shape, rotated) == pytest.approx(1.0)
    # the faces' winding may be reversed as a whole, on either side
    inverted = surface(symmetric["image"][0], symmetric["shape"][1])
    assert inverted.volume == pytest.approx(-image.volume)
    assert orientation_agreement(mirror, shape, inverted) == pytest.approx(1.0)
    # noise mostly cancels; a scrambled map encloses little
    rng = np.random.default_rng(0)
    noisy = identity.copy()
    swap = rng.choice(shape.n, size=shape.n // 10, replace=False)
    noisy[swap] = rng.integers(0, shape.n, size=swap.size)
    assert orientation_agreement(noisy, shape, shape) > 0.5
    assert abs(orientation_agreement(rng.permutation(shape.n), shape, shape)) < 0.2


def test_orientation_tells_a_symmetric_shape_from_its_mirror_image(symmetric):
    e, image = symmetric["embedding"], symmetric["image_embedding"]
    mirror, identity = symmetric["mirror"], np.arange(e.n)
    # the image's Laplacian is the shape's, vertex for vertex: ``e`` embeds the image too, and
    # the intrinsic matcher maps it by the identity, which reflects it
    assert np.allclose(image.eigenvalues, e.eigenvalues)
    np.testing.assert_array_equal(match(e, e), identity)
    # with the surfaces, the orientation-keeping map: image vertex i sits where source vertex
    # mirror[i] is; the same embeddings with the shape's own surface give the identity
    to_image = {"source_surface": symmetric["shape"], "target_surface": symmetric["image"]}
    to_shape = {"source_surface": symmetric["shape"], "target_surface": symmetric["shape"]}
    assert (match(e, e, **to_image) == mirror).mean() > 0.99
    assert (match(e, image, **to_image) == mirror).mean() > 0.99
    assert (match(e, e, **to_shape) == identity).mean() > 0.99


def test_match_bad_input_one_line(sphere):
    _, _, e = sphere
    square = [[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    tetrahedron = (np.r_[np.eye(3), np.zeros((1, 3))], [[0, 1, 2], [0, 3, 1], [1, 3, 2], [0, 2, 3]])
    cases = [
        (lambda: match(e, np.ones(5)), "(n, m)"),
        (lambda: match(e, np.full((4, 3), np.nan)), "NaN"),
        (lambda: match(e, e, k_final=99), "k_final"),
        (lambda: match(e, e, sign_search=-1), "sign_search"),
        (lambda: match(e, e, source_descriptors=np.ones((e.n, 2))), "both shapes"),
        (
            lambda: match(
                e, e, source_descriptors=np.ones((e.n, 2)), target_descriptors=np.ones((e.n, 3))
            ),
            "pair",
        ),
        (lambda: match(e, e, initial_map=np.zeros(3, dtype=int)), "initial map"),
        (lambda: match(e, e, initial_map=np.full(e.n, e.n)), "initial map"),
        (lambda: match(e, e, sign_search=0, wks=False), "needs an initial map"),
        (lambda: e.truncated(31), "cannot keep"),
        (lambda: match(e, e, source_surface=sphere[:2]), "both shapes"),
        (lambda: match(e, e, source_surface=tetrahedron, target_surface=1), "one per row"),
        (lambda: match(e, e, source_surface=3, target_surface=3), "(vertices, faces)"),
        (lambda: surface(square, [[0, 1, 2], [0, 2, 3]]), "no volume"),
        (lambda: surface(square, [[0, 1, 4]]), "[0, 3]"),
        (
            lambda: orientation_agreement(np.zeros(2, dtype=int), *[surface(*tetrahedron)] * 2),
            "one source vertex id per target vertex",
        ),
        (lambda: match(Embedding(e.basis, e.eigenvalues[:3], e.mass), e), "do not fit"),
    ]
    for call, words in cases:
        with pytest.raises(InvalidInputError) as info:
            call()
        assert words in str(info.value) and "\n" not in str(info.value)


# --- evaluation ---------------------------------------------------------------------------


def test_geodesic_error_of_the_true_map_is_zero_and_of_a_shifted_map_known():
    vertices, faces = _grid(9, 0.25)  # 2 x 2 square: area 4, sqrt(area) 2
    assert surface_area(vertices, faces) == pytest.approx(4.0)
    exact = GeodesicDistances(vertices, faces, "exact")
    identity = np.arange(81)
    points = np.arange(81)
    assert np.all(geodesic_errors(identity, points, points, exact, 4.0) == 0.0)
    # map each vertex (i, j) with i < 6, j < 5 to (i + 3, j + 4): distance 0.25 * 5 = 1.25
    shifted = identity.copy()
    inner = np.array([i * 9 + j for i in range(6) for j in range(5)])
    shifted[inner] = inner + 3 * 9 + 4
    errors = geodesic_errors(shifted, inner, inner, exact, 4.0)
    np.testing.assert_allclose(errors, 1.25 / 2.0, rtol=1e-9)
    heat = GeodesicDistances(vertices, faces, "heat")  # approximate: within 15 % on this grid
    np.testing.assert_allclose(geodesic_errors(shifted, inner, inner, heat, 4.0), 0.625, rtol=0.15)
    assert np.all(geodesic_errors(identity, points, points, heat, 4.0) == 0.0)


def test_cumulative_curve_is_monotone_and_reaches_one():
    errors = np.random.default_rng(0).uniform(0, 0.2, 500)
    curve = cumulative_curve(errors)
    assert curve.shape == THRESHOLDS.shape
    assert np.all(np.diff(curve) >= 0) and curve[-1] == 1.0 and 0 <= curve[0] < 0.01
    np.testing.assert_allclose(
        cumulative_curve([0.0, 0.1, 0.3], [0.0, 0.1, 0.2]), [1 / 3, 2 / 3, 2 / 3]
    )


def _grid_cases():
    vertices, faces = _grid(9, 0.25)
    identity = np.arange(81)
    mirror = (identity // 9) * 9 + (8 - identity % 9)  # (i, j) -> (i, 8 - j)
    cases = [
        MatchingCase("a", "b", identity, identity, identity, mirror, seconds=0.5),
        MatchingCase("a", "c", mirror, identity, identity, mirror, seconds=1.5),
    ]
    return cases, {"a": (vertices, faces)}


def test_evaluate_pairs_reports_per_pair_and_summary_as_json(tmp_path):
    cases, meshes = _grid_cases()
    results = evaluate_pairs(cases, meshes, method="exact")
    json.loads(json.dumps(results))
    first, second = results["pairs"]
    assert first["mean_error"] == 0.0 and first["curve"][0] == 1.0
    assert not first["symmetric"]["flipped"]
    assert second["mean_error"] > 0.1  # the mirror map is wrong ...
    assert second["symmetric"]["flipped"] and second["symmetric"]["mean_error"] == 0.0  # ... or not
    summary = results["summary"]
    assert summary["pairs"] == 2 and summary["seconds_per_pair"] == 1.0
    assert summary["mean_error"] == pytest.approx(second["mean_error"] / 2)
    assert summary["symmetric"] == {**summary["symmetric"], "flipped_pairs": 1, "mean_error": 0.0}
    assert summarise(results["pairs"]) == summary
    table = markdown_table({"spectral": summary})
    assert table.count("\n") == 3 and "| spectral | 2 |" in table
    assert write_json(results, tmp_path / "r.json").is_file()
    assert (
        (write_markdown({"spectral": summary}, tmp_path / "r.md", "T"))
        .read_text()
        .startswith("# T")
    )
    png = write_curve_plot({"spectral": summary}, tmp_path / "c.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_evaluation_bad_input_one_line(tmp_path):
    vertices, faces = _grid(4, 1.0)
    exact = GeodesicDistances(vertices, faces, "exact")
    ids = np.arange(16)
    cases = [
        (lambda: GeodesicDistances(vertices, faces, "fast"), "geodesic method"),
        (lambda: exact.between(ids, ids[:3]), "equal"),
        (lambda: geodesic_errors(ids, ids, ids + 1, exact, 1.0), "source points"),
        (lambda: geodesic_errors(ids, ids, ids, exact, 0.0), "area"),
        (lambda: geodesic_errors(ids * 2, ids, ids, exact, 1.0), "predicted map"),
        (lambda: cumulative_curve([]), "no errors"),
        (lambda: evaluate_pairs([], {}), "no pairs"),
        (lambda: evaluate_pairs(_grid_cases()[0], _grid_cases()[1], [0.2, 0.1]), "increasing"),
        (lambda: write_curve_plot({"x": {"curve": [0, 1]}}, tmp_path / "c.png"), "curve has"),
    ]
    for call, words in cases:
        with pytest.raises(InvalidInputError) as info:
            call()
        assert words in str(info.value) and "\n" not in str(info.value)
    assert not (tmp_path / "c.png").exists()


def test_matching_and_evaluation_end_to_end_on_a_small_mesh(sphere, permuted):
    vertices, faces, e = sphere
    _, _, perm, moved = permuted
    predicted = match(e, moved)
    case = MatchingCase("sphere", "copy", predicted, np.arange(len(perm)), perm)
    results = evaluate_pairs([case], {"sphere": (vertices, faces)})
    assert results["summary"]["mean_error"] < 1e-3
    assert trimesh.Trimesh(vertices, faces).is_watertight


def test_embeddings_matched_without_their_surfaces_warn_of_mirror_images():
    from shapemetric.matching.correspond import IntrinsicMatchWarning

    vertices, faces, _ = make_bumpy_sphere(subdivisions=2)
    embedding = mesh_embedding(vertices, faces, m=10)
    with pytest.warns(IntrinsicMatchWarning, match="mirror image"):
        match(embedding, embedding)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        match(embedding, embedding, intrinsic=True)
        match(
            embedding, embedding, source_surface=(vertices, faces), target_surface=(vertices, faces)
        )
