"""Rendering one image's faces (thesis §5.2, steps (d) and (e)) so that the result looks right.

Steps, for every face of the image:

1. reshape the landmarks (eq. 5.9, `shapemetric.face.reshape.reshape_landmarks`);
2. move the mouth and each eye as one piece (`shapemetric.face.moves.group_moves`), so a closed
   mouth stays closed, an open one open, and lips never cross or tear;
3. warp once with moving least squares, with control points along every curve of the face
   (`shapemetric.face.moves.dense_points`) so contours move smoothly, fixed points on each
   face's extent (its box grown to hold its landmarks, `face_extents`) enlarged
   `SUPPORT_SCALE` times, and the motion confined to the ellipses inscribed in those boxes;
4. check the warp: where the output would squeeze the input to less than `MIN_AREA_RATIO` of
   its area, or fold it over (the Jacobian determinant of the map from input to output below
   that), the moves of the face concerned are scaled back and the warp is redone.
   A face whose moves fall below `MIN_FRACTION` of the intended ones, or whose box is smaller
   than `MIN_FACE_SIDE`, is left unchanged; `Rendered.fractions` says how much of each face's
   move was made (1 for all of it, 0 for none).

Each face may have its own part weights (`face_weights`). A face that does not move (every
weight 0, or left unchanged by step 4) keeps its landmarks as fixed control points but gives the
warp no support: its pixels stay bit for bit as they were, except where another face's enlarged
box reaches over it.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.face.moves import dense_points, group_moves
from shapemetric.face.parts import part_weights
from shapemetric.face.reshape import reshape_landmarks
from shapemetric.face.warp import KINDS, WarpMap, apply_map, warp_map

SUPPORT_SCALE = 1.5
"""A face's warp is confined to its detection box enlarged this many times about its centre
(the displacement fades to zero over the outer 20 %, `shapemetric.face.warp.support_falloff`)."""

ANCHORS_PER_SIDE = 4
"""Fixed control points per side of each enlarged box."""

MIN_AREA_RATIO = 0.5
"""Smallest area ratio (output over input, the Jacobian determinant of the forward map)
accepted anywhere in a face's enlarged box; below it the face's moves are scaled back."""

_CHECK_MARGIN = 1.1
"""The check asks for ``MIN_AREA_RATIO * _CHECK_MARGIN``: around the face it samples every
`_CHECK_STEP` pixels, and the margin covers what falls between the samples."""

_CHECK_STEP = 4
"""Pixel step of the Jacobian check around each face's extent (inside it, every pixel)."""

BACKOFF = 0.5
"""Factor a face's moves are scaled by after a check that found a fold (a squeeze is scaled
back to the fraction estimated to just pass, `_backed_off`)."""

MIN_FRACTION = 0.2
"""Below this fraction of its intended moves a face is left unchanged."""

MIN_FACE_SIDE = 40
"""Faces whose detection box is narrower than this (pixels) are left unchanged: too few
pixels to reshape safely."""


FaceWeights = Mapping[str, float] | Sequence[Mapping[str, float] | None] | None
"""Part weights for `render_faces`: one mapping for every face (None: every part 1), or a
sequence of them, one per face in the order of the faces given."""


