"""Tracking faces from frame to frame and smoothing their landmarks (One Euro filter)."""

from importlib.resources import files

import numpy as np
import pytest

from shapemetric.errors import InvalidInputError
from shapemetric.face.landmarks import DetectedFace
from shapemetric.face.tracking import FaceTracker, OneEuroFilter, iou

# ------------------------------------------------------------------ the One Euro filter


def test_the_filter_passes_the_first_sample_and_a_constant_through():
    f = OneEuroFilter()
    x = np.arange(6.0).reshape(3, 2)
    np.testing.assert_array_equal(f(x, 0.0), x)
    for k in range(1, 20):
        np.testing.assert_allclose(f(x, k / 25), x)


def test_the_filter_smooths_noise_on_a_still_signal():
    rng = np.random.default_rng(0)
    noisy = 5.0 + rng.normal(0, 0.01, (200, 68, 2))
    f = OneEuroFilter(min_cutoff=1.0, beta=1.0)
    out = np.array([f(x, k / 25) for k, x in enumerate(noisy)])[50:]
    jitter_in = np.abs(np.diff(noisy[50:], axis=0)).mean()
    jitter_out = np.abs(np.diff(out, axis=0)).mean()
    assert jitter_out < 0.4 * jitter_in
    assert abs(out.mean() - 5.0) < 0.01  # no bias


def test_speed_raises_the_cutoff_so_a_moving_signal_lags_less():
    t = np.arange(100) / 25
    ramp = 2.0 * t  # two units a second
    lags = {}
    for beta in (0.0, 10.0):
        f = OneEuroFilter(min_cutoff=1.0, beta=beta)
        out = np.array([f(np.array([x]), s) for x, s in zip(ramp, t, strict=True)])[:, 0]
        lags[beta] = ramp[-1] - out[-1]
    assert lags[0.0] > 0.2  # a plain low-pass at 1 Hz trails by about 2 / (2 pi) units
    assert lags[10.0] < 0.25 * lags[0.0]


def test_the_filter_checks_its_settings_and_shapes():
    for bad in ({"min_cutoff": 0}, {"d_cutoff": -1}, {"beta": -0.5}, {"min_cutoff": np.nan}):
        with pytest.raises(InvalidInputError):
            OneEuroFilter(**bad)
    f = OneEuroFilter()
    f(np.zeros((68, 2)), 0.0)
    with pytest.raises(InvalidInputError, match="shape"):
        f(np.zeros((5, 2)), 0.1)
    f.reset()
    np.testing.assert_array_equal(f(np.ones(3), 0.2), np.ones(3))


# ------------------------------------------------------------------ the tracker


