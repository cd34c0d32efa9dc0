"""Photo beautification (thesis §5.2, Fig. 5.1): detect once, then re-render cheaply.

Steps and the timings they report (thesis Table 5.1):

(a) ``detect``: faces and 68 landmarks (`shapemetric.face.landmarks`);
(b) ``metric``: each face's projection metric M and its PCA coefficients;
(c) ``optimise``: multi-scale mean-shift to M* (`shapemetric.face.meanshift`), or, for shape
    transfer (Fig. 5.7), M with the source face's coefficients;
(d) ``reshape``: ``P* = [(1 - W) o M + W o M*] P`` for the chosen part weights (the same for
    every face, or each face its own);
(e) ``warp``: one MLS warp of the photo, made safe (`shapemetric.face.render`: the mouth and
    eyes move as pieces, contours move smoothly, no fold and no squeeze below half the area).

`FaceSession` runs (a)-(c) once, at construction, and `FaceSession.render` only (d) and (e), so
an interactive user can move part sliders at the cost of a warp. Per-face weights are a
sequence, one entry per face in the order of `FaceSession.faces`
(`shapemetric.face.render.weights_by_face` builds one from face indices):
``session.render([{"all": 0}, None])`` keeps the first face and beautifies the second.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.face.image_io import Photo
from shapemetric.face.landmarks import DetectedFace, FaceDetector, detect_faces, load_detector
from shapemetric.face.meanshift import Beautified, beautify_coefficients
from shapemetric.face.metric import projection_metric, validate_landmarks
from shapemetric.face.parts import N_LANDMARKS
from shapemetric.face.prior import FacePrior
from shapemetric.face.render import FaceWeights, render_faces

PREVIEW_SIDE = 1024
"""Longer side (pixels) of `FaceSession.preview`: about the width a browser shows a photo at."""


@dataclass(frozen=True, eq=False)
class SessionFace:
    """One face of a `FaceSession`.

    Attributes
    ----------
    box : (4,) float64
        (x0, y0, x1, y1), pixels of the photo.
    landmarks : (68, 2) float64
        Detected landmarks, pixels, 0-based.
    landmarks_after : (68, 2) float64 or None
        The reshaped landmarks of the last `FaceSession.render` (None before the first).
    beautified : Beautified
        M, M*, the coefficients before and after, and (beautification only) the mean-shift runs
        (empty ``scales`` for shape transfer).
    fraction : float or None
        How much of the intended move the last render made (`shapemetric.face.render`): 1 all
        of it, less where the full move would have squeezed or folded the photo, 0 for a face
        left unchanged (too small, or not warpable safely). None before the first render.
    """

    box: np.ndarray
    landmarks: np.ndarray
    landmarks_after: np.ndarray | None
    beautified: Beautified
    fraction: float | None = None


def target_metric(
    landmarks: np.ndarray, prior: FacePrior, source_tail: np.ndarray | None = None
) -> tuple[Beautified, float, float]:
    """Steps (b) and (c) for one face: (Beautified, metric seconds, optimise seconds).

    ``source_tail``: the coefficients after ``prior.n_fixed`` to give the face (shape
    transfer); mean-shift beautification when None."""
    t0 = time.perf_counter()
    m = projection_metric(landmarks)
    lam = prior.project(m)
    t1 = time.perf_counter()
    if source_tail is None:
        lam_star, scales = beautify_coefficients(lam, prior)
    else:
        lam_star, scales = lam.copy(), ()
        lam_star[prior.n_fixed :] = source_tail
    m_star = m + prior.component_metrics(lam_star - lam)
    t2 = time.perf_counter()
    result = Beautified(
        metric=m, metric_star=m_star, coefficients=lam, coefficients_star=lam_star, scales=scales
    )
    return result, t1 - t0, t2 - t1


class FaceSession:
    """A photo with its faces detected and their target metrics optimised, ready to render.

    Parameters
    ----------
    photo : Photo
        The input photo (see `shapemetric.face.image_io.read_image`); never modified.
    prior : FacePrior
        The face prior (68 landmarks).
    detector : FaceDetector, optional
        A `shapemetric.face.landmarks.DlibDetector()` when omitted.
    source_landmarks : (68, 2) or (k, 68, 2) array_like, optional
        Landmarks of another face (pixels of its own photo), or of several. When given, every
        face is given that face's shape (thesis Fig. 5.7, `reshape.transfer_shape`), or the
        mean shape of the several (Fig. 5.8, `reshape.average_shape`), instead of being
        beautified by mean-shift.
    grid : int
        Node spacing of the warp's grid, pixels (see `shapemetric.face.warp.mls_warp`).

    Raises
    ------
    InvalidInputError
        "no face found" when the detector finds none; bad source landmarks; a prior that is
        not for 68 landmarks.

    Notes
    -----
    `render` stores its landmarks in `faces`; share a session between threads only with a lock.
    """

    def __init__(
        self,
        photo: Photo,
        prior: FacePrior,
        detector: FaceDetector | None = None,
        *,
        source_landmarks: np.ndarray | None = None,
        grid: int = 16,
    ) -> None:
        if prior.n_landmarks != N_LANDMARKS:
            raise InvalidInputError(
                f"the face prior is for {prior.n_landmarks} landmarks, not {N_LANDMARKS}"
            )
        source_tail = None
        if source_landmarks is not None:
            stack = np.asarray(source_landmarks, dtype=np.float64)
            stack = stack[None] if stack.ndim == 2 else stack
            tails = [
                prior.project(projection_metric(validate_landmarks(s, N_LANDMARKS)))[
                    prior.n_fixed :
                ]
                for s in stack
            ]
            source_tail = np.mean(tails, axis=0)
        self.photo = photo
        self.prior = prior
        self.grid = grid
        t_load = load_detector(detector)  # dlib's models, once a process: not detection
        start = time.perf_counter()
        detected: list[DetectedFace] = detect_faces(photo.pixels, detector)
        t_detect = time.perf_counter() - start
        if not detected:
            raise InvalidInputError(
                "no face found in the photo (turned up to 20 degrees too); what helps: a larger "
                "face (about 80 pixels across or more), more upright, less covered"
            )
        faces, t_metric, t_optimise = [], 0.0, 0.0
        for face in detected:
            result, tm, to = target_metric(face.landmarks, prior, source_tail)
            t_metric += tm
            t_optimise += to
            faces.append(SessionFace(face.box, face.landmarks, None, result))
        self._faces = faces
        self._setup = {
            "load": t_load,
            "detect": t_detect,
            "metric": t_metric,
            "optimise": t_optimise,
        }
        self._render = {"reshape": 0.0, "warp": 0.0}
        self._small: tuple[int, np.ndarray] | None = None  # (side, reduced pixels) of preview

    @property
    def faces(self) -> list[SessionFace]:
        """The faces, largest first, with the landmarks of the last `render`."""
        return list(self._faces)

    @property
    def timings(self) -> dict[str, float]:
        """Seconds per step: ``load`` (dlib's models, the first session of a process only),
        ``detect``, ``metric``, ``optimise`` (construction), ``reshape``,
        ``warp`` (the last `render`; 0 before it) and ``total``, their sum."""
        steps = {**self._setup, **self._render}
        return {**steps, "total": sum(steps.values())}

    def render(self, weights: FaceWeights = None, kind: str = "rigid") -> np.ndarray:
        """Reshape every face with per-part weights and warp the photo once.

        Parameters
        ----------
        weights : mapping of part or alias name to a weight in [0, 1], or a sequence of them
            As `shapemetric.face.parts.part_weights`: all parts 1 when omitted; 0 keeps a part.
            One mapping applies to every face; a sequence gives each face of `faces` its own
            (an entry None: every part 1), as `shapemetric.face.render.face_weights`.
        kind : {"similarity", "rigid"}
            MLS variant of the warp.

        Returns
        -------
        (H, W, 3) uint8, RGB; the input's pixels when every weight is 0. A face whose weights
        are all 0 keeps its pixels while the others move (unless another face's enlarged box,
        1.5 times its extent, reaches over it).

        Raises
        ------
        InvalidInputError
            An unknown part, a weight outside [0, 1], a sequence that is not one entry per
            face, an unknown kind, or a target metric too far from a face's for the weights
            (see `reshape_landmarks`).
        """
        t0 = time.perf_counter()
        pixels, after, fractions, t_reshape = render_faces(
            self.photo.pixels,
            [f.box for f in self._faces],
            [f.landmarks for f in self._faces],
            [f.beautified.metric_star for f in self._faces],
            weights,
            kind=kind,
            grid=self.grid,
        )
        total = time.perf_counter() - t0
        for a in after:
            a.setflags(write=False)
        self._faces = [
            SessionFace(f.box, f.landmarks, a, f.beautified, fraction)
            for f, a, fraction in zip(self._faces, after, fractions, strict=True)
        ]
        self._render = {"reshape": t_reshape, "warp": total - t_reshape}
        return pixels

    def preview(
        self,
        weights: FaceWeights = None,
        kind: str = "rigid",
        side: int = PREVIEW_SIDE,
    ) -> np.ndarray:
        """A smaller copy of `render`'s result, for a slider being moved.

        The photo is reduced once (area averaging) so that its longer side is at most
        ``side`` pixels; the faces' boxes and landmarks are scaled with it, their target
        metrics are kept (a metric does not change when its face is scaled), and the reduced
        photo is rendered with the same grid spacing in its own pixels (so fewer nodes) and
        resampled by the quick cubic kernel. A photo no larger than ``side`` is rendered at its
        own size by the same cubic kernel: where the faces move, its pixels are on average
        under one level (of 255) from `render`'s sharp resampling, more on sharp edges; where
        nothing moves they are the input's. `faces` and `timings` are not changed.

        Parameters
        ----------
        weights, kind
            As `render`.
        side : int
            Longer side of the preview, pixels (>= 64); photos smaller than that are rendered
            at their own size (cubic, as the others).

        Returns
        -------
        (h, w, 3) uint8, RGB, with ``max(h, w) <= side``.
        """
        if isinstance(side, bool) or not isinstance(side, (int, np.integer)) or side < 64:
            raise InvalidInputError(f"preview side must be an integer >= 64 pixels, got {side!r}")
        h, w = self.photo.pixels.shape[:2]
        scale = min(1.0, side / max(h, w))
        if scale == 1.0:
            small = self.photo.pixels
        else:
            if self._small is None or self._small[0] != side:
                import cv2

                size = (max(1, round(w * scale)), max(1, round(h * scale)))
                reduced = cv2.resize(self.photo.pixels, size, interpolation=cv2.INTER_AREA)
                self._small = (side, reduced)
            small = self._small[1]
        sx, sy = small.shape[1] / w, small.shape[0] / h
        factor = np.array([sx, sy])
        result = render_faces(
            small,
            [f.box * np.tile(factor, 2) for f in self._faces],
            [f.landmarks * factor for f in self._faces],
            [f.beautified.metric_star for f in self._faces],
            weights,
            kind=kind,
            grid=self.grid,
            resampling="cubic",  # a fifth of Lanczos' cost; a preview is not looked at 1:1
        )
        return result.pixels


def beautify_photo(
    photo: Photo,
    prior: FacePrior,
    weights: FaceWeights = None,
    source: Photo | np.ndarray | None = None,
    *,
    detector: FaceDetector | None = None,
    kind: str = "rigid",
) -> tuple[np.ndarray, FaceSession]:
    """Beautify (or reshape after another face) every face of a photo in one call.

    Parameters
    ----------
    photo : Photo
    prior : FacePrior
    weights : mapping of str to float, or a sequence of them, optional
        Per-part weights (`shapemetric.face.parts.part_weights`), for every face, or one
        mapping per face in the order the session finds them (largest first; see
        `FaceSession.render`).
    source : Photo or (68, 2) array_like, optional
        Shape transfer (Fig. 5.7): a photo whose largest face gives the shape, or that face's
        landmarks (pixels). Mean-shift beautification when omitted.
    detector : FaceDetector, optional
    kind : {"similarity", "rigid"}

    Returns
    -------
    pixels : (H, W, 3) uint8
    session : FaceSession
        For timings, landmarks, and cheap re-rendering with other weights.

    Raises
    ------
    InvalidInputError
        No face in the photo or in the source photo, or bad weights.
    """
    source_landmarks = None
    if isinstance(source, Photo):
        found = detect_faces(source.pixels, detector)
        if not found:
            raise InvalidInputError("no face found in the source photo")
        source_landmarks = found[0].landmarks
    elif source is not None:
        source_landmarks = np.asarray(source, dtype=np.float64)
    session = FaceSession(photo, prior, detector, source_landmarks=source_landmarks)
    return session.render(weights, kind=kind), session
