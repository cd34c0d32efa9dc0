"""Tilted faces in video: landmarks and checks on a copy turned upright, tracks that hold."""

from pathlib import Path

import numpy as np
import pytest

from shapemetric.datasets.pts import read_pts
from shapemetric.face.image_io import read_image
from shapemetric.face.tracking import FaceTracker, _rotate

HELEN = Path(__file__).resolve().parents[3] / "shared" / "data" / "faces" / "helen_test"
PHOTO = "297461011_1"  # one face, looking at the camera
TILT = 45.0


def test_rotate_follows_opencv_and_its_inverse_is_minus_the_angle():
    cv2 = pytest.importorskip("cv2")
    v = np.array([3.0, -1.5])
    turn = cv2.getRotationMatrix2D((0.0, 0.0), 30.0, 1.0)
    np.testing.assert_allclose(_rotate(v, 30.0), turn[:, :2] @ v)
    np.testing.assert_allclose(_rotate(_rotate(v, 30.0), -30.0), v)
    np.testing.assert_array_equal(_rotate(v, 0.0), v)


def _tilted_frames(n: int):
    """(frames, true landmarks): the photo at 640 px, turned by TILT degrees, panning."""
    import cv2

    pixels = read_image(HELEN / f"{PHOTO}.jpg").pixels
    truth = read_pts(HELEN / f"{PHOTO}.pts")
    h, w = pixels.shape[:2]
    scale = min(1.0, 640 / max(h, w))
    size = (int(w * scale), int(h * scale))
    frames, points = [], []
    for k in range(n):
        turn = cv2.getRotationMatrix2D((w / 2, h / 2), TILT, scale)
        turn[:, 2] += [size[0] / 2 - w / 2 + 2 * k, size[1] / 2 - h / 2]
        frames.append(cv2.warpAffine(pixels, turn, size, borderMode=cv2.BORDER_REPLICATE))
        points.append(truth @ turn[:, :2].T + turn[:, 2])
    return frames, points


def _error(found, truth) -> float:
    """Mean landmark error over the inter-ocular distance (points 36 and 45)."""
    inter_ocular = np.linalg.norm(truth[36] - truth[45])
    return float(np.linalg.norm(found - truth, axis=1).mean() / inter_ocular)


class _IgnoresRoll:
    """dlib's detector asked as a tracker asked it before tilted faces were turned upright."""

    def __init__(self):
        from shapemetric.face.landmarks import DlibDetector

        self.inner = DlibDetector()

    def detect(self, pixels):
        return self.inner.detect(pixels)

    def detect_in(self, pixels, region, **roll):
        return self.inner.detect_in(pixels, region)

    def landmarks_in(self, pixels, box, **roll):
        return self.inner.landmarks_in(pixels, box)


def _track(detector, frames, points):
    tracker = FaceTracker(detector, verify_every=4)
    errors = []
    for k, (frame, truth) in enumerate(zip(frames, points, strict=True)):
        faces = tracker.update(np.ascontiguousarray(frame), k / 25)
        assert len(faces) <= 1
        errors.append(_error(faces[0].raw, truth) if faces else np.inf)
    return np.array(errors), tracker.counts


def _needs_dlib_and_helen() -> None:
    pytest.importorskip("dlib")
    pytest.importorskip("face_recognition_models")
    if not HELEN.is_dir():
        pytest.skip(f"Helen test photos not found at {HELEN}")


def test_a_face_tilted_45_degrees_keeps_its_track_and_its_landmarks():
    _needs_dlib_and_helen()
    from shapemetric.face.landmarks import DlibDetector

    frames, points = _tilted_frames(16)
    errors, counts = _track(DlibDetector(), frames, points)
    # one detection, one track, never lost; landmarks as good as on an upright face
    assert counts["detections"] == 1 and counts["tracks"] == 1 and counts["lost"] == 0
    assert np.all(np.isfinite(errors)) and np.median(errors) < 0.04
    # without the upright copy the predictor misplaces them (and the track is lost)
    without, _ = _track(_IgnoresRoll(), frames, points)
    assert np.median(without) > 2 * np.median(errors)


def test_landmarks_in_and_detect_in_turn_a_tilted_face_upright():
    _needs_dlib_and_helen()
    from shapemetric.face.landmarks import DlibDetector, eye_roll

    frames, points = _tilted_frames(1)
    frame, truth = np.ascontiguousarray(frames[0]), points[0]
    detector = DlibDetector()
    roll = eye_roll(truth)
    # the image turned by TILT (as OpenCV turns, counter-clockwise on screen) tilts the face by
    # minus TILT; turning it by its roll brings it back upright
    assert roll == pytest.approx(-TILT + eye_roll(read_pts(HELEN / f"{PHOTO}.pts")), abs=1e-6)
    centre = truth.mean(axis=0)
    region = np.r_[centre - 150, centre + 150]
    # searched upright, the face is found, centred where it is, its landmarks close
    found = detector.detect_in(frame, region, roll=roll)
    assert len(found) == 1
    assert _error(found[0].landmarks, truth) < 0.05
    box = found[0].box
    assert np.linalg.norm((box[:2] + box[2:]) / 2 - centre) < 0.3 * (box[2] - box[0])
    # the predictor in that box, turned upright: the same landmarks
    again = detector.landmarks_in(frame, box, roll=roll)
    assert _error(again, truth) < 0.05
    # no roll: the plain predictor in the box as given
    np.testing.assert_array_equal(
        detector.landmarks_in(frame, box, roll=0.0), detector.landmarks_in(frame, box)
    )
    assert _error(detector.landmarks_in(frame, box), truth) > 2 * _error(again, truth)
