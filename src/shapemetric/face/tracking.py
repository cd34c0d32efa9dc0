"""Faces tracked from frame to frame, their landmarks smoothed (One Euro filter).

Detection is the costly step of a frame (dlib's HOG: 40-120 ms at 640 x 480) and the landmark
predictor the cheap one (about 1.5 ms), so `FaceTracker` detects only now and then and, in
between, runs the predictor inside a box derived from the face's previous landmarks:

- **box from landmarks.** When a face is detected, the detector's box is written in the
  frame of its landmarks (centre offset and side in units of the landmarks' spread, their
  root-mean-square distance from their mean); later boxes are made from the landmarks the
  same way, so the predictor sees boxes like the ones it was trained on. The next frame's
  box is made from the last landmarks moved by the track's motion (a running estimate,
  `MOTION_GAIN`, less a dead band, `MOTION_DEADBAND`): a face moving fast is not given a box
  a frame behind it (which drags the predicted landmarks back, and loses the face), and a
  still one's box does not follow its landmarks' noise.
- **lost.** The predictor answers with 68 points whether or not a face is there, so a track
  is checked with a detection inside a region around it (`detect_in`, a small copy only,
  about 5 ms) every `verify_every` frames, and at once when its landmarks jump (their spread
  changes by more than a third, or their mean moves by more than half the spread from where
  they were predicted): a face there re-anchors its box; no face there ends the track, except
  that `max_misses` routine checks in a row may miss a face whose box content still matches
  (the quick check misses some faces that are there). A cut is caught at the frame it
  happens, cheaply: the content of the box made from this frame's landmarks (or else of the
  predicted box), as a 24 x 24 grey patch, is compared with the last frame's (normalised
  cross-correlation); below `MIN_CORRELATION` the track ends and the frame is searched, so a
  new scene gets new tracks. (`shapemetric.face.video` gives a new track of a face seen
  before its old target.)
- **tilted faces.** A face whose eye line turns more than `TRACK_ROLL` from upright is asked
  of the detector upright: the predictor and the checks run on a copy turned upright about
  the box (``roll=`` of `TrackingDetector`), and the box is written in the face's own frame,
  so that it turns with the face. The turn is kept until the face is `TRACK_ROLL` away from
  it again, so that the boxes do not switch frames back and forth.
- **new faces.** The whole frame is searched every `redetect_every` frames (every
  `search_every` frames while no face is tracked); a face not overlapping a track starts one.
- **smoothing.** Each track's landmarks pass through a `OneEuroFilter` (Casiez et al., CHI
  2012) in units of the face's size, so a still face stays still and a moving one follows
  with little lag.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.face.landmarks import UPRIGHT_ROLL, DetectedFace, DlibDetector, eye_roll
from shapemetric.face.parts import N_LANDMARKS

MIN_CUTOFF = 1.0
"""One Euro filter: cutoff frequency of a still signal, Hz."""

BETA = 20.0
"""One Euro filter: cutoff increase per unit of speed, Hz per (face size per second)."""

D_CUTOFF = 1.0
"""One Euro filter: cutoff frequency of the speed estimate, Hz."""

MIN_CORRELATION = 0.7
"""Smallest normalised cross-correlation between a track's box content in one frame and the
next (24 x 24 grey patches) taken for the same face; below it, a cut."""

_PATCH = 24
"""Side (pixels) of the patch a box's content is compared by."""

TRACK_ROLL = UPRIGHT_ROLL
"""Degrees a tracked face may turn from the copy the detector sees before that copy is turned
anew (`_turn`): on 24 Helen photos turned by 16-30 degrees, 15 tracks their landmarks closer
than 25 (`docs/decisions/face-detection.md`)."""

MOTION_GAIN = 0.5
"""How much of the last frame-to-frame motion of a track's landmarks (their mean) its running
motion estimate takes; the next frame's box is the last landmarks' moved by that estimate,
less `MOTION_DEADBAND`."""

MOTION_DEADBAND = 0.03
"""Motion (in units of the landmarks' spread a frame; about a pixel for a face 100 pixels
across) taken off the motion estimate before a box is moved by it, so that a still face's
box stays where its landmarks are instead of following their noise."""


def _alpha(cutoff: np.ndarray | float, dt: float) -> np.ndarray:
    """Smoothing factor of an exponential filter with a cutoff (Hz) at a time step (s)."""
    tau = 1.0 / (2.0 * np.pi * np.asarray(cutoff, dtype=np.float64))
    return 1.0 / (1.0 + tau / dt)


