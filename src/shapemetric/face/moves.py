"""Making a face's landmark moves safe to warp: rigid groups and dense contours.

The reshaping of thesis §5.2.4 moves each of the 68 landmarks on its own. Two things about
real photos make that unsafe to warp, and this module corrects them before the warp:

Groups. A closed mouth has its inner upper and lower lips on the same pixels, and an eye's
lids nearly so; moved apart or across each other, the warp tears the lips or opens the mouth
(or shuts an open one). `group_moves` gives each of the `GROUPS` (the mouth, each eye) the one
affine map that best carries its points to their targets, its two stretches held within
`MAX_STRETCH` of each other: the part may move, turn, grow or shrink, and widen a little, but
its own shape (open or closed, the lips' order) is kept exactly.

Contours. Moving least squares follows each control point closely and interpolates between
them, so a contour given by a few points (17 along the jaw) comes out wavy between them.
`dense_points` adds `PER_SEGMENT` points along every curve of the 68-point layout (uniform
Catmull-Rom through its landmarks); applied to the landmarks before and after, it gives control
points whose moves are a smooth curve's, and the warp moves the contour smoothly.
"""

from __future__ import annotations

import numpy as np

from shapemetric.face.parts import N_LANDMARKS, PARTS

GROUPS: dict[str, range] = {
    "mouth": range(48, 68),
    "right_eye": PARTS["right_eye"],
    "left_eye": PARTS["left_eye"],
}
"""Landmarks that move together under one affine map each (`group_moves`)."""

MAX_STRETCH = 1.1
"""Largest ratio between a group's two principal stretches (1: a similarity)."""

CURVES: dict[str, tuple[range, bool]] = {
    "jawline": (PARTS["jawline"], False),
    "right_brow": (PARTS["right_brow"], False),
    "left_brow": (PARTS["left_brow"], False),
    "nose_bridge": (PARTS["nose_bridge"], False),
    "nostrils": (PARTS["nostrils"], False),
    "right_eye": (PARTS["right_eye"], True),
    "left_eye": (PARTS["left_eye"], True),
    "outer_lip": (PARTS["outer_lip"], True),
    "inner_lip": (PARTS["inner_lip"], True),
}
"""The curves of the 68-point layout: (landmarks in order, closed)."""

PER_SEGMENT = 2
"""Points `dense_points` adds between two neighbouring landmarks of a curve."""


def _fit_affine(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares (A, t) with ``A source_i + t ~ target_i``; (2, 2) and (2,)."""
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    s, t = source - cs, target - ct
    gram = s.T @ s
    if np.linalg.cond(gram) > 1e8:  # collinear points: no affine map is determined
        return np.eye(2), ct - cs
    a = np.linalg.solve(gram, s.T @ t).T
    return a, ct - a @ cs


def _limit_stretch(a: np.ndarray, max_ratio: float) -> np.ndarray:
    """The affine part ``a`` with its singular values pulled within ``max_ratio`` of each
    other about their geometric mean; a reflection becomes the nearest rotation and scale."""
    u, sigma, vt = np.linalg.svd(a)
    if np.linalg.det(u @ vt) < 0:  # a mirror image of the part: keep rotation and scale only
        d = np.diag([1.0, -1.0])
        u = u @ d
        sigma = np.full(2, np.sqrt(abs(np.prod(sigma))))
    mean = np.sqrt(np.prod(sigma))
    sigma = np.clip(sigma, mean / np.sqrt(max_ratio), mean * np.sqrt(max_ratio))
    return u @ np.diag(sigma) @ vt


def group_moves(
    before: np.ndarray, after: np.ndarray, max_stretch: float = MAX_STRETCH
) -> np.ndarray:
    """Targets with each of `GROUPS` moved by one affine map of limited stretch.

    Parameters
    ----------
    before, after : (68, 2) float
        Landmarks and their targets, pixels.
    max_stretch : float
        Largest ratio of the two principal stretches of a group's map (>= 1).

    Returns
    -------
    (68, 2) float64: ``after`` with every group's points replaced by the image of their
    ``before`` under the group's map; the other landmarks unchanged.
    """
    out = np.array(after, dtype=np.float64)
    before = np.asarray(before, dtype=np.float64)
    for indices in GROUPS.values():
        idx = np.arange(indices.start, indices.stop)
        a, t = _fit_affine(before[idx], out[idx])
        centre = before[idx].mean(axis=0)
        moved_centre = a @ centre + t  # kept; only the linear part is limited
        out[idx] = (before[idx] - centre) @ _limit_stretch(a, max_stretch).T + moved_centre
    return out


def _catmull_rom_weights(per_segment: int) -> np.ndarray:
    """(per_segment, 4) weights of points p_{i-1}, p_i, p_{i+1}, p_{i+2} at the inserted
    parameters ``j / (per_segment + 1)`` of the segment p_i p_{i+1}."""
    t = np.arange(1, per_segment + 1) / (per_segment + 1)
    t2, t3 = t * t, t * t * t
    return 0.5 * np.column_stack(
        [-t3 + 2 * t2 - t, 3 * t3 - 5 * t2 + 2, -3 * t3 + 4 * t2 + t, t3 - t2]
    )


def dense_points(landmarks: np.ndarray, per_segment: int = PER_SEGMENT) -> np.ndarray:
    """Points along every curve of the layout, between its landmarks (uniform Catmull-Rom).

    The points are a fixed linear combination of the landmarks, so the points of the moved
    landmarks minus those of the landmarks are the same curves through the moves.

    Parameters
    ----------
    landmarks : (68, 2) float
        Pixels.
    per_segment : int
        Points added between two neighbouring landmarks of a curve.

    Returns
    -------
    (k, 2) float64, pixels; k = per_segment x (number of segments of `CURVES`), the
    landmarks themselves not included.
    """
    p = np.asarray(landmarks, dtype=np.float64)
    if p.shape != (N_LANDMARKS, 2):
        raise ValueError(f"landmarks should have shape ({N_LANDMARKS}, 2), got {p.shape}")
    if per_segment < 1:
        return np.empty((0, 2))
    weights = _catmull_rom_weights(per_segment)
    out = []
    for indices, closed in CURVES.values():
        c = p[indices.start : indices.stop]
        if closed:
            ext = np.vstack([c[-1:], c, c[:2]])
        else:  # reflected end points: the end segments follow the end tangents
            ext = np.vstack([2 * c[0] - c[1], c, 2 * c[-1] - c[-2]])
        segments = len(c) if closed else len(c) - 1
        for i in range(segments):
            out.append(weights @ ext[i : i + 4])
    return np.vstack(out)