def _face_at(x: float, y: float, side: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """A box and 68 landmarks spread inside it (a stand-in face), pixels."""
    rng = np.random.default_rng(7)
    unit = rng.uniform(0.15, 0.85, (68, 2))
    box = np.array([x, y, x + side, y + side])
    return box, box[:2] + unit * side


class FakeDetector:
    """A detector that knows where the face of each frame is (or that there is none).

    The frame's first pixel says which: ``pixels[0, 0, 0]`` is 0 without a face, else the
    face's x position is ``pixels[0, 0, 1]`` * 2 pixels.
    """

    def __init__(self):
        self.calls = {"detect": 0, "detect_in": 0, "landmarks_in": 0}

    def _face(self, pixels):
        if pixels[0, 0, 0] == 0:
            return None
        box, points = _face_at(2.0 * pixels[0, 0, 1], 50.0)
        return DetectedFace(box=box, landmarks=points, score=1.0)

    def detect(self, pixels):
        self.calls["detect"] += 1
        face = self._face(pixels)
        return [] if face is None else [face]

    def detect_in(self, pixels, region):
        self.calls["detect_in"] += 1
        face = self._face(pixels)
        return [] if face is None or iou(face.box, region) == 0 else [face]

    def landmarks_in(self, pixels, box):
        self.calls["landmarks_in"] += 1
        face = self._face(pixels)
        if face is None:  # the predictor answers anyway: points scattered in the box
            return np.asarray(box[:2]) + np.random.default_rng(1).uniform(0, 1, (68, 2)) * 30
        return face.landmarks


def _frame(x: int | None) -> np.ndarray:
    pixels = np.zeros((400, 600, 3), np.uint8)
    if x is not None:
        pixels[0, 0] = (1, x // 2, 0)
    return pixels


def test_a_face_keeps_its_track_and_is_not_detected_every_frame():
    detector = FakeDetector()
    tracker = FaceTracker(detector, redetect_every=20, verify_every=5)
    positions = [100 + 2 * k for k in range(40)]  # moving right, 2 px a frame
    ids, centres = [], []
    for k, x in enumerate(positions):
        faces = tracker.update(_frame(x), k / 25)
        assert len(faces) == 1
        ids.append(faces[0].track_id)
        centres.append(faces[0].landmarks.mean(axis=0)[0])
    assert set(ids) == {0}
    assert detector.calls["detect"] == 2  # frames 0 and 20
    assert detector.calls["landmarks_in"] == 39
    # the smoothed landmarks follow the motion, lagging a little
    truth = np.array([_face_at(x, 50)[1].mean(axis=0)[0] for x in positions])
    assert np.abs(np.array(centres) - truth)[10:].max() < 3.0


def test_a_face_that_leaves_is_lost_and_a_returning_face_gets_a_new_track():
    detector = FakeDetector()
    tracker = FaceTracker(detector, redetect_every=50, search_every=3, verify_every=4)
    seen = []
    for k, x in enumerate([120] * 6 + [None] * 8 + [300] * 6):
        seen.append([f.track_id for f in tracker.update(_frame(x), k / 25)])
    assert seen[:6] == [[0]] * 6
    assert seen[6:14].count([]) >= 6  # lost within a check or at once (the landmarks jump)
    assert seen[-1] == [1]
    assert tracker.counts["lost"] == 1 and tracker.counts["tracks"] == 2


def test_tracker_settings_are_checked():
    with pytest.raises(InvalidInputError, match="verify_every"):
        FaceTracker(FakeDetector(), verify_every=0)
    with pytest.raises(InvalidInputError, match="beta"):
        FaceTracker(FakeDetector(), beta=-1)


# ------------------------------------------------------------------ with dlib


@pytest.fixture(scope="module")
def astronaut():
    pytest.importorskip("dlib")
    pytest.importorskip("face_recognition_models")
    from shapemetric.face.image_io import read_image

    return read_image(files("shapemetric.data") / "astronaut.jpg").pixels


def test_landmarks_in_a_box_are_the_detectors_and_detect_in_finds_the_face(astronaut):
    from shapemetric.face.landmarks import DlibDetector

    detector = DlibDetector()
    face = detector.detect(astronaut)[0]
    np.testing.assert_allclose(detector.landmarks_in(astronaut, face.box), face.landmarks)
    centre, half = (face.box[:2] + face.box[2:]) / 2, (face.box[2:] - face.box[:2])
    found = detector.detect_in(astronaut, np.r_[centre - half, centre + half])
    assert len(found) == 1 and iou(found[0].box, face.box) > 0.6
    eye = np.linalg.norm(face.landmarks[36] - face.landmarks[45])
    assert np.abs(found[0].landmarks - face.landmarks).max() < 0.15 * eye
    assert detector.detect_in(astronaut, np.array([0.0, 0.0, 60.0, 60.0])) == []  # no face
    assert detector.detect_in(astronaut, np.array([-90.0, -90.0, -10.0, -10.0])) == []
    with pytest.raises(InvalidInputError, match="box"):
        detector.landmarks_in(astronaut, np.array([10.0, 10.0, 5.0, 20.0]))
