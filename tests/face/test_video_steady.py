"""A beautified video stays steady: the edit moves with the face, and a face that leaves and
comes back keeps its target (benchmarks/video_jitter.py measures both on moving clips)."""

from importlib.resources import files

import numpy as np
import pytest

pytest.importorskip("dlib")
pytest.importorskip("face_recognition_models")

FPS = 30


@pytest.fixture(scope="module")
def prior():
    from shapemetric import models
    from shapemetric.face.prior import FacePrior

    return FacePrior.load(models.bundled(models.DEFAULTS["face"]) / "prior.npz")


@pytest.fixture(scope="module")
def still():
    """The bundled astronaut photo (public domain) and its face's landmarks."""
    from shapemetric.face.image_io import read_image
    from shapemetric.face.landmarks import DlibDetector

    pixels = read_image(files("shapemetric.data") / "astronaut.jpg").pixels
    return pixels, DlibDetector().detect(pixels)[0].landmarks


def camera(k: int, centre: np.ndarray) -> np.ndarray:
    """Frame k's camera, (2, 3): zooming, turning and panning about the face."""
    scale, angle = 1 + 0.02 * k, np.deg2rad(1.5 * k)
    linear = scale * np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return np.hstack([linear, (centre + np.array([3.0 * k, -2.0 * k]) - linear @ centre)[:, None]])


def seen(points: np.ndarray, affine: np.ndarray) -> np.ndarray:
    return points @ affine[:, :2].T + affine[:, 2]


def unseen(points: np.ndarray, affine: np.ndarray) -> np.ndarray:
    return (points - affine[:, 2]) @ np.linalg.inv(affine[:, :2]).T


class ScriptedTracker:
    """Stands in for a FaceTracker: frame k's faces are ``script[k]``, (track id, landmarks)
    pairs."""

    def __init__(self, script):
        self.script, self.frame, self.counts = script, -1, {"tracks": 0}

    def update(self, pixels, t):
        from shapemetric.face.tracking import TrackedFace

        self.frame += 1
        return [
            TrackedFace(i, np.r_[p.min(axis=0) - 5, p.max(axis=0) + 5], p, p)
            for i, p in self.script[self.frame]
        ]


def _run(prior, script, pixels, times):
    from shapemetric.face.video import VideoBeautifier

    beautifier = VideoBeautifier(prior, tracker=ScriptedTracker(script))
    return beautifier, [beautifier.process(pixels, t) for t in times]


def test_a_still_face_gets_the_same_edit_every_frame(prior, still):
    pixels, landmarks = still
    _, results = _run(prior, [[(0, landmarks)]] * 4, pixels, np.arange(4) / FPS)
    assert all(r.reshaped for r in results)
    for r in results[1:]:  # zero output jitter: the same targets and pixels, frame after frame
        np.testing.assert_array_equal(r.landmarks_after[0], results[0].landmarks_after[0])
        np.testing.assert_array_equal(r.pixels, results[0].pixels)
    assert np.abs(results[0].landmarks_after[0] - landmarks).max() > 1.0  # and it was changed


def test_the_edit_moves_with_the_camera(prior, still):
    import cv2

    pixels, landmarks = still
    cameras = [camera(k, landmarks.mean(axis=0)) for k in range(6)]
    faces = [seen(landmarks, a) for a in cameras]
    from shapemetric.face.video import VideoBeautifier

    beautifier = VideoBeautifier(prior, tracker=ScriptedTracker([[(0, p)] for p in faces]))
    edits = []
    for k, a in enumerate(cameras):
        result = beautifier.process(cv2.warpAffine(pixels, a, (512, 512)), k / FPS)
        edits.append(unseen(result.landmarks_after[0], a) - unseen(faces[k], a))
    # in the face's own frame the edit is one and the same: the target is kept as a change of
    # metric, and the metric does not see the camera
    np.testing.assert_allclose(edits, [edits[0]] * len(edits), atol=1e-9)
    assert np.abs(edits[0]).max() > 1.0


def _return(prior, pixels, first, back, gap_seconds):
    """A face seen for 3 frames, gone for about ``gap_seconds``, back as a new track whose
    landmarks are ``back`` for 2 frames."""
    gap = int(round(gap_seconds * FPS))
    script = [[(0, first)]] * 3 + [[]] * gap + [[(1, back)]] * 2
    return _run(prior, script, pixels, np.arange(len(script)) / FPS)


