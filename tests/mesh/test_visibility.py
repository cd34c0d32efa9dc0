"""Ray visibility through the distance field: known answers on a sphere and in a cup."""

import numpy as np
import pytest
import trimesh

from shapemetric import InvalidInputError
from shapemetric.mesh.distance_field import gaussian_distance_field
from shapemetric.mesh.visibility import ray_visibility, sphere_directions, view_directions


def _field(vertices, faces, resolution=96):
    return gaussian_distance_field(vertices, faces, resolution, margin=0.1)


def test_directions_are_unit_and_the_lattice_is_balanced():
    d = view_directions()
    assert d.shape == (14, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    s = sphere_directions(200)
    np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1.0)
    assert np.linalg.norm(s.mean(axis=0)) < 0.01


@pytest.mark.parametrize("cloud", [False, True])
def test_a_sphere_point_sees_out_above_its_horizon_and_not_below(cloud):
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.9)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    field = _field(v, None if cloud else f)
    points = v[np.argsort(-v @ np.array([0.3, 0.5, 0.81]))[:40]]
    normals = points / np.linalg.norm(points, axis=1, keepdims=True)
    directions = sphere_directions(64)
    seen = ray_visibility(field, points, directions)
    cosine = normals @ directions.T
    # well above the horizon every ray leaves; below it every ray crosses the solid
    assert seen[cosine > 0.6].all()
    assert not seen[cosine < -0.1].any()


def test_the_floor_of_a_cup_sees_up_only_between_its_walls():
    # an open box: floor at z = 0, walls to z = 1, no lid
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    box.apply_translation((0.0, 0.0, 0.5))
    keep = box.face_normals[:, 2] < 0.5  # drop the lid
    v, f = np.asarray(box.vertices), np.asarray(box.faces)[keep]
    mesh = trimesh.Trimesh(v, f, process=False).subdivide().subdivide()
    field = _field(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    floor = np.array([[0.0, 0.0, 0.0], [0.1, -0.1, 0.0]])
    seen = ray_visibility(field, floor, view_directions())
    up = view_directions()[:, 2]
    # upwards only +z gets out (the upward diagonals hit the walls); the walls are a sheet, so
    # below the floor is outside and every downward ray leaves
    expected = (up > 0.99) | (up < 0)
    np.testing.assert_array_equal(seen, np.tile(expected, (2, 1)))


def test_rays_grazing_a_plane_are_blocked_below_about_30_degrees():
    plane = (
        trimesh.Trimesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]])
        .subdivide()
        .subdivide()
    )
    field = _field(np.asarray(plane.vertices), np.asarray(plane.faces))
    elevation = np.radians([10.0, 25.0, 36.0, 60.0, 90.0])
    directions = np.stack([np.cos(elevation), 0 * elevation, np.sin(elevation)], axis=1)
    seen = ray_visibility(field, np.zeros((1, 3)), directions)[0]
    # asin(1.55 / 3) = 31 degrees at the default start and threshold
    np.testing.assert_array_equal(seen, [False, False, True, True, True])


def test_bad_threshold_and_shapes_are_refused():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    field = _field(np.asarray(sphere.vertices), np.asarray(sphere.faces), 32)
    with pytest.raises(InvalidInputError, match="threshold"):
        ray_visibility(field, sphere.vertices, view_directions(), threshold=1.5)
    with pytest.raises(InvalidInputError, match="shape"):
        ray_visibility(field, np.zeros((3, 2)), view_directions())
    with pytest.raises(InvalidInputError, match="count"):
        sphere_directions(0)
    with pytest.raises(InvalidInputError, match="zero length"):
        ray_visibility(field, sphere.vertices, np.zeros((1, 3)))
    with pytest.raises(InvalidInputError, match="finite"):
        ray_visibility(field, np.full((1, 3), np.nan), view_directions())
    with pytest.raises(InvalidInputError, match="start"):
        ray_visibility(field, sphere.vertices, view_directions(), start=1e6)


def test_the_early_march_gives_the_full_march_bit_for_bit():
    """Rays dropped once blocked or a voxel past the grid (``_early_march``) see exactly what
    marching every step does, on the bundled bunny's field (points on its surface, in front
    of it and near the grid's faces) and on a field whose rim blocks, which marches it all."""
    from shapemetric.data import BUNNY
    from shapemetric.mesh import visibility
    from shapemetric.mesh.distance_field import DistanceField
    from shapemetric.mesh.io import load_shape
    from shapemetric.mesh.normalise import normalising_frame

    shape = load_shape(BUNNY)
    points = normalising_frame(shape).apply(shape.vertices)
    field = _field(points, shape.faces)
    rng = np.random.default_rng(0)
    near_faces = field.origin + field.spacing * (
        rng.random((50, 3)) * (np.asarray(field.values.shape) - 1)
    )
    near_faces[:, 0] = field.origin[0] + 0.5 * field.spacing  # by the grid's first face
    marched = np.vstack([points[::7], points[:20] * 0.3, near_faces])
    directions = np.vstack([view_directions(), sphere_directions(40)])
    steps = field.spacing * np.arange(3.0, np.linalg.norm(field.values.shape) + 1.0)
    full = visibility._full_march(field, marched, directions, steps, 0.3)
    assert 0.05 < full.mean() < 0.95  # both answers occur
    np.testing.assert_array_equal(ray_visibility(field, marched, directions), full)
    for chunk in (1, 5, 1000):  # however many steps a round takes
        visibility_chunk = visibility.RAY_CHUNK
        try:
            visibility.RAY_CHUNK = chunk
            early = visibility._early_march(field, marched, directions, steps, 0.3)
        finally:
            visibility.RAY_CHUNK = visibility_chunk
        np.testing.assert_array_equal(early, full)
    rim = DistanceField(np.ones((8, 8, 8), np.float32), np.zeros(3), 0.25, 1.0)
    inside = np.full((3, 3), 1.0)
    assert visibility._boundary_peak(rim.values) >= 0.3
    assert not ray_visibility(rim, inside, view_directions()).any()
