"""Face detection and 68-point landmarks (thesis §5.2.1), behind a small detector interface.

The thesis uses Le et al. (2012); we use dlib's HOG face detector and its 68-point
ensemble-of-regression-trees predictor (Kazemi and Sullivan, 2014) trained on iBUG 300-W, with
the same 68-point layout (`shapemetric.face.parts`). Any object with a
``detect(pixels) -> list[DetectedFace]`` method can replace it.

dlib and face_recognition_models are optional (``pip install 'shapemetric[face]'``) and
imported only when a `DlibDetector` first detects.
"""

from __future__ import annotations

import threading
import warnings
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.face.image_io import PIP_LINE, validate_pixels
from shapemetric.face.parts import N_LANDMARKS

DETECT_SIDE = 1000
"""Longer side (pixels) of the copy the HOG detector runs on."""

UPSAMPLE = 1
"""Times the HOG detector upsamples the image (finds faces down to about 40 px at 1000 px)."""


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


@runtime_checkable
class FaceDetector(Protocol):
    """Anything that finds faces and their 68 landmarks in an (H, W, 3) uint8 RGB image."""

    def detect(self, pixels: np.ndarray) -> list[DetectedFace]:
        """All faces in the image, in pixels of the image."""
        ...


class DlibDetector:
    """dlib's HOG face detector plus its 68-point shape predictor.

    The HOG detector runs on a copy resized so that its longer side is `detect_side` pixels
    (smaller images are not enlarged), with `upsample` upsamplings; each box is scaled back
    and the predictor runs on the full-resolution image inside it. The models are loaded once,
    on the first `detect`, and shared by all instances.

    Parameters
    ----------
    detect_side : int
        Longer side (pixels) of the detection copy.
    upsample : int
        HOG upsamplings.
    """

    _models: tuple | None = None
    _lock = threading.Lock()
    #: dlib's models are not safe to run from several threads at once (it crashed when the
    #: app served two uploads together): every detection holds this lock
    _run_lock = threading.Lock()

    def __init__(self, detect_side: int = DETECT_SIDE, upsample: int = UPSAMPLE) -> None:
        if detect_side < 64:
            raise InvalidInputError(f"detect_side must be >= 64 pixels, got {detect_side}")
        if upsample < 0:
            raise InvalidInputError(f"upsample must be >= 0, got {upsample}")
        self.detect_side = int(detect_side)
        self.upsample = int(upsample)

    @classmethod
    def _load(cls) -> tuple:
        with cls._lock:
            if cls._models is None:
                try:
                    import dlib

                    with warnings.catch_warnings():  # it imports the deprecated pkg_resources
                        warnings.simplefilter("ignore", UserWarning)
                        import face_recognition_models
                except ImportError:
                    raise ImportError(
                        f"face detection needs dlib and face_recognition_models: {PIP_LINE}"
                    ) from None
                predictor = dlib.shape_predictor(
                    face_recognition_models.pose_predictor_model_location()
                )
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
        try:
            import cv2
        except ImportError:
            raise ImportError(f"face detection needs OpenCV: {PIP_LINE}") from None
        image = np.ascontiguousarray(validate_pixels(pixels))
        h, w = image.shape[:2]
        scale = min(1.0, self.detect_side / max(h, w))
        if scale < 1.0:
            size = (max(1, round(w * scale)), max(1, round(h * scale)))
            small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
            sx, sy = w / size[0], h / size[1]
        else:
            small, sx, sy = image, 1.0, 1.0
        with self._run_lock:
            return self._detect(dlib, hog, predictor, image, small, sx, sy)

    def _detect(self, dlib, hog, predictor, image, small, sx, sy) -> list[DetectedFace]:
        rects, scores, _ = hog.run(small, self.upsample, 0.0)
        faces = []
        for rect, score in zip(rects, scores, strict=True):
            box = np.array(
                [
                    rect.left() * sx,
                    rect.top() * sy,
                    (rect.right() + 1) * sx,
                    (rect.bottom() + 1) * sy,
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
