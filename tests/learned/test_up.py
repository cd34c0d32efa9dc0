"""The up axis of the learned metric's orientation-dependent inputs (``learned.up``)."""

from __future__ import annotations

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.learned.features import FeatureSettings
from shapemetric.learned.up import (
    AXES,
    auto_up,
    check_up,
    direction,
    reoriented,
    up_rotation,
    up_scores,
)
from shapemetric.mesh.validate import validate_shape
from tests.shapes import make_bumpy_sphere

ORIENTED = FeatureSettings(
    shells=4, bands=4, outer_radius=0.5, grid=40, extra=("height", "normal", "visibility")
)


@pytest.mark.parametrize("up", AXES)
@pytest.mark.parametrize("to", AXES)
def test_the_up_rotation_is_proper_and_takes_up_to_the_target(up, to):
    rotation = up_rotation(up, to)
    np.testing.assert_array_equal(rotation @ direction(up), direction(to))
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    assert set(np.unique(rotation)) <= {-1.0, 0.0, 1.0}  # a signed permutation: exact


def test_a_z_up_mesh_is_turned_as_a_quarter_turn_about_x():
    # z-up (x, y, z) read y-up is (x, z, -y): the turn every z-up exporter makes
    np.testing.assert_array_equal(up_rotation("z", "y") @ [1.0, 2.0, 3.0], [1.0, 3.0, -2.0])


@pytest.mark.parametrize("text", ["w", "", "xy", "1", "up", "--y"])
def test_an_up_that_is_not_an_axis_is_refused(text):
    with pytest.raises(InvalidInputError, match="up axis should be one of"):
        check_up(text)


def test_up_names_are_read_loosely_but_not_guessed():
    assert check_up("Z") == "z" and check_up("+x") == "x" and check_up(" -y ") == "-y"
    assert check_up("AUTO") == "auto"
    with pytest.raises(InvalidInputError, match="not a direction"):
        direction("auto")


def _standing_shape():
    """A bumpy sphere on a flat square base, y-up."""
    vertices, faces, _ = make_bumpy_sphere(3)
    vertices = vertices + [0.0, 1.2, 0.0]
    grid = np.linspace(-1.0, 1.0, 9)
    gx, gz = np.meshgrid(grid, grid)
    base = np.stack([gx.ravel(), np.zeros(gx.size), gz.ravel()], axis=1)
    quads = [(i * 9 + j, i * 9 + j + 1, (i + 1) * 9 + j) for i in range(8) for j in range(8)]
    quads += [
        (i * 9 + j + 1, (i + 1) * 9 + j + 1, (i + 1) * 9 + j) for i in range(8) for j in range(8)
    ]
    faces = np.vstack([faces, np.asarray(quads) + len(vertices)])
    return validate_shape(np.vstack([vertices, base]), faces)


@pytest.mark.parametrize("up", AXES)
def test_auto_up_finds_the_base_of_a_standing_shape_in_any_of_the_six_poses(up):
    shape = reoriented(_standing_shape(), "y", up)  # now ``up``-up
    assert auto_up(shape) == up
    scores = up_scores(shape)
    np.testing.assert_allclose(scores[:3], -scores[3:])


def test_reoriented_keeps_the_vertex_order_and_the_faces():
    shape = _standing_shape()
    turned = reoriented(shape, "z", "y")
    np.testing.assert_array_equal(turned.faces, shape.faces)
    np.testing.assert_array_equal(turned.vertices[:, 1], shape.vertices[:, 2])
    assert reoriented(shape, "y", "y") is shape


torch = pytest.importorskip("torch")

from shapemetric.learned.store import LearnedMetric, NetworkSettings, build_network  # noqa: E402


def _oriented_model(seed=0):
    network = NetworkSettings(hidden=12, layers=2)
    torch.manual_seed(seed)
    return LearnedMetric(ORIENTED, network, build_network(ORIENTED, network).float())


@pytest.mark.parametrize("up", ["z", "-x", "-y"])
def test_a_turned_mesh_read_with_its_up_gives_the_original_map(up):
    shape = validate_shape(*make_bumpy_sphere(3)[:2])
    turned = reoriented(shape, "y", up)  # the same mesh, ``up``-up
    learned = _oriented_model()
    original = learned.saliency(shape, points=200, sweeps=2)
    given = learned.saliency(turned, points=200, sweeps=2, up=up)
    assert given.up == up and original.up == "y"
    for k in range(2):
        np.testing.assert_array_equal(original.ids[k], given.ids[k])
        np.testing.assert_allclose(given.point_values[k], original.point_values[k], atol=1e-6)
    # the carried maps agree up to the rounding of the normalising frame (a vertex halfway
    # between two points may take either's value)
    assert np.corrcoef(given.values, original.values)[0, 1] > 0.99
    assert np.abs(given.values - original.values).mean() < 0.005
    # read as y-up (the model's default) its inputs differ, and so does the map
    assumed = learned.saliency(turned, points=200, sweeps=2)
    assert np.corrcoef(assumed.values, original.values)[0, 1] < 0.5
    # the model told the up once (the CLI's --up) reads it the same way
    np.testing.assert_allclose(learned.with_up(up).saliency(turned, 200).values, given.values)


def test_a_model_records_the_up_it_assumes_and_refuses_a_bad_one(tmp_path):
    from shapemetric.learned.store import load_model

    learned = _oriented_model().with_up("z")
    assert learned.shape_up == "z" and learned.model_up == "y"
    learned.save(tmp_path / "m")
    loaded = load_model(tmp_path / "m")
    assert loaded.shape_up == "z" and loaded.with_up("x").shape_up == "x"
    with pytest.raises(InvalidInputError, match="up axis should be one of"):
        loaded.with_up("sideways")
    auto = loaded.with_up("auto").saliency(_standing_shape(), points=100, sweeps=1)
    assert auto.up == "y"
