"""Self-intersection of meshes and of posed bodies: the fast test against an obvious one."""

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.human import intersection as I


def _slow_pairs(vertices, faces):
    """Every pair of faces sharing no vertex, tested by the obvious construction: each edge of
    one cut with the other's plane, the cut point inside it by barycentric coordinates."""

    def edge_hits(tri, other):
        a, b, c = other
        normal = np.cross(b - a, c - a)
        for k in range(3):
            p, q = tri[k], tri[(k + 1) % 3]
            dp, dq = normal @ (p - a), normal @ (q - a)
            if dp * dq >= 0:
                continue
            x = p + (q - p) * dp / (dp - dq)
            m = np.array([b - a, c - a]).T
            u, v = np.linalg.lstsq(m, x - a, rcond=None)[0]
            if u >= 0 and v >= 0 and u + v <= 1:
                return True
        return False

    found = []
    for i in range(len(faces)):
        for j in range(i + 1, len(faces)):
            if set(faces[i]) & set(faces[j]):
                continue
            ti, tj = vertices[faces[i]], vertices[faces[j]]
            if edge_hits(ti, tj) or edge_hits(tj, ti):
                found.append((i, j))
    return np.array(found, dtype=np.int64).reshape(-1, 2)


def _soup(n, seed, size=0.25):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 1, size=(n, 1, 3))
    vertices = (centres + size * rng.normal(size=(n, 3, 3))).reshape(-1, 3)
    return vertices, np.arange(3 * n).reshape(n, 3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_intersecting_pairs_are_those_of_the_obvious_test(seed):
    vertices, faces = _soup(120, seed)
    fast = I.intersecting_pairs(vertices, faces)
    slow = _slow_pairs(vertices, faces)
    assert len(slow) > 20  # the soup is dense enough to test something
    np.testing.assert_array_equal(fast, slow)


def test_the_broad_phase_keeps_every_overlapping_pair_once():
    vertices, faces = _soup(150, 3, size=0.1)
    pairs = I.candidate_pairs(vertices, faces)
    corners = vertices[faces]
    low, high = corners.min(1), corners.max(1)
    i, j = np.triu_indices(len(faces), 1)
    overlap = np.all((low[i] <= high[j]) & (low[j] <= high[i]), axis=1)
    np.testing.assert_array_equal(pairs, np.stack([i[overlap], j[overlap]], axis=1))


def test_faces_sharing_a_vertex_are_never_counted():
    # two triangles through one vertex, crossing each other along a segment from it
    vertices = np.array(
        [[0, 0, 0], [1, -1, 0.5], [1, 1, 0.5], [1, 0.2, -1], [1, 0.2, 1.0], [5, 5, 5]], float
    )
    crossing = np.array([[0, 1, 2], [0, 3, 4]])
    assert len(I.intersecting_pairs(vertices, crossing)) == 0
    moved = vertices.copy()
    moved[5] = [0, 0.1, 0]  # the same second triangle, no longer through the first's vertex
    assert len(I.intersecting_pairs(moved, np.array([[0, 1, 2], [5, 3, 4]]))) == 1


def test_a_closed_surface_does_not_intersect_itself_and_two_overlapping_ones_do():
    trimesh = pytest.importorskip("trimesh")
    sphere = trimesh.creation.icosphere(subdivisions=3)
    assert I.self_intersection(sphere.vertices, sphere.faces) == 0
    apart = trimesh.util.concatenate([sphere, sphere.copy().apply_translation([2.5, 0, 0])])
    assert I.self_intersection(apart.vertices, apart.faces) == 0
    both = trimesh.util.concatenate([sphere, sphere.copy().apply_translation([1.0, 0, 0])])
    mask = I.intersecting_faces(both.vertices, both.faces)
    assert 0 < mask.mean() < 0.2
    # the faces found cross the other sphere: their corners lie on both sides of it
    centre = np.where(np.arange(len(both.faces)) < len(sphere.faces), 1.0, 0.0)
    radius = np.linalg.norm(both.vertices[both.faces] - [0, 0, 0], axis=2)
    shifted = np.linalg.norm(both.vertices[both.faces] - [1.0, 0, 0], axis=2)
    other = np.where(centre[:, None] == 1.0, shifted, radius)  # distance to the other centre
    crossing = (other.min(1) < 1.0 + 0.05) & (other.max(1) > 1.0 - 0.05)
    assert np.all(crossing[mask])


def test_intersections_do_not_depend_on_placement_or_scale():
    vertices, faces = _soup(100, 4)
    found = I.intersecting_pairs(vertices, faces)
    q, _ = np.linalg.qr(np.random.default_rng(5).normal(size=(3, 3)))
    moved = 37.0 * vertices @ q.T + np.array([1e3, -2e3, 5e2])
    np.testing.assert_array_equal(I.intersecting_pairs(moved, faces), found)


def test_bad_meshes_are_refused():
    vertices, faces = _soup(3, 0)
    with pytest.raises(InvalidInputError):
        I.self_intersection(vertices[:, :2], faces)
    with pytest.raises(InvalidInputError):
        I.self_intersection(vertices, faces + 100)
    bad = vertices.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InvalidInputError):
        I.self_intersection(bad, faces)
    assert I.self_intersection(vertices[:3], faces[:1]) == 0