def face_weights(weights: FaceWeights, n_faces: int) -> list[np.ndarray]:
    """Each face's per-landmark weights, (68,) float64 each, from `FaceWeights`.

    Parameters
    ----------
    weights : mapping, sequence of mappings (or None), or None
        A mapping of part or alias name to a weight in [0, 1] applies to every face (as
        `shapemetric.face.parts.part_weights`; None: every part 1). A sequence gives each face
        its own, in the faces' order; an entry None is every part 1.
    n_faces : int
        How many faces there are.

    Returns
    -------
    list of ``n_faces`` (68,) float64 arrays in [0, 1].

    Raises
    ------
    InvalidInputError
        A sequence whose length is not ``n_faces``, an entry that is not a mapping, an unknown
        part or a weight outside [0, 1] (naming the face, counted from 0).
    """
    if weights is None or isinstance(weights, Mapping):
        return [part_weights(weights)] * n_faces
    if isinstance(weights, (str, bytes)) or not isinstance(weights, Sequence):
        raise InvalidInputError(
            "weights must be a mapping of part names to weights, or a sequence of such "
            f"mappings (one per face), got {type(weights).__name__}"
        )
    if len(weights) != n_faces:
        found = f"{n_faces} faces" if n_faces != 1 else "1 face"
        raise InvalidInputError(f"{len(weights)} sets of weights for {found}: give one per face")
    out = []
    for i, entry in enumerate(weights):
        if entry is not None and not isinstance(entry, Mapping):
            raise InvalidInputError(
                f"face {i}: weights must be a mapping of part names to weights, "
                f"got {type(entry).__name__}"
            )
        try:
            out.append(part_weights(entry))
        except InvalidInputError as exc:
            raise InvalidInputError(f"face {i}: {exc}") from None
    return out


def weights_by_face(
    faces: Mapping[int, Mapping[str, float] | None],
    n_faces: int,
    default: Mapping[str, float] | None = None,
) -> list[Mapping[str, float] | None]:
    """Per-face weights (a `FaceWeights` sequence) from weights keyed by face index.

    Parameters
    ----------
    faces : mapping of int to mapping (or None)
        Face index (0-based, in the order of the faces) to that face's part weights.
    n_faces : int
        How many faces there are.
    default : mapping, optional
        The weights of every face not in ``faces`` (None: every part 1).

    Returns
    -------
    list of ``n_faces`` mappings (or None), one per face.

    Raises
    ------
    InvalidInputError
        An index that is not a whole number in 0 to ``n_faces - 1``.
    """
    out: list[Mapping[str, float] | None] = [default] * n_faces
    for index, weights in faces.items():
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise InvalidInputError(f"a face index must be a whole number, got {index!r}")
        if not 0 <= index < n_faces:
            found = {0: "no face", 1: "1 face (index 0)"}.get(
                n_faces, f"{n_faces} faces (indices 0-{n_faces - 1})"
            )
            raise InvalidInputError(f"no face {index}: the photo has {found}")
        out[int(index)] = weights
    return out


class Rendered(NamedTuple):
    """One image rendered by `render_faces`."""

    pixels: np.ndarray
    """(H, W, 3) uint8, the result."""
    landmarks: list[np.ndarray]
    """Each face's landmarks in the result, (68, 2) float64 pixels."""
    fractions: list[float]
    """How much of each face's intended move was made: 1 all, 0 none (left unchanged)."""
    reshape_seconds: float
    """Time of steps 1 and 2 (the rest of the call is the warp and its check)."""


def face_extents(boxes: Sequence[np.ndarray], landmarks: Sequence[np.ndarray]) -> np.ndarray:
    """Each face's detection box grown to hold all its landmarks, (F, 4) pixels.

    dlib's boxes run from the brows to about the mouth and often leave the chin outside;
    the warp's support is built on this extent so that every landmark is well inside it.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    out = b.copy()
    for i, p in enumerate(landmarks):
        p = np.asarray(p, dtype=np.float64)
        out[i, :2] = np.minimum(b[i, :2], p.min(axis=0))
        out[i, 2:] = np.maximum(b[i, 2:], p.max(axis=0))
    return out


def support_boxes(boxes: Sequence[np.ndarray]) -> np.ndarray:
    """Each face's box enlarged `SUPPORT_SCALE` times about its centre, (F, 4) pixels."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    centre = (b[:, :2] + b[:, 2:]) / 2
    half = (b[:, 2:] - b[:, :2]) / 2 * SUPPORT_SCALE
    return np.hstack([centre - half, centre + half])


