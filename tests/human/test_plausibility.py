"""Body plausibility measures on small synthetic bodies with known answers."""

import os

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.human import plausibility as P
from tests.human.test_bodies import box_mesh


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def segment(a, b, n=12):
    return np.linspace(a, b, n)


def a_pose_figure():
    """A stick-and-grid figure in an A-pose (z up, left at +x), and its designed landmarks.

    Head top (0, 0, 0.85); crotch (0, 0, 0); soles at z = -0.8, x = +-0.1; shoulders
    (+-0.2, 0, 0.56) where a gentle shoulder line meets an arm going 45 degrees down to the
    fingertips (+-0.56, 0, 0.2).
    """
    points = [np.array([[0.0, 0.0, 0.85]])]
    xs, zs = np.meshgrid(np.linspace(-0.15, 0.15, 7), np.linspace(0.0, 0.55, 12))
    points.append(np.stack([xs.ravel(), np.zeros(xs.size), zs.ravel()], axis=1))  # torso
    points.append(segment([0, 0, 0.55], [0, 0, 0.84]))  # neck and head
    designed = {"head_top": 0, "crotch": 1 + 3}  # the torso grid's 4th point is (0, 0, 0)
    for sign, side in ((1, "L"), (-1, "R")):
        start = sum(len(p) for p in points)
        shoulder_line = segment([sign * 0.05, 0, 0.6], [sign * 0.2, 0, 0.56])
        arm = segment([sign * 0.2, 0, 0.56], [sign * 0.56, 0, 0.2])[1:]
        leg = segment([sign * 0.1, 0, 0.0], [sign * 0.1, 0, -0.8])[1:]
        points += [shoulder_line, arm, leg]
        designed[f"shoulder_{side}"] = start + len(shoulder_line) - 1
        designed[f"fingertip_{side}"] = start + len(shoulder_line) + len(arm) - 1
        designed[f"sole_{side}"] = start + len(shoulder_line) + len(arm) + len(leg) - 1
    vertices = np.concatenate(points)
    faces = np.array([(i, i + 1, i + 2) for i in range(len(vertices) - 2)])
    return vertices, faces, designed


def test_height_of_a_box_is_its_extent():
    v, _ = box_mesh()
    box = v * np.array([0.4, 0.3, 1.75]) + np.array([5.0, -2.0, -0.9])
    assert P.body_height(box) == pytest.approx([1.75])
    many = np.stack([box, box * 2.0])
    assert P.body_height(many) == pytest.approx([1.75, 3.5])
    assert P.body_height(many, up_axis=0) == pytest.approx([0.4, 0.8])
    with pytest.raises(InvalidInputError, match="vertices must be"):
        P.body_height(np.zeros((2, 5, 2)))


def test_landmarks_are_found_where_designed():
    vertices, _, designed = a_pose_figure()
    assert P.body_landmarks(vertices) == designed
    # they do not depend on where the body stands, nor on its size
    moved = vertices * 1.3 + np.array([0.2, -1.0, 0.5])
    assert P.body_landmarks(moved) == designed


def test_limb_proportions_match_the_construction():
    vertices, _, marks = a_pose_figure()
    height = 0.85 + 0.8
    arm = np.hypot(0.56 - 0.2, 0.56 - 0.2)
    got = P.limb_proportions(vertices, marks)
    assert got["arm_length"] == pytest.approx([arm / height])
    assert got["shoulder_width"] == pytest.approx([0.4 / height])
    assert got["arm_span"] == pytest.approx([(2 * arm + 0.4) / height])
    assert got["leg_length"] == pytest.approx([0.8 / height])
    rng = np.random.default_rng(1)
    rigid = (vertices @ random_rotation(rng).T) * 2.0
    stretched_arms = vertices.copy()
    stretched_arms[:, 0] *= 1.5
    batch = np.stack([vertices, vertices * 2.0 + 1.0, stretched_arms])
    got = P.limb_proportions(batch, marks)
    assert set(got) == set(P.PROPORTIONS) and all(v.shape == (3,) for v in got.values())
    assert got["arm_length"][1] == pytest.approx(got["arm_length"][0])
    assert got["arm_length"][2] > got["arm_length"][0]
    assert got["leg_length"][2] == pytest.approx(got["leg_length"][0])
    with pytest.raises(InvalidInputError, match="landmarks lack crotch"):
        P.limb_proportions(rigid, {k: v for k, v in marks.items() if k != "crotch"})
    with pytest.raises(InvalidInputError, match="landmark indices"):
        P.limb_proportions(vertices, {**marks, "crotch": len(vertices)})


def test_mesh_edges_of_a_cube():
    _, faces = box_mesh()
    edges = P.mesh_edges(faces)
    assert edges.shape == (18, 2)  # 12 cube edges and 6 face diagonals
    assert np.all(edges[:, 0] < edges[:, 1])
    with pytest.raises(InvalidInputError, match="faces must be"):
        P.mesh_edges(faces.astype(float))


def test_edge_distortion_is_zero_for_similar_shapes_and_grows_with_stretch():
    vertices, faces, _ = a_pose_figure()
    rng = np.random.default_rng(0)
    rigid = vertices @ random_rotation(rng).T + rng.normal(size=3)
    scaled = 1.7 * rigid
    batch = np.stack([vertices, rigid, scaled])
    invariant = P.edge_length_distortion(batch, faces, vertices)
    assert invariant == pytest.approx([0, 0, 0], abs=1e-9)
    plain = P.edge_length_distortion(batch, faces, vertices, remove_scale=False)
    assert plain == pytest.approx([0, 0, np.log(1.7)], abs=1e-9)

    stretches = []
    for k in (1.05, 1.2, 1.5):
        s = vertices.copy()
        s[:, 2] *= k
        stretches.append(s)
    d = P.edge_length_distortion(np.stack(stretches), faces, vertices, batch=2)
    assert np.all(d > 1e-3) and np.all(np.diff(d) > 0)
    # the same answers in float32, whatever the batch
    d32 = P.edge_length_distortion(np.stack(stretches).astype(np.float32), faces, vertices)
    assert d32 == pytest.approx(d, rel=1e-4)