def _tube(length=1.0, radius=0.03, rings=120, around=12):
    """A closed tube along x (a body part), rings of vertices and a capped centre each end."""
    x = np.linspace(0, length, rings)
    angle = np.linspace(0, 2 * np.pi, around, endpoint=False)
    ring = np.stack([np.zeros(around), radius * np.cos(angle), radius * np.sin(angle)], 1)
    vertices = np.concatenate([(ring + [xi, 0, 0]) for xi in x] + [[[0, 0, 0]], [[length, 0, 0]]])
    faces = []
    for r in range(rings - 1):
        for k in range(around):
            a, b = r * around + k, r * around + (k + 1) % around
            c, d = a + around, b + around
            faces += [[a, c, b], [b, c, d]]
    start, end = rings * around, rings * around + 1
    last = (rings - 1) * around
    for k in range(around):
        faces.append([start, k, (k + 1) % around])
        faces.append([end, last + (k + 1) % around, last + k])
    return vertices, np.array(faces)


def _curl(vertices, turns):
    """Wind the tube along x around a circle: ``turns`` > 1 makes its ends overlap."""
    length = vertices[:, 0].max()
    big = length / (2 * np.pi * turns)
    theta = vertices[:, 0] / big
    r = big + vertices[:, 1]
    return np.stack([r * np.cos(theta), r * np.sin(theta), vertices[:, 2]], axis=1)


def test_a_body_part_through_another_is_told_from_a_crease():
    rest, faces = _tube()
    assert I.skin_faces(faces).all()  # one piece
    assert I.body_self_intersection(rest, rest, faces) == I.BodyIntersection(0.0, 0.0)
    assert I.body_self_intersection(_curl(rest, 0.9), rest, faces).total == 0
    through = I.body_self_intersection(_curl(rest, 1.15), rest, faces)
    assert through.parts > 0 and through.parts == through.total  # ends a metre apart at rest
    # a separation wider than the whole tube calls nothing a part
    assert I.body_self_intersection(_curl(rest, 1.15), rest, faces, separation=2.0).parts == 0
    # a hinge (rigid halves, as a joint bent by hard skin weights): the walls fold into each
    # other next to it only, which is a crease, not one part through another
    hinge = np.radians(100)
    turn = np.array([[np.cos(hinge), -np.sin(hinge)], [np.sin(hinge), np.cos(hinge)]])
    bent = rest.copy()
    far = bent[:, 0] > 0.5
    bent[far, :2] = (bent[far, :2] - [0.5, 0]) @ turn.T + [0.5, 0]
    crease = I.body_self_intersection(bent, rest, faces)
    assert crease.total > 0 and crease.parts == 0


def test_the_skin_is_the_largest_piece():
    big, big_faces = _tube(rings=20)
    small, small_faces = _tube(rings=4)
    faces = np.concatenate([big_faces, small_faces + len(big)])
    skin = I.skin_faces(faces)
    assert skin[: len(big_faces)].all() and not skin[len(big_faces) :].any()
    # the small piece inside the big one is not counted
    vertices = np.concatenate([big, small * [1, 1.5, 1.5] + [0.2, 0, 0]])
    assert I.self_intersection(vertices, faces) > 0
    assert I.body_self_intersection(vertices, vertices, faces).total == 0


