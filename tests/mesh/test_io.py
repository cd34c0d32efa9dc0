"""Validation, loading, normalisation, sampling and interpolation."""

import numpy as np
import pytest
import trimesh

from shapemetric import InvalidInputError, load_shape, validate_shape
from shapemetric.data import BUNNY
from shapemetric.mesh.interpolate import gaussian_interpolate
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.sampling import sample_surface, surface_lattice
from tests.shapes import make_bumpy_sphere, random_rotation


def tetrahedron():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return v, f


@pytest.mark.parametrize(
    "vertices, faces, message",
    [
        (np.zeros((5, 2)), None, "vertices should have shape"),
        (np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 1]]), None, "NaN or inf"),
        (np.array([[0.0, 0, 0], [1, 0, 0], [0, np.inf, 0], [0, 0, 1]]), None, "NaN or inf"),
        (np.eye(3), None, "at least 4 points"),
        (tetrahedron()[0], np.array([[0, 1, 4]]), "face indices should be in"),
        (tetrahedron()[0], np.array([[0, 1, -1]]), "face indices should be in"),
        (tetrahedron()[0], np.array([[0, 1]]), "faces should have shape"),
        (np.zeros((4, 3)), tetrahedron()[1], "zero total surface area"),
        (tetrahedron()[0], np.array([[0, 1, 2]]), "at least 4 points"),
    ],
)
def test_invalid_shapes_are_refused_with_a_named_problem(vertices, faces, message):
    with pytest.raises(InvalidInputError, match=message):
        validate_shape(vertices, faces)


def test_degenerate_faces_and_unreferenced_vertices_are_counted_not_fatal():
    v, f = tetrahedron()
    v = np.vstack([v, [[5.0, 5.0, 5.0]]])  # vertex 4 used by no face
    f = np.vstack([f, [[0, 0, 1]], [[0, 1, 1]]])  # two degenerate faces
    v_before, f_before = v.copy(), f.copy()
    shape = validate_shape(v, f)
    assert shape.dropped_faces == 2
    assert shape.unreferenced.tolist() == [False] * 4 + [True]
    assert len(shape.faces) == 4
    np.testing.assert_array_equal(v, v_before)  # inputs untouched
    np.testing.assert_array_equal(f, f_before)
    shape.vertices[0] = 99.0  # and not aliased
    assert v[0, 0] == 0.0


def test_load_keeps_vertex_order_and_reads_point_clouds(tmp_path):
    shape = load_shape(BUNNY)
    raw = trimesh.load(BUNNY, process=False)
    np.testing.assert_array_equal(shape.vertices, np.asarray(raw.vertices))
    np.testing.assert_array_equal(shape.faces, np.asarray(raw.faces))
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, shape.vertices)
    assert load_shape(cloud).is_point_cloud
    ply_cloud = tmp_path / "cloud.ply"
    trimesh.PointCloud(shape.vertices).export(ply_cloud)
    loaded = load_shape(ply_cloud)
    assert loaded.is_point_cloud and len(loaded.vertices) == len(shape.vertices)


def _same_arrays(read, reference):
    assert read is not None
    for ours, theirs in zip(read, reference, strict=True):
        assert type(ours) is np.ndarray and ours.dtype == theirs.dtype
        np.testing.assert_array_equal(ours, theirs)


def test_binary_ply_is_read_by_plyfile_as_trimesh_reads_it(tmp_path):
    """The plyfile path (``mesh.io._read_ply``) gives trimesh's arrays exactly: the bundled
    bunny, a mesh with normals and colours beside its positions, big-endian, and points alone."""
    from shapemetric.mesh import io

    _same_arrays(io._read_ply(BUNNY), io._read_with_trimesh(BUNNY))
    vertices, faces, _ = make_bumpy_sphere(subdivisions=2)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    mesh.visual.vertex_colors = np.tile([200, 10, 10, 255], (len(vertices), 1))
    extra = tmp_path / "coloured.ply"
    extra.write_bytes(trimesh.exchange.ply.export_ply(mesh, vertex_normal=True))
    _same_arrays(io._read_ply(extra), io._read_with_trimesh(extra))
    import plyfile

    big = tmp_path / "big_endian.ply"
    plyfile.PlyData(plyfile.PlyData.read(str(extra)).elements, byte_order=">").write(str(big))
    _same_arrays(io._read_ply(big), io._read_with_trimesh(extra))
    cloud = tmp_path / "cloud.ply"
    trimesh.PointCloud(vertices).export(cloud)
    read = io._read_ply(cloud)
    assert read[1].shape == (0, 3)
    _same_arrays(read, io._read_with_trimesh(cloud))
    assert load_shape(cloud).is_point_cloud


def test_other_ply_content_goes_to_trimesh(tmp_path):
    """Text PLY, polygons other than triangles and files plyfile cannot read are trimesh's:
    ``_read_ply`` declines them and ``load_shape`` reads them as trimesh does."""
    from shapemetric.mesh import io

    vertices, faces, _ = make_bumpy_sphere(subdivisions=1)
    text = tmp_path / "text.ply"
    text.write_bytes(trimesh.exchange.ply.export_ply(trimesh.Trimesh(vertices, faces), "ascii"))
    quads = tmp_path / "quads.ply"
    quads.write_text(
        "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n"
        "property float y\nproperty float z\nelement face 1\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    with open(quads, "ab") as file:
        file.write(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], "<f4").tobytes())
        file.write(bytes([4]) + np.arange(4, dtype="<i4").tobytes())
    for path in (text, quads):
        assert io._read_ply(path) is None
        shape = load_shape(path)
        reference = trimesh.load(path, process=False)
        np.testing.assert_array_equal(shape.faces, np.asarray(reference.faces))
    assert load_shape(quads).faces.shape == (2, 3)  # trimesh splits the quad in two