def test_a_face_that_comes_back_keeps_its_edit(prior, still):
    pixels, landmarks = still
    rng = np.random.default_rng(0)
    back = landmarks + rng.normal(0.0, 0.5, landmarks.shape)  # found again, a little apart
    beautifier, results = _return(prior, pixels, landmarks, back, 1.5)
    assert results[0].face_ids == results[-1].face_ids == (0,)
    assert beautifier.counts["returned"] == 1
    before = results[0].landmarks_after[0] - landmarks
    after = results[-1].landmarks_after[0] - back
    kept = np.abs(after - before).max()
    # forgotten (away longer than remembered), the same landmarks get a new target
    from shapemetric.face.video import REMEMBER_SECONDS

    forgetful, again = _return(prior, pixels, landmarks, back, REMEMBER_SECONDS + 1)
    assert forgetful.counts["returned"] == 0
    assert again[0].face_ids == (0,) and again[-1].face_ids == (1,)
    new = np.abs(again[-1].landmarks_after[0] - back - before).max()
    assert kept < 0.2 and kept < 0.5 * new  # pixels: the kept edit barely moved


def test_another_face_coming_in_gets_its_own_target(prior, still):
    pixels, landmarks = still
    other = landmarks.copy()
    centre = other.mean(axis=0)
    other[:17] = centre + (other[:17] - centre) * np.array([1.25, 1.0])  # a wider jaw
    other[48:] = centre + (other[48:] - centre) * np.array([0.8, 1.0])  # a narrower mouth
    beautifier, results = _return(prior, pixels, landmarks, other, 1.5)
    assert results[-1].face_ids == (1,) and beautifier.counts["returned"] == 0


def test_a_face_found_again_at_once_where_it_was_is_the_same_face(prior, still):
    """As a face leaves through the frame's edge its landmarks bend; a track lost and found
    again there within HANDOVER_SECONDS is taken as the same face on a looser shape test."""
    from shapemetric.face.metric import projection_metric
    from shapemetric.face.video import HANDOVER_SAME_FACE, HANDOVER_SECONDS, SAME_FACE

    pixels, landmarks = still
    bent = landmarks.copy()
    centre = bent.mean(axis=0)
    for factor in np.linspace(1.0, 1.2, 40):  # bend the jaw until it is between the two tests
        bent[:17] = centre + (landmarks[:17] - centre) * np.array([factor, 1.0])
        tails = [prior.project(projection_metric(p))[prior.n_fixed :] for p in (landmarks, bent)]
        if SAME_FACE < np.linalg.norm(tails[1] - tails[0]) < HANDOVER_SAME_FACE:
            break
    else:
        pytest.fail("no bend between the two distances")
    quick, results = _return(prior, pixels, landmarks, bent, HANDOVER_SECONDS / 2)
    assert results[-1].face_ids == (0,) and quick.counts["returned"] == 1
    slow, results = _return(prior, pixels, landmarks, bent, 2 * HANDOVER_SECONDS)
    assert results[-1].face_ids == (1,) and slow.counts["returned"] == 0


def _moving_clip(still, n: int, blank=(), seed: int = 0) -> list[np.ndarray]:
    """The astronaut through a moving camera, with noise; the frames in ``blank`` a wall."""
    import cv2

    pixels, landmarks = still
    rng = np.random.default_rng(seed)
    frames = []
    for k in range(n):
        frame = cv2.warpAffine(pixels, camera(k / 4, landmarks.mean(axis=0)), (512, 512))
        if k in blank:
            frame = np.full_like(frame, 128)
        noisy = frame + rng.normal(0.0, 1.0, frame.shape)
        frames.append(np.clip(noisy, 0, 255).astype(np.uint8))
    return frames


def test_the_same_video_gives_the_same_output(prior, still):
    from shapemetric.face.video import VideoBeautifier

    frames = _moving_clip(still, 8)
    runs = []
    for _ in range(2):
        beautifier = VideoBeautifier(prior)
        runs.append([beautifier.process(f, k / FPS) for k, f in enumerate(frames)])
    assert all(r.reshaped for r in runs[0])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a.pixels, b.pixels)
        np.testing.assert_array_equal(a.landmarks_after[0], b.landmarks_after[0])


def test_the_astronaut_leaving_and_coming_back_keeps_her_face(prior, still):
    from shapemetric.face.video import VideoBeautifier

    gone = set(range(8, 32))  # 0.8 s of a wall, then the face again where the camera is
    frames = _moving_clip(still, 40, blank=gone)
    beautifier = VideoBeautifier(prior)
    results = [beautifier.process(f, k / FPS) for k, f in enumerate(frames)]
    _, landmarks = still
    ids = []  # the astronaut's face id in each frame (the suit can hold a false face too)
    for k, result in enumerate(results):
        true = seen(landmarks, camera(k / 4, landmarks.mean(axis=0)))
        ids += [
            i
            for f, i in zip(result.faces, result.face_ids, strict=True)
            if np.abs(f.landmarks - true).mean() < 10
        ]
    assert all(r.faces == () for r in results[9:32])
    assert len(ids) >= 14 and set(ids) == {0}  # a new track, the same face: its target kept
    assert beautifier.counts["returned"] >= 1