class OneEuroFilter:
    """The One Euro filter (Casiez, Roussel and Vogel, CHI 2012) of an array-valued signal.

    An exponential low-pass filter whose cutoff rises with the signal's speed:
    ``cutoff = min_cutoff + beta * speed``, the speed from the derivative, itself low-passed at
    ``d_cutoff``. Slow signals are smoothed hard (no jitter), fast ones followed closely (little
    lag).

    For an array of shape (..., d) with d >= 2 the speed is each row's Euclidean norm (for
    landmarks (N, 2): each point's speed, so one point's cutoff is shared by its x and y);
    for a 1-d array each element's absolute value.

    Parameters
    ----------
    min_cutoff : float
        Cutoff of a still signal, Hz (> 0).
    beta : float
        Cutoff increase per unit of speed, Hz per (signal unit per second) (>= 0).
    d_cutoff : float
        Cutoff of the derivative, Hz (> 0).
    """

    def __init__(
        self, min_cutoff: float = MIN_CUTOFF, beta: float = BETA, d_cutoff: float = D_CUTOFF
    ) -> None:
        if not min_cutoff > 0 or not d_cutoff > 0:
            raise InvalidInputError(
                f"min_cutoff and d_cutoff must be > 0 Hz, got {min_cutoff}, {d_cutoff}"
            )
        if not beta >= 0:
            raise InvalidInputError(f"beta must be >= 0, got {beta}")
        self.min_cutoff, self.beta, self.d_cutoff = float(min_cutoff), float(beta), float(d_cutoff)
        self._x: np.ndarray | None = None
        self._dx: np.ndarray | None = None
        self._t: float | None = None

    def reset(self) -> None:
        """Forget the past: the next value is passed through unchanged."""
        self._x = self._dx = self._t = None

    def __call__(self, x: np.ndarray, t: float) -> np.ndarray:
        """Filter one sample.

        Parameters
        ----------
        x : array_like, any shape (the same at every call)
        t : float
            Its time, seconds; later than the previous sample's (a sample at the same time or
            earlier is taken as one frame of 1/30 s later).

        Returns
        -------
        float64 array of the shape of x: the filtered value (x itself at the first call).
        """
        x = np.array(x, dtype=np.float64)
        if self._x is None:
            self._x, self._dx, self._t = x, np.zeros_like(x), float(t)
            return x.copy()
        if x.shape != self._x.shape:
            raise InvalidInputError(f"x should have shape {self._x.shape}, shape is {x.shape}")
        dt = float(t) - self._t
        if not dt > 0:
            dt = 1.0 / 30.0
        self._t = self._t + dt
        dx = (x - self._x) / dt
        self._dx = self._dx + _alpha(self.d_cutoff, dt) * (dx - self._dx)
        if x.ndim >= 2 and x.shape[-1] >= 2:
            speed = np.linalg.norm(self._dx, axis=-1, keepdims=True)
        else:
            speed = np.abs(self._dx)
        a = _alpha(self.min_cutoff + self.beta * speed, dt)
        self._x = self._x + a * (x - self._x)
        return self._x.copy()


@runtime_checkable
class TrackingDetector(Protocol):
    """What `FaceTracker` needs of a detector (`shapemetric.face.landmarks.DlibDetector`)."""

    def detect(self, pixels: np.ndarray) -> list[DetectedFace]:
        """All faces of an image."""
        ...

    def detect_in(self, pixels: np.ndarray, region: np.ndarray, **roll) -> list[DetectedFace]:
        """The faces inside a region (x0, y0, x1, y1) of an image, cheaply; ``roll=degrees``,
        given only for a tilted face, turns the region upright first (as `DlibDetector`)."""
        ...

    def landmarks_in(self, pixels: np.ndarray, box: np.ndarray, **roll) -> np.ndarray:
        """The (68, 2) landmarks of the face inside a box, without detection; ``roll`` as for
        `detect_in`."""
        ...


@dataclass(frozen=True, eq=False)
class TrackedFace:
    """One tracked face in one frame.

    Attributes
    ----------
    track_id : int
        The same for a face from frame to frame, new for each face found (from 0).
    box : (4,) float64
        (x0, y0, x1, y1), pixels: the detector-like box of the smoothed landmarks.
    landmarks : (68, 2) float64
        The smoothed landmarks, pixels.
    raw : (68, 2) float64
        The predictor's landmarks of this frame, pixels.
    """

    track_id: int
    box: np.ndarray
    landmarks: np.ndarray
    raw: np.ndarray