def anchor_points(boxes: Sequence[np.ndarray]) -> np.ndarray:
    """Fixed control points on the support boxes' edges, none inside another face's box."""
    t = np.linspace(0.0, 1.0, ANCHORS_PER_SIDE + 1)[:-1]
    points = []
    for x0, y0, x1, y1 in support_boxes(boxes):
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        for a, b in zip(corners[:-1], corners[1:], strict=True):
            points.append(a + t[:, None] * (b - a))
    anchors = np.vstack(points)
    keep = np.ones(len(anchors), dtype=bool)
    for x0, y0, x1, y1 in np.asarray(boxes, dtype=np.float64).reshape(-1, 4):
        inside = (anchors[:, 0] > x0) & (anchors[:, 0] < x1)
        keep &= ~(inside & (anchors[:, 1] > y0) & (anchors[:, 1] < y1))
    return anchors[keep]


def smallest_area_ratio(warp: WarpMap, box: np.ndarray, step: int = 1) -> float:
    """The smallest output-to-input area ratio of a warp inside a box (pixels of the image).

    The ratio is the Jacobian determinant of the forward map, the reciprocal of the backward
    map's (`WarpMap.jacobian_determinant`), sampled every ``step`` pixels; a fold, where the
    backward determinant is 0 or negative, counts as ratio 0.

    Returns
    -------
    float, dimensionless: 1 for a map that keeps areas, 0 for a fold.
    """
    h, w = warp.map_x.shape
    x0 = int(np.clip(np.floor(box[0]) - warp.x0 - 1, 0, w))
    x1 = int(np.clip(np.ceil(box[2]) - warp.x0 + 2, 0, w))
    y0 = int(np.clip(np.floor(box[1]) - warp.y0 - 1, 0, h))
    y1 = int(np.clip(np.ceil(box[3]) - warp.y0 + 2, 0, h))
    part = WarpMap(0, 0, warp.map_x[y0:y1, x0:x1], warp.map_y[y0:y1, x0:x1])
    if min(part.map_x.shape) < 2:
        return 1.0
    det = part.jacobian_determinant(step)
    if float(det.min()) <= 0.0:
        return 0.0
    return 1.0 / float(det.max())


def _control_points(landmarks, targets, anchors) -> tuple[np.ndarray, np.ndarray]:
    src = [np.vstack([p, dense_points(p)]) for p in landmarks]
    dst = [np.vstack([q, dense_points(q)]) for q in targets]
    return np.vstack([*src, anchors]), np.vstack([*dst, anchors])


def face_warp(
    shape: tuple[int, int],
    boxes: Sequence[np.ndarray],
    landmarks: Sequence[np.ndarray],
    targets: Sequence[np.ndarray],
    kind: str = "rigid",
    grid: int = 16,
    moving: Sequence[int] | None = None,
) -> WarpMap:
    """The backward map that moves each face's landmarks to its targets (step 3).

    Parameters
    ----------
    shape : (H, W)
        Image size, pixels.
    boxes : sequence of (4,) float
        Detection boxes, pixels.
    landmarks, targets : sequence of (68, 2) float
        Each face's landmarks and where they go, pixels. The support is built on
        `face_extents` of the boxes and the landmarks.
    kind, grid
        As `render_faces`.
    moving : sequence of int, optional
        The faces (indices) whose enlarged boxes are the warp's support; every face when
        omitted. The others still give their control points (fixed where they do not move),
        and the window (so its grid) is that of every face's enlarged box either way.

    Returns
    -------
    WarpMap, over the window of the faces' enlarged boxes.
    """
    extents = face_extents(boxes, landmarks)
    src, dst = _control_points(landmarks, targets, anchor_points(extents))
    window = support_boxes(extents)
    support = window if moving is None else window[list(moving)]
    return warp_map(shape, src, dst, kind, grid, support, window)


