"""Synthetic 68-point faces for the face tests (a parametric template, affine maps, noise)."""

import numpy as np

from shapemetric.face.parts import N_LANDMARKS, PARTS


def _arc(cx, cy, rx, ry, t0, t1, n):
    t = np.linspace(t0, t1, n)
    return np.column_stack([cx + rx * np.cos(t), cy + ry * np.sin(t)])


def _ring(cx, cy, rx, ry, n):
    t = np.linspace(np.pi, 3 * np.pi, n, endpoint=False)
    return np.column_stack([cx + rx * np.cos(t), cy + ry * np.sin(t)])


def template(shape=None):
    """A frontal face in a unit frame (y down), ``shape`` scaling 7 features (1 = average)."""
    s = np.ones(7) if shape is None else np.asarray(shape, dtype=float)
    jaw_w, jaw_h, eye_w, eye_gap, mouth_w, brow_h, nose_l = s
    eye_x, eye_y = 0.35 * eye_gap, -0.2
    points = np.concatenate(
        [
            _arc(0.0, -0.2, 0.9 * jaw_w, 1.1 * jaw_h, np.pi, 0.0, 17),
            _arc(-eye_x, eye_y - 0.25 * brow_h, 0.25, 0.08, np.pi, 2 * np.pi, 5),
            _arc(eye_x, eye_y - 0.25 * brow_h, 0.25, 0.08, np.pi, 2 * np.pi, 5),
            np.column_stack([np.zeros(4), np.linspace(-0.15, 0.15 * nose_l, 4)]),
            _arc(0.0, 0.22 * nose_l, 0.15, 0.05, np.pi, 0.0, 5),
            _ring(-eye_x, eye_y, 0.12 * eye_w, 0.05 * eye_w, 6),
            _ring(eye_x, eye_y, 0.12 * eye_w, 0.05 * eye_w, 6),
            _ring(0.0, 0.55, 0.3 * mouth_w, 0.12, 12),
            _ring(0.0, 0.55, 0.2 * mouth_w, 0.04, 8),
        ]
    )
    assert points.shape == (N_LANDMARKS, 2)
    return points


def random_affine(rng, scale=200.0):
    """A well-conditioned random 2 x 2 map (pixels per unit) and a translation (pixels)."""
    angle = rng.uniform(-0.5, 0.5)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    a = (
        scale
        * rot
        @ np.diag(rng.uniform(0.8, 1.25, 2))
        @ np.array([[1, rng.uniform(-0.2, 0.2)], [0, 1]])
    )
    return a, rng.uniform(100.0, 500.0, 2)


def make_faces(m, seed=0, spread=0.08, noise=0.005, centre=None):
    """m synthetic faces in pixels: random shape, small noise, each under its own affine map."""
    rng = np.random.default_rng(seed)
    centre = np.ones(7) if centre is None else np.asarray(centre, dtype=float)
    faces = []
    for _ in range(m):
        unit = template(centre * (1 + spread * rng.standard_normal(7)))
        unit = unit + noise * rng.standard_normal(unit.shape)
        a, t = random_affine(rng)
        faces.append(unit @ a.T + t)
    return faces


def test_template_parts_are_distinct_and_non_degenerate():
    face = template()
    assert np.unique(face.round(9), axis=0).shape[0] == N_LANDMARKS
    for name, index in PARTS.items():
        part = face[list(index)]
        assert np.ptp(part, axis=0).max() > 0.05, name


def test_make_faces_is_seeded():
    a, b = make_faces(3, seed=4), make_faces(3, seed=4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], make_faces(1, seed=5)[0])