def test_winding_numbers_count_the_layers_around_a_point():
    trimesh = pytest.importorskip("trimesh")
    sphere = trimesh.creation.icosphere(subdivisions=3)
    points = np.array([[0, 0, 0], [0.5, 0.2, 0], [2, 0, 0], [0.9, 0, 0.0]])
    np.testing.assert_allclose(
        I.winding_numbers(points, sphere.vertices, sphere.faces), [1, 1, 0, 1], atol=1e-9
    )
    flipped = sphere.faces[:, ::-1]
    np.testing.assert_allclose(I.winding_numbers(points[:1], sphere.vertices, flipped), [-1])
    # two overlapping spheres in one mesh: a point in both lies in two layers
    both = trimesh.util.concatenate([sphere, sphere.copy().apply_translation([1.0, 0, 0])])
    w = I.winding_numbers([[0.5, 0, 0], [-0.5, 0, 0], [3, 0, 0]], both.vertices, both.faces)
    np.testing.assert_allclose(w, [2, 1, 0], atol=1e-9)
    # joints_through reads the skin only: the largest piece (here, either sphere)
    joints = [[0.5, 0, 0], [-0.5, 0, 0]]
    np.testing.assert_array_equal(I.joints_through(both.vertices, both.faces, joints), [0, 0])
    skin = np.ones(len(both.faces), bool)
    np.testing.assert_array_equal(
        I.joints_through(both.vertices, both.faces, joints, skin), [True, False]
    )


def test_a_curled_tube_has_its_own_joint_through_it():
    rest, faces = _tube()
    joints = np.array([[0.02, 0, 0], [0.5, 0, 0], [0.98, 0, 0]])  # along the axis
    calm = I.body_self_intersection(rest, rest, faces, joints, ["start", "middle", "end"])
    assert calm.joints == ()
    curled = _curl(rest, 1.15)
    # the same joints carried with the tube (as the skin carries its bones)
    moved = _curl(np.concatenate([rest, joints]), 1.15)[len(rest) :]
    through = I.body_self_intersection(curled, rest, faces, moved, ["start", "middle", "end"])
    assert "start" in through.joints and "middle" not in through.joints


def test_checked_joints_leave_out_fingers_toes_and_eyes():
    labels = ["root", "spine01", "finger1-1.L", "toe3-1.R", "metacarpal2.L", "eye.L", "head"]
    np.testing.assert_array_equal(I.checked_joints(labels), [1, 1, 0, 0, 0, 0, 1])


def test_an_anny_body_at_rest_and_with_an_arm_through_its_head(anny, anny_bodies, cmu):
    from scipy.spatial.transform import Rotation

    import shapemetric.models
    from shapemetric.human.prior import read_prior

    from .conftest import neutral_poses

    bodies, _ = anny_bodies
    prior = read_prior(shapemetric.models.default("human"))[0]  # its CMU skeleton
    rest_pose = neutral_poses(cmu)
    swung = rest_pose.copy()
    arm = cmu.names.index("LeftArm")
    # the left arm raised 150 degrees, over and through the head
    swung[0, arm] = Rotation.from_euler("z", 150, degrees=True).as_matrix() @ swung[0, arm]
    poses = np.concatenate([rest_pose, swung])
    calm, through = I.pose_self_intersections(
        prior, bodies.vertices[:1].repeat(2, 0), poses, model=anny
    )
    assert calm.joints == () and calm.parts < 0.01
    assert {"head", "neck03"} & set(through.joints) and through.parts > calm.parts
    check = I.key_pose_check(prior, bodies.vertices[0], model=anny)
    np.testing.assert_array_equal(check(poses), [True, False])


def test_animate_with_the_key_check_has_no_joint_through_the_body_at_its_keys(anny):
    import shapemetric.models
    from shapemetric.human.export import motion_body
    from shapemetric.human.motion import animate, decode_latents
    from shapemetric.human.prior import read_prior

    prior = read_prior(shapemetric.models.default("human"))[0]
    for seed in range(3):
        body = motion_body(prior, seed)
        motion = animate(prior, 90, seed=seed, key_check=I.key_pose_check(prior, body, anny))
        keys = decode_latents(prior, motion.keys)
        found = I.pose_self_intersections(
            prior, np.repeat(body[None], len(keys), 0), keys, model=anny, faces=False
        )
        assert all(r.joints == () for r in found)
    again = animate(prior, 90, seed=2, key_check=I.key_pose_check(prior, body, anny))
    np.testing.assert_array_equal(again.rotations, motion.rotations)  # seeded
