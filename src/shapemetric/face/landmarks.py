"""Face detection and 68-point landmarks (thesis §5.2.1), behind a small detector interface.

The thesis uses Le et al. (2012); we use dlib's HOG face detector and its 68-point
ensemble-of-regression-trees predictor (Kazemi and Sullivan, 2014) trained on iBUG 300-W, with
the same 68-point layout (`shapemetric.face.parts`). Any object with a
``detect(pixels) -> list[DetectedFace]`` method can replace it.

dlib and face_recognition_models are optional (``pip install 'shapemetric[face]'``): dlib is
imported, and the landmark model file that face_recognition_models ships is found (without
importing that package), only when a `DlibDetector` first detects.
"""

from __future__ import annotations

import importlib.util
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.face.image_io import PIP_LINE, validate_pixels
from shapemetric.face.parts import N_LANDMARKS

QUICK_SIDE = 400
"""Longer side (pixels) of the copy the first, quick HOG pass runs on, without upsampling: it
finds faces from about 80 px at 400 px, a fifth of the photo's longer side. On the 100
shared Helen photos it finds the annotated face on 99, as the thorough pass does, in a
fourteenth of the time (`docs/decisions`)."""

QUICK_THRESHOLD = 0.1
"""Smallest HOG score the quick pass accepts: it drops the false face the quick pass finds on
the suit of the bundled astronaut portrait (score 0.01; her face scores 1.7)."""

DETECT_SIDE = 1000
"""Longer side (pixels) of the copy the thorough HOG pass runs on, when the quick one finds
no face."""

UPSAMPLE = 1
"""Times the thorough pass upsamples the image (finds faces down to about 40 px at 1000 px)."""

UPRIGHT_ROLL = 15.0
"""Eye-line tilt (degrees) above which a face's landmarks are found again on a copy of the
face turned upright (`DlibDetector.detect`): the 68-point predictor, trained on faces about
upright, misplaces the landmarks of a face tilted 30 degrees or more."""

UPRIGHT_PASSES = 2
"""Times a tilted face is turned upright, the second from the first's better eye line (a face
level after the first is left alone): of the 400 Helen faces turned by 30 or 45 degrees
either way, it found one more than a single pass (365 against 364)."""

REGION_SIDE = 240
"""Longer side (pixels) of the copy `DlibDetector.detect_in` searches a region on."""

TURNS = (10.0, -10.0, 20.0, -20.0)
"""When the first pass finds no face, copies turned by these angles (degrees) are searched on
its copy (a tilted face the HOG detector, trained on upright faces, misses). A face scoring
`QUICK_THRESHOLD` or more there is taken before the thorough pass, which is several times
dearer (0.27-0.43 s against about 0.02 s a turned copy on a 2-core machine); a fainter one
only when the thorough pass finds nothing either."""


@dataclass(frozen=True, eq=False)
class DetectedFace:
    """One detected face.

    Attributes
    ----------
    box : (4,) float64
        (x0, y0, x1, y1) in pixels of the full image, 0-based, x1/y1 exclusive.
    landmarks : (68, 2) float64
        (x, y) in pixels of the full image, 0-based (pixel centres at integers).
    score : float
        The detector's confidence (dlib's HOG score; larger is surer).
    """

    box: np.ndarray
    landmarks: np.ndarray
    score: float = 0.0

    def __post_init__(self) -> None:
        box = np.array(self.box, dtype=np.float64)
        landmarks = np.array(self.landmarks, dtype=np.float64)
        if box.shape != (4,):
            raise InvalidInputError(f"box should have shape (4,), shape is {box.shape}")
        if landmarks.shape != (N_LANDMARKS, 2):
            raise InvalidInputError(
                f"landmarks should have shape ({N_LANDMARKS}, 2), shape is {landmarks.shape}"
            )
        for a in (box, landmarks):
            a.setflags(write=False)
        object.__setattr__(self, "box", box)
        object.__setattr__(self, "landmarks", landmarks)


def _cv2():
    try:
        import cv2
    except ImportError:
        raise ImportError(f"face detection needs OpenCV: {PIP_LINE}") from None
    return cv2