def _spread(points: np.ndarray) -> tuple[np.ndarray, float]:
    """(mean (2,), root-mean-square distance from it) of (N, 2) points, pixels."""
    centre = points.mean(axis=0)
    return centre, float(np.sqrt(np.mean(np.sum((points - centre) ** 2, axis=1))))


def _turn(landmarks: np.ndarray, turn: float = 0.0) -> float:
    """The degrees the detector turns a face by, from its landmarks and the last turn: the
    last turn while the face is within `TRACK_ROLL` of it (upright enough for the
    predictor; 0 to begin with, so that an upright face is tracked in the image's frame),
    else the face's tilt (`eye_roll`)."""
    roll = eye_roll(landmarks)
    return roll if abs(roll - turn) > TRACK_ROLL else turn


def _roll(turn: float) -> dict:
    """The detector's keyword for a tilted face; none for an upright one (so that a detector
    without it tracks upright faces as before)."""
    return {"roll": turn} if turn else {}


def _rotate(vector: np.ndarray, degrees: float) -> np.ndarray:
    """(2,) ``vector`` turned as `cv2.getRotationMatrix2D` turns the image by ``degrees`` (x
    right, y down): by a face's tilt, from the image's frame into the face's upright one;
    by minus it, back."""
    if not degrees:
        return np.asarray(vector, dtype=np.float64)
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    x, y = vector
    return np.array([c * x + s * y, -s * x + c * y])


def _patch(pixels: np.ndarray, box: np.ndarray) -> np.ndarray | None:
    """The box's content as a zero-mean, unit-norm (24 * 24,) grey vector; None when the box
    holds fewer than 8 x 8 pixels of the image or no contrast."""
    import cv2

    h, w = pixels.shape[:2]
    x0, y0 = max(0, int(box[0])), max(0, int(box[1]))
    x1, y1 = min(w, int(np.ceil(box[2]))), min(h, int(np.ceil(box[3])))
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    grey = pixels[y0:y1, x0:x1].mean(axis=2, dtype=np.float32)
    small = cv2.resize(grey, (_PATCH, _PATCH), interpolation=cv2.INTER_AREA).ravel()
    small = small - small.mean()
    norm = float(np.linalg.norm(small))
    return small / norm if norm > 1e-3 * _PATCH else None


def _same_content(
    last: np.ndarray | None, pixels: np.ndarray, boxes
) -> tuple[bool, np.ndarray | None]:
    """(whether a box's content matches the last frame's patch, the patch to keep).

    A match is a normalised cross-correlation >= `MIN_CORRELATION` with the last patch for
    one of ``boxes`` (the best one's patch is kept); without a last patch, anything matches
    (the first box's patch is kept, None when it has none). The boxes are the track's box made
    from this frame's landmarks, which follows a face however fast it moves, and the predicted
    box, which still holds a face where the predictor went astray."""
    if last is None:
        return True, _patch(pixels, boxes[0])
    best, score = None, -np.inf
    for box in boxes:
        patch = _patch(pixels, box)
        if patch is not None and float(last @ patch) > score:
            best, score = patch, float(last @ patch)
    return score >= MIN_CORRELATION, best


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boxes (x0, y0, x1, y1); 0 for disjoint boxes."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


