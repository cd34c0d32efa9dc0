"""Which directions a surface point can be seen from, by marching rays through its distance field.

A point is visible from direction d when the ray p + t d, t > 0, leaves the field's grid
without coming near the surface again. The surface is the thin band of the Gaussian
distance field (``mesh.distance_field``), so meshes and point clouds are treated alike and
no triangle is intersected: the ray is sampled every voxel, and it is blocked where the
field exceeds ``threshold`` (exp(-d^2 / 2) > 0.3: within about 1.55 voxels of the surface).
The march starts ``start`` voxels from the point, outside the point's own band, so rays
that graze the point's own surface (within about 30 degrees of its tangent plane at the
defaults: asin(1.55 / 3)) count as blocked, as do those into the solid.

Viewers in the gaze experiments looked at upright objects from the side and from above;
``view_directions`` are the 6 axis directions and the 8 diagonals of the data's own axes.
"""

from __future__ import annotations

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.mesh.distance_field import DistanceField

#: field samples held at once (float32): the points marched together are sized to it
BLOCK_SAMPLES = 2**23


def view_directions() -> np.ndarray:
    """(14, 3) unit directions: +-x, +-y, +-z, then the 8 diagonals (+-1, +-1, +-1) / sqrt 3."""
    axes = np.vstack([np.eye(3), -np.eye(3)])
    signs = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)], float)
    return np.vstack([axes, signs / np.sqrt(3.0)])


def sphere_directions(count: int) -> np.ndarray:
    """(count, 3) unit directions spread evenly over the sphere (a Fibonacci lattice)."""
    if count < 1:
        raise InvalidInputError(f"count should be >= 1, is {count}")
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    angle = np.pi * (1.0 + np.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(angle), r * np.sin(angle), z], axis=1)


def ray_visibility(
    field: DistanceField,
    points: np.ndarray,
    directions: np.ndarray,
    start: float = 3.0,
    threshold: float = 0.3,
) -> np.ndarray:
    """Whether each point sees out of the shape's box along each direction.

    Parameters
    ----------
    field : DistanceField of the surface, normalised units.
    points : (n, 3) float, surface points in the field's units, inside its grid (outside,
        samples take the nearest boundary cell's value, which is 0 there: the point sees out).
    directions : (k, 3) float, unit directions in the field's units.
    start : float, voxels from the point where the march begins.
    threshold : float in (0, 1), field value that blocks a ray.

    Returns
    -------
    (n, k) bool: True where the ray is never blocked.
    """
    p = np.asarray(points, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or d.ndim != 2 or d.shape[1] != 3:
        raise InvalidInputError("points and directions should have shape (n, 3)")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(d))):
        raise InvalidInputError("points and directions should be finite")
    length = np.linalg.norm(d, axis=1, keepdims=True)
    if np.any(length == 0):
        raise InvalidInputError("a direction has zero length")
    if not 0.0 < threshold < 1.0:
        raise InvalidInputError(f"threshold should be in (0, 1), is {threshold}")
    # no ray inside the grid is longer than its diagonal
    reach = float(np.linalg.norm(np.asarray(field.values.shape, dtype=np.float64)))
    if not 0.0 <= start < reach:
        raise InvalidInputError(f"start should be in [0, {reach:.0f}) voxels, is {start}")
    d = d / length
    t = field.spacing * np.arange(start, reach + 1.0)
    if _boundary_peak(field.values) >= threshold:  # the grid's rim itself blocks: march it all
        return _full_march(field, p, d, t, threshold)
    return _early_march(field, p, d, t, threshold)


#: steps of a ray sampled at once before the blocked and the departed rays are dropped (the
#: answer does not depend on it; 32 was the quicker of 8-64 on the bunny and the armadillo)
RAY_CHUNK = 32


def _boundary_peak(values: np.ndarray) -> float:
    """The largest field value on the grid's six faces: what a sample outside the grid (the
    nearest face cells, interpolated) can be at most."""
    faces = [values[0], values[-1], values[:, 0], values[:, -1], values[:, :, 0], values[:, :, -1]]
    return float(max(face.max() for face in faces))


def _full_march(field, points, directions, steps, threshold) -> np.ndarray:
    """``ray_visibility`` sampling every step of every ray (the reference)."""
    offsets = (directions[:, None, :] * steps[None, :, None]).reshape(-1, 3)
    block = max(1, BLOCK_SAMPLES // len(offsets))
    out = np.empty((len(points), len(directions)), dtype=bool)
    for lo in range(0, len(points), block):
        samples = field.sample_around(points[lo : lo + block], offsets)
        out[lo : lo + block] = (
            samples.reshape(-1, len(directions), len(steps)).max(axis=2) < threshold
        )
    return out


def _early_march(field, points, directions, steps, threshold) -> np.ndarray:
    """``_full_march``'s answer, each ray dropped once blocked or once its next step lies a
    voxel beyond the grid: a straight ray does not come back into the box, and outside it the
    field takes face values, below ``threshold`` here (``_boundary_peak``). The samples taken
    are the same numbers, so the answer is the same bit for bit."""
    out = np.ones((len(points), len(directions)), dtype=bool)
    low = -1.0
    high = np.asarray(field.values.shape, dtype=np.float64)  # one voxel past the last cell
    for j, direction in enumerate(directions):
        alive = np.arange(len(points))
        for lo in range(0, len(steps), RAY_CHUNK):
            chunk = steps[lo : lo + RAY_CHUNK]
            samples = field.sample_around(points[alive], direction[None, :] * chunk[:, None])
            blocked = samples.max(axis=1) >= threshold
            out[alive[blocked], j] = False
            alive = alive[~blocked]
            if lo + RAY_CHUNK >= len(steps) or not alive.size:
                break
            ahead = (
                points[alive] + direction * steps[lo + RAY_CHUNK] - field.origin
            ) / field.spacing
            alive = alive[np.all((ahead >= low) & (ahead <= high), axis=1)]
            if not alive.size:
                break
    return out
