"""The projection metric (eqs. 5.2, 5.3), the landmark parts and the .pts reader."""

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.face import ALIASES, PARTS, part_indices, part_weights, projection_metric, read_pts
from tests.face.test_synthetic import make_faces, random_affine, template


@pytest.fixture(scope="module")
def face():
    return make_faces(1, seed=1)[0]


def test_projection_identities(face):
    m = projection_metric(face)
    p = np.column_stack([face, np.ones(68)])
    assert m.shape == (68, 68)
    assert np.array_equal(m, m.T)
    np.testing.assert_allclose(m @ m, m, atol=1e-13)
    np.testing.assert_allclose(m @ p, p, rtol=0, atol=1e-10 * np.abs(p).max())
    np.testing.assert_allclose(m @ np.ones(68), np.ones(68), atol=1e-13)
    assert np.trace(m) == pytest.approx(3.0, abs=1e-12)
    assert np.linalg.matrix_rank(m, tol=1e-10) == 3


def test_matches_explicit_formula_and_closed_form(face):
    m = projection_metric(face)
    p = np.column_stack([face, np.ones(68)])
    np.testing.assert_allclose(m, p @ np.linalg.inv(p.T @ p) @ p.T, atol=1e-10)
    centred = face - face.mean(axis=0)
    s = centred.T @ centred / 68
    closed = (centred @ np.linalg.solve(s, centred.T) + 1.0) / 68  # eq. 5.3
    np.testing.assert_allclose(m, closed, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_affine_invariance(face, seed):
    rng = np.random.default_rng(seed)
    a, t = random_affine(rng, scale=rng.uniform(0.01, 100.0))
    if seed % 2:
        a = a @ np.diag([-1.0, 1.0])  # reflections too
    np.testing.assert_allclose(
        projection_metric(face @ a.T + t), projection_metric(face), atol=1e-11
    )


def test_input_not_modified_and_lists_accepted(face):
    before = face.copy()
    m = projection_metric(face.tolist())
    assert np.array_equal(face, before)
    assert np.array_equal(m, projection_metric(face))


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (np.column_stack([np.arange(5.0), 2 * np.arange(5.0) + 1]), "collinear"),
        (np.ones((5, 2)), "collinear"),
        (np.array([[0.0, 0.0], [1.0, np.nan], [0.0, 1.0]]), "NaN"),
        (np.zeros((5, 3)), "shape"),
        (np.zeros((2, 2)), "shape"),
        ([["a", "b"], ["c", "d"], ["e", "f"]], "numeric"),
    ],
)
def test_rejects_degenerate_landmarks(bad, message):
    with pytest.raises(InvalidInputError, match=message):
        projection_metric(bad)


def test_parts_partition_the_68_landmarks():
    index = np.concatenate([part_indices(p) for p in PARTS])
    assert np.array_equal(np.sort(index), np.arange(68))
    assert np.array_equal(part_indices("all"), np.arange(68))
    assert np.array_equal(part_indices("nose"), np.arange(27, 36))
    assert np.array_equal(part_indices("lips"), np.arange(48, 68))
    assert set(ALIASES["eyes"]) == {"right_eye", "left_eye"}
    assert list(part_indices("right_eye")) == [36, 37, 38, 39, 40, 41]
    # In the template the subject's right eye has the smaller x (the image's left).
    face = template()
    assert face[part_indices("right_eye"), 0].mean() < face[part_indices("left_eye"), 0].mean()


def test_part_weights_default_and_order():
    assert np.array_equal(part_weights(), np.ones(68))
    w = part_weights({"jawline": 0.0, "eyes": 0.5})
    assert np.all(w[:17] == 0) and np.all(w[36:48] == 0.5) and np.all(w[17:36] == 1)
    w = part_weights({"all": 0, "nostrils": 1})
    assert np.flatnonzero(w).tolist() == list(range(31, 36))
    w = part_weights({"nostrils": 1, "all": 0})  # later entries override earlier ones
    assert not w.any()


@pytest.mark.parametrize(
    ("weights", "message"),
    [
        ({"chin": 0.5}, "unknown face part 'chin'"),
        ({"jawline": 1.5}, r"in \[0, 1\]"),
        ({"jawline": -0.1}, r"in \[0, 1\]"),
        ({"jawline": float("nan")}, r"in \[0, 1\]"),
        ({"jawline": "0.5"}, "number"),
        ({"jawline": True}, "number"),
    ],
)
def test_part_weights_rejects(weights, message):
    with pytest.raises(InvalidInputError, match=message):
        part_weights(weights)


def _write_pts(path, points, n=None):
    n = len(points) if n is None else n
    body = "\n".join(f"{x} {y}" for x, y in points)
    path.write_text(f"version: 1\nn_points: {n}\n{{\n{body}\n}}\n")


def test_read_pts_is_zero_based(tmp_path, face):
    path = tmp_path / "face.pts"
    _write_pts(path, face + 1.0)
    np.testing.assert_allclose(read_pts(path), face, atol=1e-12)


def test_read_pts_rejects(tmp_path, face):
    cases = {
        "missing.pts": None,
        "count.pts": lambda p: _write_pts(p, face, n=70),
        "text.pts": lambda p: p.write_text("hello\n"),
        "point.pts": lambda p: _write_pts(p, [("1", "x")] + [(1, 2)] * 67),
    }
    for name, write in cases.items():
        path = tmp_path / name
        if write is not None:
            write(path)
        with pytest.raises(InvalidInputError, match=name):
            read_pts(path)