class _Track:
    """A face being tracked: its calibration, last landmarks and filter."""

    def __init__(self, track_id: int, face: DetectedFace, frame: int, smoother: OneEuroFilter):
        self.track_id = track_id
        self.filter = smoother
        _, self.unit = _spread(face.landmarks)  # the filter's unit of length, pixels
        self.unit = max(self.unit, 1.0)
        self.step = np.zeros(2)  # the landmarks' motion, pixels a frame (smoothed)
        self.raw = np.array(face.landmarks, dtype=np.float64)
        self.seen = frame  # the frame of `raw`
        self.turn = 0.0  # upright, until the face tilts (`_turn`)
        self.misses = 0  # routine checks failed in a row
        self.anchor(face, frame)
        self.shown = self.calibration  # the output box's: fixed, so that it moves smoothly

    def anchor(self, face: DetectedFace, frame: int) -> None:
        """Take a detection's box and landmarks: the box in the frame of the landmarks."""
        centre, spread = _spread(face.landmarks)
        spread = max(spread, 1.0)
        box = np.asarray(face.box, dtype=np.float64)
        self.turn = _turn(face.landmarks, self.turn)  # the degrees the detector turns it by
        # the offset in the face's own frame (turned upright), so that it turns with the face
        offset = _rotate(((box[:2] + box[2:]) / 2 - centre) / spread, self.turn)
        self.calibration = (offset, float(np.mean(box[2:] - box[:2])) / spread)
        self.move_to(face.landmarks, frame)
        self.verified = frame
        self.patch: np.ndarray | None = None

    def move_to(self, landmarks: np.ndarray, frame: int) -> None:
        """Take a frame's landmarks, and their motion since the last frame's (none when they
        replace landmarks of the same frame)."""
        landmarks = np.array(landmarks, dtype=np.float64)
        if frame > self.seen:
            moved = (landmarks.mean(axis=0) - self.raw.mean(axis=0)) / (frame - self.seen)
            self.step = self.step + MOTION_GAIN * (moved - self.step)
        self.raw, self.seen = landmarks, frame
        self.turn = _turn(landmarks, self.turn)  # kept until the face turns far: the boxes
        # do not follow the eye line's noise, nor switch frames back and forth

    def predicted(self) -> np.ndarray:
        """Where the landmarks should be in the next frame: the last ones moved by `step`,
        shortened by `MOTION_DEADBAND` (no move for a slower face)."""
        speed = float(np.linalg.norm(self.step))
        slack = MOTION_DEADBAND * max(_spread(self.raw)[1], 1.0)
        if speed <= slack:
            return self.raw
        return self.raw + self.step * (1.0 - slack / speed)

    def box_of(self, landmarks: np.ndarray, calibration=None) -> np.ndarray:
        """The detector-like box of landmarks, (4,) pixels (by the last anchor's calibration,
        or by the one given); of a tilted face (`turn`), the box of the face turned upright
        about the box's centre."""
        offset, side = calibration or self.calibration
        centre, spread = _spread(landmarks)
        spread = max(spread, 1.0)
        middle = centre + _rotate(offset, -self.turn) * spread
        half = side * spread / 2
        return np.array([middle[0] - half, middle[1] - half, middle[0] + half, middle[1] + half])

    def jumped(self, landmarks: np.ndarray) -> bool:
        """Whether new landmarks moved too far from the predicted ones to be the same face."""
        c0, s0 = _spread(self.predicted())
        c1, s1 = _spread(landmarks)
        return not (0.75 < s1 / max(s0, 1e-9) < 1.33) or np.linalg.norm(c1 - c0) > 0.5 * s0


