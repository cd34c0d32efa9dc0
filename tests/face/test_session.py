"""Photo beautification session (thesis §5.2, Table 5.1) on Helen photos, 300-W prior."""

import time
from pathlib import Path

import numpy as np
import pytest

from shapemetric.datasets.pts import read_pts
from shapemetric.errors import InvalidInputError
from shapemetric.face.image_io import Photo, read_image
from shapemetric.face.landmarks import DetectedFace
from shapemetric.face.moves import group_moves
from shapemetric.face.prior import build_prior
from shapemetric.face.render import SUPPORT_SCALE, face_extents
from shapemetric.face.reshape import beautify_landmarks, transfer_shape
from shapemetric.face.session import FaceSession, beautify_photo
from tests.face.obvious import apply_map_obvious

pytest.importorskip("dlib")
pytest.importorskip("face_recognition_models")
pytest.importorskip("cv2")

FACES = Path(__file__).resolve().parents[3] / "shared" / "data" / "faces"
PHOTOS = ("297461011_1", "2993039649_1")  # one face; two faces


@pytest.fixture(scope="module")
def prior():
    folder = FACES / "300w_prior"
    if not folder.is_dir():
        pytest.skip(f"300-W prior annotations not found at {folder}")
    files = sorted(folder.rglob("*.pts"))
    return build_prior([read_pts(f) for f in files], source="300-W (test)")


@pytest.fixture(scope="module")
def sessions(prior):
    if not (FACES / "helen_test").is_dir():
        pytest.skip(f"Helen test photos not found at {FACES / 'helen_test'}")
    out = []
    for name in PHOTOS:
        photo = read_image(FACES / "helen_test" / f"{name}.jpg")
        start = time.perf_counter()
        session = FaceSession(photo, prior)
        out.append((session, time.perf_counter() - start))
    return out


def _outside(shape, boxes, scale=SUPPORT_SCALE):
    mask = np.ones(shape, bool)
    for x0, y0, x1, y1 in boxes:
        cx, cy, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) * scale / 2, (y1 - y0) * scale / 2
        mask[
            max(0, int(np.floor(cy - hy))) : int(np.ceil(cy + hy)) + 1,
            max(0, int(np.floor(cx - hx))) : int(np.ceil(cx + hx)) + 1,
        ] = False
    return mask


def test_zero_weights_return_the_input(sessions):
    for session, _ in sessions:
        out = session.render({"all": 0})
        assert out.shape == session.photo.pixels.shape and out.dtype == np.uint8
        assert np.array_equal(out, session.photo.pixels)
        for face in session.faces:
            assert np.array_equal(face.landmarks_after, face.landmarks)


def test_full_weight_changes_only_the_faces(sessions, prior):
    for session, setup in sessions:
        start = time.perf_counter()
        out = session.render()
        render = time.perf_counter() - start
        diff = np.max(np.abs(out.astype(int) - session.photo.pixels), axis=2)
        outside = _outside(
            diff.shape,
            face_extents([f.box for f in session.faces], [f.landmarks for f in session.faces]),
        )
        assert diff[outside].max() == 0  # the warp fades to exactly nothing off the faces
        assert diff[~outside].max() > 20  # the faces did change
        for face in session.faces:
            size = np.linalg.norm(np.ptp(face.landmarks, axis=0))
            move = np.linalg.norm(face.landmarks_after - face.landmarks, axis=1) / size
            assert 0.002 < move.mean() < 0.05 and move.max() < 0.15
            # the reshaping of eq. 5.9 with the mouth and eyes moved as pieces, all of it or
            # the fraction that keeps the warp from squeezing the photo
            full = group_moves(face.landmarks, beautify_landmarks(face.landmarks, prior))
            want = face.landmarks + face.fraction * (full - face.landmarks)
            assert 0.2 <= face.fraction <= 1.0
            assert np.allclose(face.landmarks_after, want, atol=1e-6)
        t = session.timings
        assert set(t) == {"load", "detect", "metric", "optimise", "reshape", "warp", "total"}
        assert t["total"] == pytest.approx(sum(v for k, v in t.items() if k != "total"))
        print(
            f"\n{session.photo.size} {len(session.faces)} face(s): session {setup:.3f} s, "
            f"render {render:.3f} s; " + ", ".join(f"{k} {v:.4f}" for k, v in t.items())
        )


def test_same_input_same_output(sessions, prior):
    session, _ = sessions[0]
    again = FaceSession(session.photo, prior)
    weights = {"jawline": 0.7, "eyes": 1.0, "lips": 0.3}
    assert np.array_equal(session.render(weights), again.render(weights))
    assert np.array_equal(session.render(weights, kind="rigid"), again.render(weights, "rigid"))


