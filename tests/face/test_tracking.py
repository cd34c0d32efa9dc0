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

    def detect_in(self, pixels, region, **roll):
        self.calls["detect_in"] += 1
        face = self._face(pixels)
        return [] if face is None or iou(face.box, region) == 0 else [face]

    def landmarks_in(self, pixels, box, **roll):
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


class RecordingDetector(FakeDetector):
    """A FakeDetector that records the boxes the predictor is given, adds noise to its
    landmarks (``noise`` pixels) and can fail its checks (``blind``)."""

    def __init__(self, noise: float = 0.0):
        super().__init__()
        self.boxes, self.noise, self.blind = [], noise, False
        self.rng = np.random.default_rng(3)

    def detect_in(self, pixels, region, **roll):
        return [] if self.blind else super().detect_in(pixels, region)

    def landmarks_in(self, pixels, box, **roll):
        self.boxes.append(np.array(box, dtype=np.float64))
        points = super().landmarks_in(pixels, box)
        return points + self.rng.normal(0.0, self.noise, points.shape)


def test_the_predictor_is_given_the_box_where_a_fast_face_is_now():
    detector = RecordingDetector()
    tracker = FaceTracker(detector, verify_every=100, redetect_every=100)
    positions = [100 + 20 * k for k in range(16)]  # 20 px a frame, a fifth of the face
    for k, x in enumerate(positions):
        tracker.update(_frame(x), k / 25)
    # the box of frame k (k >= 1) against the face's box there: a frame behind at first,
    # then where the face is, to within the dead band (about a pixel)
    lag = [abs(box[0] - x) for box, x in zip(detector.boxes, positions[1:], strict=True)]
    assert lag[0] == pytest.approx(20.0)
    assert max(lag[8:]) < 2.0
    assert tracker.counts["tracks"] == 1


def test_a_still_face_box_does_not_follow_the_landmarks_noise():
    detector = RecordingDetector(noise=0.3)
    tracker = FaceTracker(detector, verify_every=100, redetect_every=100)
    raws = [tracker.update(_frame(200), k / 25)[0].raw for k in range(30)]
    centres = np.array([(b[:2] + b[2:]) / 2 for b in detector.boxes])
    landmark_centres = np.array([r.mean(axis=0) for r in raws[:-1]])
    # each box is made from the last frame's landmarks, no further: it moves no more than
    # their mean does (a box moved by their noisy motion would move about half as much again)
    assert (
        np.linalg.norm(np.diff(centres, axis=0), axis=1).mean()
        <= 1.01 * np.linalg.norm(np.diff(landmark_centres, axis=0), axis=1).mean()
    )


@pytest.mark.parametrize("max_misses", [0, 1])
def test_a_failed_routine_check_is_forgiven_max_misses_times(max_misses):
    detector = RecordingDetector()
    tracker = FaceTracker(detector, verify_every=5, redetect_every=100, max_misses=max_misses)
    ids = []
    for k in range(16):
        detector.blind = k in (5, 10, 11)  # the quick check misses the face at its checks
        ids.append([f.track_id for f in tracker.update(_frame(200), k / 25)])
    if max_misses == 0:  # lost at the first failed check
        assert ids[4] == [0] and ids[5] == [] and tracker.counts["lost"] >= 1
    else:  # kept past the check at frame 5; lost at frame 10, the second in a row
        assert ids[:10] == [[0]] * 10 and ids[10] == []
    with pytest.raises(InvalidInputError, match="max_misses"):
        FaceTracker(detector, max_misses=-1)