class FaceTracker:
    """Faces followed through the frames of a video (see the module docstring).

    Parameters
    ----------
    detector : TrackingDetector, optional
        A `DlibDetector()` when omitted.
    redetect_every : int
        Frames between searches of the whole frame for new faces while faces are tracked.
    search_every : int
        Frames between searches while no face is tracked.
    verify_every : int
        Frames between checks that a tracked face is still there.
    min_cutoff, beta, d_cutoff : float
        The `OneEuroFilter`'s settings, with lengths in units of the face's size (the
        root-mean-square distance of its landmarks from their mean at the first frame).
    region_scale : float
        A track is checked for in its box enlarged this many times about its centre.
    max_misses : int
        Routine checks (every `verify_every` frames) in a row that may fail to find a track's
        face before it ends, when the box's content matched the last frame's and the
        landmarks did not jump (the quick check misses some faces that are there: dark
        glasses, a turned head). A check forced by a jump ends the track when it fails.
    """

    def __init__(
        self,
        detector: TrackingDetector | None = None,
        *,
        redetect_every: int = 50,
        search_every: int = 5,
        verify_every: int = 10,
        min_cutoff: float = MIN_CUTOFF,
        beta: float = BETA,
        d_cutoff: float = D_CUTOFF,
        region_scale: float = 2.0,
        max_misses: int = 1,
    ) -> None:
        for name, value in (
            ("redetect_every", redetect_every),
            ("search_every", search_every),
            ("verify_every", verify_every),
        ):
            if int(value) != value or value < 1:
                raise InvalidInputError(f"{name} must be a whole number >= 1, got {value}")
        if int(max_misses) != max_misses or max_misses < 0:
            raise InvalidInputError(f"max_misses must be a whole number >= 0, got {max_misses}")
        self.max_misses = int(max_misses)
        if not region_scale >= 1:
            raise InvalidInputError(f"region_scale must be >= 1, got {region_scale}")
        OneEuroFilter(min_cutoff, beta, d_cutoff)  # checks the settings now
        self.detector = detector if detector is not None else DlibDetector()
        self.redetect_every, self.search_every = int(redetect_every), int(search_every)
        self.verify_every = int(verify_every)
        self._filter = (float(min_cutoff), float(beta), float(d_cutoff))
        self.region_scale = float(region_scale)
        self._tracks: list[_Track] = []
        self._frame = -1
        self._searched = -(10**9)
        self._next_id = 0
        self.counts = {"detections": 0, "checks": 0, "lost": 0, "tracks": 0}
        """Calls of ``detect`` (whole frames) and ``detect_in`` (checks), tracks lost and
        tracks started so far."""

    def _region(self, box: np.ndarray) -> np.ndarray:
        centre, half = (box[:2] + box[2:]) / 2, (box[2:] - box[:2]) / 2 * self.region_scale
        return np.concatenate([centre - half, centre + half])

    def _check(self, pixels: np.ndarray, track: _Track, box: np.ndarray) -> bool:
        """Look for the track's face near its box; re-anchor it there. False when absent."""
        self.counts["checks"] += 1
        found = self.detector.detect_in(pixels, self._region(box), **_roll(track.turn))
        best = max(found, key=lambda f: iou(f.box, box), default=None)
        if best is None or iou(best.box, box) < 0.3:
            return False
        track.anchor(best, self._frame)
        return True

    def update(self, pixels: np.ndarray, t: float) -> list[TrackedFace]:
        """Track the faces into the next frame.

        Parameters
        ----------
        pixels : (H, W, 3) uint8, RGB
            The frame (not modified).
        t : float
            Its time, seconds (for the smoothing).

        Returns
        -------
        list of TrackedFace, oldest track first.
        """
        self._frame += 1
        kept = []
        for track in self._tracks:
            box = track.box_of(track.predicted())
            raw = self.detector.landmarks_in(pixels, box, **_roll(track.turn))
            same, patch = _same_content(track.patch, pixels, [track.box_of(raw), box])
            if not same:
                self.counts["lost"] += 1  # a cut: search this frame, start afresh
                self._searched = -(10**9)
                continue
            track.patch = patch
            due = self._frame - track.verified >= self.verify_every
            jumped = track.jumped(raw)
            if due or jumped:
                if self._check(pixels, track, box):
                    track.misses = 0
                elif jumped or track.misses >= self.max_misses:
                    self.counts["lost"] += 1
                    continue
                else:  # a face whose content held still: the next check decides
                    track.misses += 1
                    track.verified = self._frame
                    track.move_to(raw, self._frame)
            else:
                track.move_to(raw, self._frame)
            kept.append(track)
        self._tracks = kept
        wait = self.redetect_every if self._tracks else self.search_every
        if self._frame - self._searched >= wait:
            self._searched = self._frame
            self.counts["detections"] += 1
            boxes = [t_.box_of(t_.raw) for t_ in self._tracks]
            for face in self.detector.detect(pixels):
                if face.landmarks.shape != (N_LANDMARKS, 2):
                    continue
                if any(iou(face.box, b) >= 0.3 for b in boxes):
                    continue
                track = _Track(self._next_id, face, self._frame, self._smoother())
                # a face must also be found on the small copy the checks use, or it would be
                # lost at its first check: weak detections (often not faces) start no track
                if not self._check(pixels, track, track.box_of(track.raw)):
                    continue
                self._tracks.append(track)
                boxes.append(np.asarray(face.box, dtype=np.float64))
                self._next_id += 1
                self.counts["tracks"] += 1
        self._drop_duplicates()
        result = []
        for track in self._tracks:
            smooth = track.filter(track.raw / track.unit, t) * track.unit
            box = track.box_of(smooth, track.shown)
            result.append(TrackedFace(track.track_id, box, smooth, track.raw.copy()))
        return result

    def _smoother(self) -> OneEuroFilter:
        return OneEuroFilter(*self._filter)

    def _drop_duplicates(self) -> None:
        """Two tracks that have drifted onto one face: keep the older."""
        kept: list[_Track] = []
        for track in self._tracks:
            box = track.box_of(track.raw)
            if all(iou(box, k.box_of(k.raw)) < 0.5 for k in kept):
                kept.append(track)
        self._tracks = kept