def _copy(image: np.ndarray, side: int) -> tuple[np.ndarray, float, float]:
    """The image resized (area) so that its longer side is at most ``side``, and the scale
    factors (x, y) back to the image's pixels."""
    h, w = image.shape[:2]
    scale = min(1.0, side / max(h, w))
    if scale == 1.0:
        return image, 1.0, 1.0
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    small = _cv2().resize(image, size, interpolation=_cv2().INTER_AREA)
    return small, w / size[0], h / size[1]


@runtime_checkable
class FaceDetector(Protocol):
    """Anything that finds faces and their 68 landmarks in an (H, W, 3) uint8 RGB image."""

    def detect(self, pixels: np.ndarray) -> list[DetectedFace]:
        """All faces in the image, in pixels of the image."""
        ...


class DlibDetector:
    """dlib's HOG face detector plus its 68-point shape predictor.

    Two passes: the HOG detector first runs on a copy whose longer side is `quick_side`
    pixels, without upsampling; only when that finds no face does it run on a copy of
    `detect_side` pixels with `upsample` upsamplings (smaller images are never enlarged);
    copies turned by `TURNS` come between the two. Each box is scaled back and the predictor
    runs on the full-resolution image inside it; a face tilted more than `UPRIGHT_ROLL`
    degrees gets its landmarks again from a copy of it turned upright. The models are loaded
    once, on the first `detect`, and shared by all instances.

    Parameters
    ----------
    detect_side : int
        Longer side (pixels) of the thorough pass's copy.
    upsample : int
        HOG upsamplings of the thorough pass.
    quick_side : int or None
        Longer side (pixels) of the quick pass's copy; None for the thorough pass alone
        (finds small faces beside a large one, at about 14 times the cost).
    """

    _models: tuple | None = None
    _lock = threading.Lock()
    #: dlib's models are not safe to run from several threads at once (it crashed when the
    #: app served two uploads together): every detection holds this lock
    _run_lock = threading.Lock()

    def __init__(
        self,
        detect_side: int = DETECT_SIDE,
        upsample: int = UPSAMPLE,
        quick_side: int | None = QUICK_SIDE,
    ) -> None:
        for name, side in (("detect_side", detect_side), ("quick_side", quick_side)):
            if side is not None and side < 64:
                raise InvalidInputError(f"{name} must be >= 64 pixels, got {side}")
        if upsample < 0:
            raise InvalidInputError(f"upsample must be >= 0, got {upsample}")
        self.detect_side = int(detect_side)
        self.upsample = int(upsample)
        self.quick_side = None if quick_side is None else int(quick_side)

    @classmethod
    def _load(cls) -> tuple:
        with cls._lock:
            if cls._models is None:
                try:
                    import dlib

                    path = _model_file(PREDICTOR_FILE)
                except ImportError:
                    raise ImportError(
                        f"face detection needs dlib and face_recognition_models: {PIP_LINE}"
                    ) from None
                predictor = dlib.shape_predictor(path)
                cls._models = (dlib, dlib.get_frontal_face_detector(), predictor)
        return cls._models

    def detect(self, pixels: np.ndarray) -> list[DetectedFace]:
        """Faces of an image, largest first.

        Parameters
        ----------
        pixels : (H, W, 3) uint8, RGB

        Returns
        -------
        list of DetectedFace, in pixels of the input, sorted by decreasing box area.
        """
        dlib, hog, predictor = self._load()
        image = np.ascontiguousarray(validate_pixels(pixels))
        side, upsample, threshold = (
            (self.quick_side, 0, QUICK_THRESHOLD)
            if self.quick_side is not None
            else (self.detect_side, self.upsample, 0.0)
        )
        with self._run_lock:
            faces = self._search(dlib, hog, predictor, image, side, upsample, threshold)
            for _ in range(UPRIGHT_PASSES):  # the second from the first's better eye line
                faces = [self._upright(dlib, hog, predictor, image, face) for face in faces]
            return faces

    def _search(self, dlib, hog, predictor, image, side, upsample, threshold):
        """The passes of `detect` (class notes), under its lock: faces, largest first."""
        small, sx, sy = _copy(image, side)
        faces = self._detect(
            dlib, hog, predictor, image, small, sx, sy, upsample, threshold=threshold
        )
        if faces:
            return faces
        # harder: the photo turned a little either way, on the first pass's copy
        turned = (self._turned(dlib, hog, predictor, image, side, a) for a in TURNS)
        if self.quick_side is None:
            return next((f for f in turned if f), [])
        kept = []
        for faces in turned:  # a clear face on a turned copy needs no thorough pass
            if faces and max(f.score for f in faces) >= QUICK_THRESHOLD:
                return faces
            kept.append(faces)
        small, sx, sy = _copy(image, self.detect_side)
        faces = self._detect(dlib, hog, predictor, image, small, sx, sy, self.upsample)
        return faces or next((f for f in kept if f), [])

    def _upright(self, dlib, hog, predictor, image, face: DetectedFace) -> DetectedFace:
        """``face``, its landmarks found again on a copy of it turned upright when its eye
        line (points 36 to 45) is tilted more than `UPRIGHT_ROLL` degrees: the copy is cut
        about the face (twice its landmarks' extent), turned so that the eye line is level,
        searched as `detect_in` searches a region (upsampled once when that finds nothing),
        and the landmarks of the face found nearest its centre are turned back. The face as
        found when the copy holds none."""
        roll = eye_roll(face.landmarks)
        if abs(roll) <= UPRIGHT_ROLL:
            return face
        centre = face.landmarks.mean(axis=0)
        size = max(16, int(np.ceil(2.0 * np.ptp(face.landmarks, axis=0).max())))
        # upsampled once when the copy shows nothing: a faint face (sunglasses)
        found = self._turned_search(
            dlib, hog, predictor, image, centre, size, roll, REGION_SIDE, upsamples=(0, 1)
        )
        if not found:
            return face
        best = min(found, key=lambda f: np.linalg.norm(f.landmarks.mean(axis=0) - centre))
        return DetectedFace(box=face.box, landmarks=best.landmarks, score=face.score)

    def _turned(self, dlib, hog, predictor, image, side, angle) -> list[DetectedFace]:
        """Faces found on the image turned by ``angle`` degrees about its centre, their boxes
        and landmarks turned back into the image (a box: the bounds of the turned one)."""
        cv2 = _cv2()
        h, w = image.shape[:2]
        turn = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), angle, 1.0)
        turned = np.ascontiguousarray(
            cv2.warpAffine(
                image, turn, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
        )
        small, sx, sy = _copy(turned, side)
        found = self._detect(dlib, hog, predictor, turned, small, sx, sy, 0, threshold=0.0)
        back = cv2.invertAffineTransform(turn)
        faces = []
        for face in found:
            x0, y0, x1, y1 = face.box
            corners = (
                np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) @ back[:, :2].T + back[:, 2]
            )
            box = np.r_[corners.min(0), corners.max(0)]
            landmarks = face.landmarks @ back[:, :2].T + back[:, 2]
            faces.append(DetectedFace(box=box, landmarks=landmarks, score=face.score))
        return faces

    def _detect(
        self,
        dlib,
        hog,
        predictor,
        image,
        small,
        sx,
        sy,
        upsample=None,
        offset=(0.0, 0.0),
        threshold=0.0,
    ) -> list[DetectedFace]:
        """HOG on ``small`` (detections scoring at least ``threshold``); boxes scaled by
        (sx, sy) and moved by ``offset`` into ``image``, where the predictor runs."""
        upsample = self.upsample if upsample is None else upsample
        rects, scores, _ = hog.run(small, upsample, threshold)
        ox, oy = offset
        faces = []
        for rect, score in zip(rects, scores, strict=True):
            box = np.array(
                [
                    rect.left() * sx + ox,
                    rect.top() * sy + oy,
                    (rect.right() + 1) * sx + ox,
                    (rect.bottom() + 1) * sy + oy,
                ]
            )
            full = dlib.rectangle(
                round(box[0]), round(box[1]), round(box[2]) - 1, round(box[3]) - 1
            )
            shape = predictor(image, full)
            points = np.array([[p.x, p.y] for p in shape.parts()], dtype=np.float64)
            faces.append(DetectedFace(box=box, landmarks=points, score=float(score)))
        faces.sort(key=lambda f: -(f.box[2] - f.box[0]) * (f.box[3] - f.box[1]))
        return faces

    def landmarks_in(self, pixels: np.ndarray, box: np.ndarray, roll: float = 0.0) -> np.ndarray:
        """The 68 landmarks of the face inside a given box, without detection (about 1.5 ms).

        This is the fast half of `detect`, for tracking a face from frame to frame: the box
        should look like a box the HOG detector would give (square, about brow to chin). The
        predictor always returns 68 points, face or not: whether a face is still there is
        `detect_in`'s question.

        Parameters
        ----------
        pixels : (H, W, 3) uint8, RGB
        box : (4,) float
            (x0, y0, x1, y1), pixels of the image, x1/y1 exclusive; it may reach outside it.
        roll : float
            Degrees to turn the face by first (its tilt, `eye_roll`; 0: as it is): ``box`` is
            then the face's box once turned so about the box's centre, the predictor, trained
            on upright faces, runs on a copy of the face turned upright, and the points are
            turned back.

        Returns
        -------
        (68, 2) float64, (x, y) in pixels of the image, 0-based.
        """
        dlib, _, predictor = self._load()
        image = np.ascontiguousarray(validate_pixels(pixels))
        b = np.asarray(box, dtype=np.float64)
        if b.shape != (4,) or not np.all(np.isfinite(b)) or b[2] <= b[0] or b[3] <= b[1]:
            raise InvalidInputError(f"box should be (x0, y0, x1, y1) with x1 > x0, y1 > y0, is {b}")
        back = None
        if roll:  # the box's content turned upright, the box centred in it
            centre = (b[:2] + b[2:]) / 2
            size = max(16, int(np.ceil(2.0 * float(np.max(b[2:] - b[:2])))))
            image, turn = _turned_crop(image, centre, roll, size)
            b = b - np.r_[centre, centre] + (size - 1) / 2
            back = _cv2().invertAffineTransform(turn)
        rect = dlib.rectangle(round(b[0]), round(b[1]), round(b[2]) - 1, round(b[3]) - 1)
        with self._run_lock:
            shape = predictor(image, rect)
        points = np.array([[p.x, p.y] for p in shape.parts()], dtype=np.float64)
        return points if back is None else points @ back[:, :2].T + back[:, 2]

    def detect_in(
        self, pixels: np.ndarray, region: np.ndarray, side: int = REGION_SIDE, roll: float = 0.0
    ) -> list[DetectedFace]:
        """Faces inside a region of the image, found on a small copy of the region only.

        A cheap check that a tracked face is still there (about 5 ms for a region of 240 px,
        against 40-120 ms for `detect` on a 640 x 480 frame): the region is cut out, resized
        so that its longer side is `side` pixels, and searched without upsampling, so faces
        of about a third of the region or more are found.

        Parameters
        ----------
        pixels : (H, W, 3) uint8, RGB
        region : (4,) float
            (x0, y0, x1, y1), pixels of the image; clipped to it.
        side : int
            Longer side (pixels) of the copy searched.
        roll : float
            Degrees to turn the region by first, about its centre (the tilt of the face looked
            for; 0: as it is): a face found on the turned copy has its landmarks turned back
            and its box centred on the turned-back centre, square in the face's own upright
            frame (as `landmarks_in` takes it with ``roll``).

        Returns
        -------
        list of DetectedFace, in pixels of the whole image, sorted by decreasing box area;
        empty when the region holds no face (or lies outside the image).
        """
        dlib, hog, predictor = self._load()
        cv2 = _cv2()
        image = np.ascontiguousarray(validate_pixels(pixels))
        h, w = image.shape[:2]
        r = np.asarray(region, dtype=np.float64)
        if r.shape != (4,) or not np.all(np.isfinite(r)):
            raise InvalidInputError(f"region should be a finite (x0, y0, x1, y1), is {r}")
        if roll:
            if min(r[2] - r[0], r[3] - r[1]) < 16:
                return []
            size = max(16, int(np.ceil(float(np.max(r[2:] - r[:2])))))
            with self._run_lock:
                return self._turned_search(
                    dlib, hog, predictor, image, (r[:2] + r[2:]) / 2, size, roll, side
                )
        x0, y0 = max(0, int(np.floor(r[0]))), max(0, int(np.floor(r[1])))
        x1, y1 = min(w, int(np.ceil(r[2]))), min(h, int(np.ceil(r[3])))
        if x1 - x0 < 16 or y1 - y0 < 16:
            return []
        crop = image[y0:y1, x0:x1]
        scale = side / max(crop.shape[:2])
        size = (max(1, round(crop.shape[1] * scale)), max(1, round(crop.shape[0] * scale)))
        interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
        small = np.ascontiguousarray(cv2.resize(crop, size, interpolation=interpolation))
        sx, sy = crop.shape[1] / size[0], crop.shape[0] / size[1]
        with self._run_lock:
            return self._detect(
                dlib, hog, predictor, image, small, sx, sy, upsample=0, offset=(x0, y0)
            )

    def _turned_search(
        self, dlib, hog, predictor, image, centre, size, roll, side, upsamples=(0,)
    ) -> list[DetectedFace]:
        """Faces on the ``size``-pixel square about ``centre`` turned by ``roll`` degrees
        (a face tilted so comes out upright), searched on a copy of ``side`` pixels (upsampled
        by each of ``upsamples`` in turn until one finds a face); landmarks turned back into
        the image, each box moved to its turned-back centre (its side kept). The caller holds
        the run lock."""
        cv2 = _cv2()
        crop, turn = _turned_crop(image, centre, roll, size)
        interpolation = cv2.INTER_AREA if size > side else cv2.INTER_LINEAR
        small = np.ascontiguousarray(cv2.resize(crop, (side, side), interpolation=interpolation))
        scale = size / side
        for upsample in upsamples:
            found = self._detect(dlib, hog, predictor, crop, small, scale, scale, upsample)
            if found:
                break
        back = cv2.invertAffineTransform(turn)
        faces = []
        for face in found:
            middle = (face.box[:2] + face.box[2:]) / 2 @ back[:, :2].T + back[:, 2]
            half = (face.box[2:] - face.box[:2]) / 2
            landmarks = face.landmarks @ back[:, :2].T + back[:, 2]
            box = np.r_[middle - half, middle + half]
            faces.append(DetectedFace(box=box, landmarks=landmarks, score=face.score))
        return faces