def test_edge_distortion_of_a_known_stretch():
    v, faces = box_mesh()
    stretched = v * np.array([1.0, 1.0, 2.0])
    # cube edges: 4 along z (ratio 2), 8 across (1); diagonals: 2 in the xy faces (1),
    # 4 in the side faces (sqrt(5/2))
    r = np.log(np.array([2.0] * 4 + [1.0] * 8 + [1.0] * 2 + [np.sqrt(2.5)] * 4))
    got = P.edge_length_distortion(stretched, faces, v, remove_scale=False)
    assert got == pytest.approx([np.abs(r).mean()])
    got = P.edge_length_distortion(stretched, faces, v)
    assert got == pytest.approx([np.abs(r - r.mean()).mean()])


def test_edge_distortion_input_checks():
    v, faces = box_mesh()
    with pytest.raises(InvalidInputError, match="template must be one"):
        P.edge_length_distortion(v, faces, v[:4])
    with pytest.raises(InvalidInputError, match="face indices"):
        P.edge_length_distortion(v, faces + 8, v)
    collapsed = np.zeros_like(v)
    assert np.isfinite(P.edge_length_distortion(collapsed, faces, v, remove_scale=False)).all()


def test_within_ranges_known_answers():
    assert P.within_ranges([0, 1, 2, 3, 4], [1, 3, 2]) == pytest.approx(0.6)  # bounds included
    assert P.within_ranges([np.nan, 2.0, np.inf, 2.5], [1, 3]) == pytest.approx(0.5)
    reference = np.arange(101.0)
    assert P.within_ranges([5, 10, 50, 90, 95], reference, (10, 90)) == pytest.approx(0.6)
    two = P.within_ranges(np.array([[0, 10], [1, 20], [2, 30]]), np.array([[1, 0], [2, 25]]))
    assert two == pytest.approx([2 / 3, 2 / 3])
    assert P.measure_ranges(reference, (0.5, 99.5)) == pytest.approx([0.5, 99.5])
    with pytest.raises(InvalidInputError, match="same k"):
        P.within_ranges(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match="percentiles"):
        P.within_ranges([1], [1, 2], (60, 40))
    with pytest.raises(InvalidInputError, match="no finite"):
        P.within_ranges([1], [np.nan, np.nan])


def test_plausibility_report_flags_implausible_bodies():
    vertices, faces, _ = a_pose_figure()
    rng = np.random.default_rng(0)
    sizes = rng.uniform(0.9, 1.1, size=(40, 1, 1))
    widths = rng.uniform(0.97, 1.03, size=(40, 1, 1))
    real = vertices[None] * sizes
    real[..., 0] *= widths[..., 0]
    giants = vertices[None] * np.array([1.0, 1.0, 1.6])  # tall, thin, with short arms
    generated = np.concatenate([real[:10], np.repeat(giants, 10, axis=0)])
    report = P.plausibility_report(generated, real, faces, percentiles=(0, 100))
    assert set(report) == {"height", *P.PROPORTIONS, "edge_distortion"}
    for name, entry in report.items():
        assert entry["real_within"] == 1.0, name
        assert entry["low"] <= entry["real_mean"] <= entry["high"]
    assert report["height"]["within"] == pytest.approx(0.5)
    assert report["edge_distortion"]["within"] == pytest.approx(0.5)
    assert report["arm_span"]["within"] == pytest.approx(0.5)
    assert report["height"]["generated_mean"] > report["height"]["real_mean"]


@pytest.mark.skipif(
    os.environ.get("SHAPEMETRIC_ANNY_TESTS") != "1",
    reason="constructs the anny body model (minutes the first time); set SHAPEMETRIC_ANNY_TESTS=1",
)
def test_anny_bodies_have_adult_proportions():
    from shapemetric.human.bodies import sample_bodies

    bodies = sample_bodies(32, seed=5)
    template = bodies.mean_shape()
    marks = P.body_landmarks(template)
    shoulder = template[marks["shoulder_L"]]
    assert 0.15 < shoulder[0] < 0.25 and 0.5 < shoulder[2] < 0.65  # metres, anny's frame
    got = P.limb_proportions(bodies.vertices, marks)
    assert np.all((got["arm_span"] > 0.93) & (got["arm_span"] < 1.08))
    assert np.all((got["leg_length"] > 0.42) & (got["leg_length"] < 0.52))
    assert np.all((got["shoulder_width"] > 0.19) & (got["shoulder_width"] < 0.3))
    distortion = P.edge_length_distortion(bodies.vertices, bodies.faces, template)
    assert np.all((distortion > 0.005) & (distortion < 0.15))


def test_compare_measures_reuses_real_measures():
    real = {"height": np.array([1.5, 1.6, 1.7, 1.8])}
    report = P.compare_measures({"height": np.array([1.55, 2.5, np.nan])}, real, (0, 100))
    assert report["height"]["within"] == pytest.approx(1 / 3)
    assert report["height"]["generated_mean"] == pytest.approx(2.025)
    assert (report["height"]["low"], report["height"]["high"]) == (1.5, 1.8)
    with pytest.raises(InvalidInputError, match="lack 'height'"):
        P.compare_measures({}, real)
