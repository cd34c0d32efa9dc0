"""Safe rendering of a frame's faces (`shapemetric.face.render`)."""

import numpy as np
import pytest

from shapemetric.face.metric import projection_metric
from shapemetric.face.render import (
    MIN_AREA_RATIO,
    MIN_FACE_SIDE,
    face_warp,
    render_faces,
    smallest_area_ratio,
    support_boxes,
)
from tests.face.test_moves import _closed_mouth
from tests.face.test_synthetic import template


def _image(seed=0, size=600):
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, (size, size, 3), dtype=np.uint8)


def _box(points, pad=0.15):
    lo, hi = points.min(axis=0), points.max(axis=0)
    d = (hi - lo) * pad
    return np.concatenate([lo - d, hi + d])


def _extreme_target(face):
    """A metric whose reshaping thins the jaw by 40 % and doubles the eyes: big moves."""
    unit = template(np.array([0.6, 1.0, 2.0, 1.0, 1.4, 1.0, 1.0]))
    return projection_metric(unit * 100 + 300)


def _ratio(before, after, box):
    warp = face_warp((600, 600), [box], [before], [after])
    return smallest_area_ratio(warp, support_boxes([box])[0], step=1)


def test_extreme_moves_are_scaled_back_until_nothing_folds():
    face = template() * 100 + 300
    box = _box(face)
    m_star = _extreme_target(face)
    out = render_faces(_image(), [box], [face], [m_star])
    (after,), (fraction,) = out.landmarks, out.fractions
    # the full move would squeeze the photo below the limit; the move made does not
    full = face + (after - face) / fraction if fraction > 0 else None
    assert 0.0 < fraction < 1.0
    assert _ratio(face, full, box) < MIN_AREA_RATIO
    assert _ratio(face, after, box) >= MIN_AREA_RATIO


def test_a_closed_mouth_stays_closed_and_lips_never_cross():
    face = _closed_mouth()
    open_mouth = _closed_mouth(template())
    open_mouth[61:64, 1] -= 8.0  # a target metric with the mouth opened
    open_mouth[65:68, 1] += 8.0
    out = render_faces(_image(1), [_box(face)], [face], [projection_metric(open_mouth)])
    after = out.landmarks[0]
    assert out.fractions[0] > 0
    assert np.allclose(after[[61, 62, 63]], after[[67, 66, 65]])
    # the outer upper lip stays above the inner lip, the outer lower below it
    assert np.all(after[[50, 51, 52], 1] < after[[61, 62, 63], 1])
    assert np.all(after[[58, 57, 56], 1] > after[[67, 66, 65], 1])


def test_no_weight_and_no_face_leave_the_image_unchanged():
    image = _image(2)
    face = template() * 100 + 300
    out = render_faces(image, [_box(face)], [face], [_extreme_target(face)], {"all": 0})
    assert np.array_equal(out.pixels, image) and np.array_equal(out.landmarks[0], face)
    empty = render_faces(image, [], [], [])
    assert np.array_equal(empty.pixels, image) and empty.landmarks == []


def test_a_face_too_small_is_left_unchanged_and_reported():
    image = _image(3)
    face = template() * (MIN_FACE_SIDE / 4) + 300
    out = render_faces(image, [_box(face, pad=0.0)], [face], [_extreme_target(face)])
    assert out.fractions == [0.0]
    assert np.array_equal(out.pixels, image)


def test_only_the_window_of_the_faces_changes():
    image = _image(4)
    face = template() * 100 + 300
    box = _box(face)
    out = render_faces(image, [box], [face], [_extreme_target(face)])
    x0, y0, x1, y1 = support_boxes([box])[0]
    outside = np.ones(image.shape[:2], bool)
    outside[int(y0) : int(np.ceil(y1)) + 1, int(x0) : int(np.ceil(x1)) + 1] = False
    assert np.array_equal(out.pixels[outside], image[outside])
    assert not np.array_equal(out.pixels, image)


def test_bad_kind_is_refused():
    face = template() * 100 + 300
    with pytest.raises(Exception, match="kind"):
        render_faces(_image(), [_box(face)], [face], [projection_metric(face)], kind="affine")