def test_reading_a_binary_ply_does_not_import_trimesh():
    """The point of the plyfile path: a fresh interpreter reading the bundled bunny leaves
    trimesh (a quarter of a second to import) out."""
    import subprocess
    import sys

    script = (
        "import sys; from shapemetric import load_shape; from shapemetric.data import BUNNY; "
        "load_shape(BUNNY); print('trimesh' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"


@pytest.mark.parametrize(
    "content, message",
    [
        (b"", "empty"),
        (b"this is not a mesh\n" * 10, "not a readable mesh"),
        (
            b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\n"
            b"property float y\nproperty float z\nend_header\n" + b"\0" * 50,
            "not a readable",
        ),
    ],
)
def test_unreadable_files_are_refused(tmp_path, content, message):
    path = tmp_path / "bad.ply"
    path.write_bytes(content)
    with pytest.raises(InvalidInputError, match=message):
        load_shape(path)


def test_missing_file_is_refused(tmp_path):
    with pytest.raises(InvalidInputError, match="no such file"):
        load_shape(tmp_path / "absent.off")


def test_normalised_shape_is_invariant_to_similarity_transforms():
    v, f, _ = make_bumpy_sphere(3)
    reference = normalising_frame(validate_shape(v, f)).apply(v)
    moved = 7.5 * v @ random_rotation(11).T + np.array([3.0, -1.0, 20.0])
    normalised = normalising_frame(validate_shape(moved, f)).apply(moved)
    np.testing.assert_allclose(normalised, reference, atol=1e-9)
    half_diagonal = 0.5 * np.linalg.norm(reference.max(axis=0) - reference.min(axis=0))
    assert half_diagonal == pytest.approx(1.0)


def test_normalisation_centres_the_area_weighted_centroid():
    v, f, _ = make_bumpy_sphere(3)
    shape = validate_shape(v + 2.0, f)
    frame = normalising_frame(shape)
    mesh = trimesh.Trimesh(frame.apply(shape.vertices), f, process=False)
    np.testing.assert_allclose(mesh.triangles_center.T @ mesh.area_faces / mesh.area, 0, atol=1e-9)
    np.testing.assert_allclose(frame.axes @ frame.axes.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame.axes) == pytest.approx(1.0)


def test_samples_lie_on_the_surface_and_repeat_with_the_seed():
    v, f, _ = make_bumpy_sphere(3)
    a, b = sample_surface(v, f, 300, seed=3), sample_surface(v, f, 300, seed=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, sample_surface(v, f, 300, seed=4))
    triangles = np.repeat(v[f][None], len(a), axis=0).reshape(-1, 3, 3)
    points = np.repeat(a, len(f), axis=0)
    closest = trimesh.triangles.closest_point(triangles, points)
    distance = np.linalg.norm(closest - points, axis=1).reshape(len(a), len(f)).min(axis=1)
    assert distance.max() < 1e-9


def test_samples_are_area_weighted():
    # two unit squares, one scaled by 3: it holds 9/10 of the area
    square = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    v = np.vstack([square, 3 * square + [5, 0, 0]])
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    points = sample_surface(v, f, 20000, seed=0)
    assert np.mean(points[:, 0] > 4) == pytest.approx(0.9, abs=0.01)


def test_lattice_covers_large_triangles_densely():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    points, owners = surface_lattice(v, np.array([[0, 1, 2]]), 0.05)
    assert np.all(owners == 0)
    probe = np.random.default_rng(0).dirichlet(np.ones(3), size=2000) @ v
    gap = np.min(np.linalg.norm(probe[:, None] - points[None], axis=2), axis=1)
    assert gap.max() < 0.05


def _slow_gaussian_interpolate(samples, values, targets, sigma):
    out = []
    for t in targets:
        d = np.linalg.norm(samples - t, axis=1)
        near = d < 3 * sigma
        if near.any():
            w = np.exp(-0.5 * (d[near] / sigma) ** 2)
            out.append(np.sum(w * values[near]) / w.sum())
        else:
            out.append(values[np.argmin(d)])
    return np.array(out)


def test_fast_interpolation_equals_the_obvious_loop():
    rng = np.random.default_rng(0)
    samples = rng.uniform(size=(3000, 3))
    values = rng.uniform(size=3000)
    targets = np.vstack([rng.uniform(size=(400, 3)), [[5.0, 5.0, 5.0]]])  # last: no neighbour
    fast = gaussian_interpolate(samples, values, targets, sigma=0.04)
    np.testing.assert_allclose(fast, _slow_gaussian_interpolate(samples, values, targets, 0.04))


def test_interpolation_of_a_constant_is_that_constant():
    rng = np.random.default_rng(1)
    samples = rng.uniform(size=(500, 3))
    out = gaussian_interpolate(samples, np.full(500, 0.3), rng.uniform(size=(50, 3)), sigma=0.1)
    np.testing.assert_allclose(out, 0.3)