def eye_roll(landmarks: np.ndarray) -> float:
    """A face's tilt, degrees: the angle of its eye line (points 36 to 45) from the image's
    x axis, positive when the eye on the viewer's right (point 45) is the lower (y down)."""
    eye = np.asarray(landmarks, dtype=np.float64)[45] - np.asarray(landmarks)[36]
    return float(np.degrees(np.arctan2(eye[1], eye[0])))


def _turned_crop(image: np.ndarray, centre, roll: float, size: int):
    """(crop (size, size, 3), turn (2, 3)): the image about ``centre`` turned by ``roll``
    degrees (a face tilted by ``roll`` comes out upright), ``centre`` at the crop's middle;
    ``turn`` maps image pixels to crop pixels."""
    cv2 = _cv2()
    centre = np.asarray(centre, dtype=np.float64)
    turn = cv2.getRotationMatrix2D((float(centre[0]), float(centre[1])), roll, 1.0)
    turn[:, 2] += (size - 1) / 2 - centre
    crop = cv2.warpAffine(
        image, turn, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    return np.ascontiguousarray(crop), turn


PREDICTOR_FILE = "shape_predictor_68_face_landmarks.dat"
"""dlib's 68-point landmark model, in face_recognition_models' ``models`` folder."""


def _model_file(name: str) -> str:
    """The path of a model file of face_recognition_models, found without importing that
    package: its ``__init__`` only names these files, through the deprecated pkg_resources,
    whose import costs about 50 ms of every photo's run.

    Raises
    ------
    ImportError
        The package or the file is not installed.
    """
    spec = importlib.util.find_spec("face_recognition_models")
    folders = [] if spec is None else list(spec.submodule_search_locations or [])
    for folder in folders:
        path = Path(folder) / "models" / name
        if path.is_file():
            return str(path)
    raise ImportError(f"face_recognition_models with models/{name} is not installed")


def load_detector(detector: FaceDetector | None = None) -> float:
    """Load dlib's models now, if ``detector`` (None: the default) is dlib's and they are not
    loaded yet (once a process); the seconds it took, so that a timing of detection does not
    count the loading."""
    if detector is not None and not isinstance(detector, DlibDetector):
        return 0.0
    start = time.perf_counter()
    DlibDetector._load()
    return time.perf_counter() - start


def detect_faces(pixels: np.ndarray, detector: FaceDetector | None = None) -> list[DetectedFace]:
    """All faces of an image and their 68 landmarks.

    Parameters
    ----------
    pixels : (H, W, 3) uint8, RGB
    detector : FaceDetector, optional
        A `DlibDetector()` when omitted.

    Returns
    -------
    list of DetectedFace (possibly empty), pixels of the input.
    """
    validate_pixels(pixels)
    return (detector or DlibDetector()).detect(pixels)
