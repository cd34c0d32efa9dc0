"""How a posed body carries itself, read from its mesh (`human.posture`)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shapemetric.human.posture import body_parts, torso_lean

from .conftest import identity_poses


def _torso():
    """A torso of points standing straight (anny's axes: left +x, front -y, up +z): a pelvis
    ring at the origin, its halves left and right, and a chest ring 0.4 m above."""
    angle = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.stack([0.15 * np.cos(angle), 0.1 * np.sin(angle), np.zeros_like(angle)], axis=1)
    vertices = np.concatenate([ring, ring + [0, 0, 0.4]])
    parts = {
        "pelvis": np.arange(12),
        "chest": np.arange(12, 24),
        "left_pelvis": np.flatnonzero(ring[:, 0] > 0.01),
        "right_pelvis": np.flatnonzero(ring[:, 0] < -0.01),
    }
    return vertices, parts


@pytest.mark.parametrize("degrees", [-40.0, -10.0, 0.0, 15.0, 60.0])
def test_a_torso_turned_back_about_its_left_axis_leans_back_by_as_much(degrees):
    vertices, parts = _torso()
    back = Rotation.from_euler("x", -degrees, degrees=True)  # +x turned by -a: chest to +y
    assert torso_lean(back.apply(vertices), parts) == pytest.approx(degrees, abs=1e-9)


def test_the_lean_does_not_depend_on_heading_place_or_sideways_tilt():
    vertices, parts = _torso()
    back = Rotation.from_euler("x", -20, degrees=True).apply(vertices)
    for heading in (35.0, 120.0, -170.0):
        turned = Rotation.from_euler("z", heading, degrees=True).apply(back) + [3.0, -2.0, 1.0]
        assert torso_lean(turned, parts) == pytest.approx(20.0, abs=1e-9)
    sideways = Rotation.from_euler("y", 25, degrees=True).apply(vertices)
    assert torso_lean(sideways, parts) == pytest.approx(0.0, abs=1e-9)
    many = torso_lean(np.stack([vertices, back]), parts)
    assert many.shape == (2,) and many[1] == pytest.approx(20.0, abs=1e-9)


def test_a_posed_body_stands_over_its_feet(anny, anny_bodies, cmu):
    """A step whose standing leg is flexed forward at the hip: with its root level (as the
    prior's poses have it) the torso stands as CMU's rest trunk does whatever the legs do,
    the standing foot in front of it (it would fall backwards); balanced, the body leans
    forward over that foot (by about 25 degrees here). A body in CMU's rest pose, balanced,
    keeps its rest lean within a few degrees."""
    from shapemetric.human import load_prior
    from shapemetric.human.export import pose_bodies

    bodies, rigs = anny_bodies
    body = bodies.vertices[0]
    parts = body_parts(rigs[0], body)
    prior = load_prior()  # the bundled one: its skeleton is CMU's (`cmu`)
    step = identity_poses(cmu, 2)
    turn = {"RightUpLeg": -25.0, "LeftUpLeg": 10.0, "LeftLeg": 90.0}
    for name, degrees in turn.items():
        step[0, cmu.names.index(name)] = Rotation.from_euler("x", degrees, degrees=True).as_matrix()
    two = np.stack([body, body])
    level = pose_bodies(prior, two, step, model=anny, balance=False)
    balanced = pose_bodies(prior, two, step, model=anny)
    rest = torso_lean(body, parts)
    level_lean = torso_lean(level.posed, parts) - rest
    balanced_lean = torso_lean(balanced.posed, parts) - rest
    assert balanced_lean[0] < level_lean[0] - 15
    assert abs(balanced_lean[1]) < 3  # CMU's rest pose, balanced
    assert np.array_equal(balanced.rotations[:, 1:], step[:, 1:])
