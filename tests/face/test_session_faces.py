"""Per-face weights of a photo session: two copies of the bundled astronaut side by side."""

from importlib.resources import files

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.face.image_io import Photo
from shapemetric.face.render import face_extents, face_weights, support_boxes, weights_by_face

pytest.importorskip("dlib")
pytest.importorskip("face_recognition_models")
pytest.importorskip("cv2")
Image = pytest.importorskip("PIL.Image")


def two_astronauts() -> np.ndarray:
    """The bundled astronaut's head twice, side by side: (300, 1024, 3) uint8, two faces (the
    whole photo also has the mission patch and the name tag found as faces)."""
    photo = Image.open(files("shapemetric.data") / "astronaut.jpg").convert("RGB")
    head = np.asarray(photo)[:300]
    return np.concatenate([head, head], axis=1)


@pytest.fixture(scope="module")
def session():
    from shapemetric import models
    from shapemetric.face.prior import FacePrior
    from shapemetric.face.session import FaceSession

    prior = FacePrior.load(models.bundled(models.DEFAULTS["face"]) / "prior.npz")
    session = FaceSession(Photo(two_astronauts(), "PNG"), prior)
    assert len(session.faces) == 2
    return session


def _region(session, i: int) -> tuple[slice, slice]:
    """Face i's extent enlarged as the warp's support (everything its warp may move)."""
    faces = session.faces
    box = support_boxes(face_extents([f.box for f in faces], [f.landmarks for f in faces]))[i]
    h, w = session.photo.pixels.shape[:2]
    x0, y0 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
    x1, y1 = min(w, int(np.ceil(box[2])) + 1), min(h, int(np.ceil(box[3])) + 1)
    return slice(y0, y1), slice(x0, x1)


@pytest.mark.parametrize("kept", [0, 1])
def test_a_face_given_weight_0_keeps_its_pixels_while_the_other_changes(session, kept):
    moved = 1 - kept
    weights = [None, None]
    weights[kept] = {"all": 0}
    out = session.render(weights)
    photo = session.photo.pixels
    assert np.array_equal(out[_region(session, kept)], photo[_region(session, kept)])
    change = np.abs(out.astype(int) - photo)[_region(session, moved)]
    assert change.max() > 20 and change.mean() > 0.5
    faces = session.faces
    assert np.array_equal(faces[kept].landmarks_after, faces[kept].landmarks)
    assert not np.allclose(faces[moved].landmarks_after, faces[moved].landmarks)
    # and so does the preview, at its own size
    small = session.preview(weights, side=512)
    untouched = session.preview({"all": 0}, side=512)
    half = small.shape[1] // 2
    columns = slice(0, half) if faces[kept].box[0] < faces[moved].box[0] else slice(half, None)
    assert np.array_equal(small[:, columns], untouched[:, columns])
    assert not np.array_equal(small, untouched)


def test_one_mapping_or_one_per_face_render_alike(session):
    weights = {"jawline": 0.5, "eyes": 0.2}
    same = session.render(weights)
    assert np.array_equal(session.render([weights, weights]), same)
    assert np.array_equal(session.render([None, None]), session.render())
    assert np.array_equal(session.render([{"all": 0}, {"all": 0}]), session.photo.pixels)


def test_a_face_barely_changes_when_only_another_faces_weights_do(session):
    # one warp for the photo: a face's result depends on the other's moves only through the
    # moving least squares weights (1 / d^2), with the grid kept the same
    both = session.render()
    for other in (0, 1):
        weights = [None, None]
        weights[other] = {"jawline": 0, "lips": 0.3}
        out = session.render(weights)
        same = _region(session, 1 - other)
        diff = np.abs(out.astype(int) - both)[same]
        assert diff.max() <= 3 and diff.mean() < 0.05


def test_per_face_weights_are_checked(session):
    with pytest.raises(InvalidInputError, match="3 sets of weights for 2 faces"):
        session.render([None, None, None])
    with pytest.raises(InvalidInputError, match="face 1: unknown face part 'ears'"):
        session.render([None, {"ears": 1}])
    with pytest.raises(
        InvalidInputError, match=r"face 0: weight of part 'all' must be in \[0, 1\]"
    ):
        session.render([{"all": 2}, None])
    with pytest.raises(InvalidInputError, match="face 1: weights must be a mapping"):
        session.render([None, 0.5])
    with pytest.raises(InvalidInputError, match="or a sequence of such mappings"):
        session.render("jawline")


def test_weights_by_face_index():
    assert weights_by_face({1: {"all": 0}}, 2) == [None, {"all": 0}]
    assert weights_by_face({0: None}, 2, {"eyes": 0.5}) == [None, {"eyes": 0.5}]
    assert weights_by_face({}, 1) == [None]
    for index in (2, -1):
        with pytest.raises(
            InvalidInputError, match=rf"no face {index}: .* 2 faces \(indices 0-1\)"
        ):
            weights_by_face({index: {"all": 0}}, 2)
    with pytest.raises(InvalidInputError, match=r"no face 1: the photo has 1 face \(index 0\)"):
        weights_by_face({1: None}, 1)
    with pytest.raises(InvalidInputError, match="whole number"):
        weights_by_face({True: None}, 2)
    ones, half = face_weights([None, {"all": 0.5}], 2)
    assert ones.shape == (68,) and np.all(ones == 1) and np.all(half == 0.5)