def render_faces(
    pixels: np.ndarray,
    boxes: Sequence[np.ndarray],
    landmarks: Sequence[np.ndarray],
    metric_stars: Sequence[np.ndarray],
    weights: FaceWeights = None,
    *,
    kind: str = "rigid",
    grid: int = 16,
    resampling: str = "lanczos",
) -> Rendered:
    """Reshape every face of one image and warp it once, safely (see the module docstring).

    Parameters
    ----------
    pixels : (H, W, 3) uint8
        The image; not modified.
    boxes : sequence of (4,) float
        Each face's detection box (x0, y0, x1, y1), pixels.
    landmarks : sequence of (68, 2) float
        Each face's landmarks, pixels.
    metric_stars : sequence of (68, 68) float
        Each face's target metric M* (`shapemetric.face.session.target_metric`).
    weights : mapping of part or alias name to a weight in [0, 1], or a sequence of them
        As `shapemetric.face.parts.part_weights`: all parts 1 when omitted; 0 keeps a part. One
        mapping applies to every face; a sequence (`face_weights`) gives each face its own.
    kind : {"similarity", "rigid"}
        MLS variant of the warp.
    grid : int
        Node spacing of the warp's grid, pixels.
    resampling : {"lanczos", "cubic"}
        As `warp.remap`: sharp for results, quick for previews.

    Returns
    -------
    Rendered
        The image (the input's pixels when every weight is 0; a face whose weights are all 0
        keeps its pixels, see the module docstring), each face's new landmarks and the
        fraction of its move that was made.

    Raises
    ------
    InvalidInputError
        An unknown part, a weight outside [0, 1], per-face weights not one per face, an
        unknown kind, or a target metric too far from a face's for the weights (see
        `reshape_landmarks`).
    """
    if kind not in KINDS:
        raise InvalidInputError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    per_face = face_weights(weights, len(landmarks))
    t0 = time.perf_counter()
    before = [np.asarray(p, dtype=np.float64) for p in landmarks]
    intended = [
        group_moves(p, reshape_landmarks(p, m, w))
        for p, m, w in zip(before, metric_stars, per_face, strict=True)
    ]
    reshape_seconds = time.perf_counter() - t0
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if len(before) == 0:
        return Rendered(np.array(pixels, copy=True), [], [], reshape_seconds)
    extents = face_extents(boxes, before)
    support = support_boxes(extents)
    fractions = [1.0 if b[2] - b[0] >= MIN_FACE_SIDE else 0.0 for b in boxes]
    wanted = MIN_AREA_RATIO * _CHECK_MARGIN
    while True:
        targets = [p + f * (q - p) for p, q, f in zip(before, intended, fractions, strict=True)]
        moving = [i for i, (p, q) in enumerate(zip(before, targets, strict=True)) if np.any(p != q)]
        if not moving:
            return Rendered(np.array(pixels, copy=True), targets, fractions, reshape_seconds)
        warp = face_warp(pixels.shape[:2], boxes, before, targets, kind, grid, moving)
        ratios = [
            min(
                smallest_area_ratio(warp, extent, 1),  # every pixel of the face
                smallest_area_ratio(warp, box, _CHECK_STEP),  # and around it
            )
            for extent, box in zip(extents, support, strict=True)
        ]
        failed = {i for i, r in enumerate(ratios) if r < wanted}
        if not failed:
            return Rendered(
                apply_map(pixels, warp, resampling), targets, fractions, reshape_seconds
            )
        if any(i not in moving for i in failed):  # moved by a neighbour: all of them back off
            failed = set(range(len(fractions)))
        for i in failed:
            fractions[i] = _backed_off(fractions[i], ratios[i], wanted)


def _backed_off(fraction: float, ratio: float, wanted: float) -> float:
    """A smaller fraction of the move, for a face whose smallest area ratio is ``ratio``.

    To first order the backward map's determinant grows linearly with the fraction of the
    move, from 1 at none, so the fraction that reaches ``wanted`` is read off that line (5 %
    under it, and at least 3 % below the current one so the loop ends); a fold (ratio 0)
    scales the fraction by `BACKOFF`. Below `MIN_FRACTION`, 0.
    """
    if ratio <= 0.0:
        f = BACKOFF * fraction
    else:
        f = 0.95 * fraction * (1.0 / wanted - 1.0) / max(1.0 / ratio - 1.0, 1e-12)
        f = min(f, 0.97 * fraction)
    return f if f >= MIN_FRACTION else 0.0