def test_shape_transfer_and_one_call_helper(sessions, prior):
    (target, _), (source, _) = sessions
    pixels, session = beautify_photo(target.photo, prior, source=source.photo)
    face = session.faces[0]
    want = transfer_shape(face.landmarks, source.faces[0].landmarks, prior)
    want = face.landmarks + face.fraction * (group_moves(face.landmarks, want) - face.landmarks)
    assert face.fraction > 0.2 and np.allclose(face.landmarks_after, want, atol=1e-6)
    assert pixels.shape == target.photo.pixels.shape
    pixels, session = beautify_photo(target.photo, prior, {"all": 0})
    assert np.max(np.abs(pixels.astype(int) - target.photo.pixels)) <= 1


class _NoFaces:
    def detect(self, pixels):
        return []


class _FixedFace:
    def __init__(self, landmarks):
        self.landmarks = landmarks

    def detect(self, pixels):
        lo, hi = self.landmarks.min(0), self.landmarks.max(0)
        return [DetectedFace(box=[*lo, *hi], landmarks=self.landmarks)]


def test_errors_and_custom_detector(prior):
    photo = Photo(np.full((300, 300, 3), 128, np.uint8), "PNG")
    with pytest.raises(InvalidInputError, match="no face found"):
        FaceSession(photo, prior, _NoFaces())
    truth = read_pts(sorted((FACES / "300w_prior").rglob("*.pts"))[0])
    truth = (truth - truth.min(0)) / np.ptp(truth, axis=0).max() * 150 + 70
    session = FaceSession(photo, prior, _FixedFace(truth))
    assert session.faces[0].landmarks_after is None
    with pytest.raises(InvalidInputError, match="unknown face part"):
        session.render({"ears": 1})
    with pytest.raises(InvalidInputError, match="kind"):
        session.render(kind="affine")
    assert session.render().shape == (300, 300, 3)


def test_the_preview_is_the_render_at_a_smaller_size(sessions):
    import cv2

    session, _ = sessions[0]
    weights = {"jawline": 0.8, "eyes": 0.5}
    full = session.render(weights)
    small = session.preview(weights, side=512)
    h, w = full.shape[:2]
    assert max(small.shape[:2]) == 512
    reduced = cv2.resize(full, small.shape[1::-1], interpolation=cv2.INTER_AREA)
    # the same reshaping at a smaller size: close to the reduced full render, and far closer
    # to it than the unchanged photo is where the faces moved
    original = cv2.resize(session.photo.pixels, small.shape[1::-1], interpolation=cv2.INTER_AREA)
    moved = np.abs(reduced.astype(int) - original).max(axis=2) > 12
    assert moved.sum() > 50
    err = np.abs(small.astype(int) - reduced)[moved].mean()
    base = np.abs(original.astype(int) - reduced)[moved].mean()
    assert err < 0.5 * base
    assert np.array_equal(
        session.preview({"all": 0}, side=512), session.preview({"all": 0}, side=512)
    )
    with pytest.raises(InvalidInputError):
        session.preview(weights, side=10)


def test_the_quick_re_render_equals_the_obvious_one(sessions, monkeypatch):
    """What a slider move runs (`FaceSession.preview`) and the download's render give, pixel
    for pixel, what the obvious path gives: the grid evaluated in one chunk, the whole window
    resampled and its still pixels restored by a boolean index."""
    from shapemetric.face import render, warp

    weights = [{"all": 0.7}, {"eyes": 1.0, "jawline": 0.3}, {"all": 0}]
    for session, _ in sessions:
        quick = [session.preview(w, side=512) for w in weights] + [session.render(weights[0])]
        monkeypatch.setattr(warp, "_CHUNK", 1 << 30)
        monkeypatch.setattr(render, "apply_map", apply_map_obvious)
        obvious = [session.preview(w, side=512) for w in weights] + [session.render(weights[0])]
        monkeypatch.undo()
        for a, b in zip(quick, obvious, strict=True):
            assert np.array_equal(a, b)


def test_the_preview_of_a_small_photo_is_cubic_at_its_own_size(sessions):
    """A photo no larger than the preview's side is previewed at its own size by the quick
    cubic kernel, without touching the session (the download's render stays the sharp
    one); the identity edit gives the input's pixels, and where the faces move the preview
    is on average within a level of the render."""
    session, _ = sessions[0]
    side = max(session.photo.pixels.shape[:2])
    before = session.render({"all": 0.4})
    faces, timings = session.faces, session.timings
    weights = {"all": 0.8}
    small = session.preview(weights, side=side)
    assert session.faces == faces and session.timings == timings  # the session untouched
    assert np.array_equal(session.render({"all": 0.4}), before)
    assert np.array_equal(session.preview({"all": 0}, side=side), session.photo.pixels)
    full = session.render(weights)
    assert small.shape == full.shape and not np.array_equal(small, full)
    moved = np.any(full != session.photo.pixels, axis=2) | np.any(
        small != session.photo.pixels, axis=2
    )
    assert moved.sum() > 1000
    assert np.abs(small.astype(int) - full)[moved].mean() < 1.0
    assert np.array_equal(small[~moved], full[~moved])
