"""The views that show the most saliency (Lee, Varshney and Jacobs 2005, "Mesh saliency", §6).

A view is a direction ``d`` on the sphere around the shape, from its centre toward the camera.
Its score is the saliency it shows, summed over the image: the integral over the surface seen
from ``d`` of saliency times projected area, where a face's saliency is the mean of its three
corners'. Lee et al. sum the saliency of the visible vertices; weighting by projected area
makes the score independent of how finely each part is tessellated and gives little to a part
seen edge-on.

How it is computed: the shape is scaled into the unit ball (about the centre of its box) and
drawn orthographically into a square depth buffer of ``resolution`` pixels a side that covers
the ball (a z-buffer: for each pixel, the nearest face whose projection holds the pixel's
centre). The score is the sum over covered pixels of their face's saliency times a pixel's
area, so it is in normalised units (the shape's bounding ball has radius 1), as is
``visible_area``. Faces count from either side: the back of an open sheet is surface too.

Search: the scores of ``candidates`` directions spread evenly over the sphere (a Fibonacci
lattice); views are taken greedily by score, each at least ``separation`` degrees from every
view taken before (the *distinct* views), then each is refined by a pattern search (eight
directions around it at half the lattice spacing, the spacing halved at each of
``REFINE_LEVELS`` levels; a move that comes nearer than ``separation`` to an earlier view is
not taken). The same input gives the same views.

The camera of a view: ``up`` is the shape's up axis (``up``, +y by default) made
perpendicular to ``d``; looking straight along the up axis, it is the axis the picture would
have toward the viewer in a front view (+z for y up), so that the front of the shape is at the
bottom of a top view.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.mesh.validate import Shape, validate_shape
from shapemetric.mesh.visibility import sphere_directions
from shapemetric.saliency.parameters import VIEW_CANDIDATES, VIEW_RESOLUTION, VIEW_SEPARATION

#: least angle between two views (degrees), candidate directions, depth-buffer pixels a side
SEPARATION = VIEW_SEPARATION
CANDIDATES = VIEW_CANDIDATES
RESOLUTION = VIEW_RESOLUTION
#: halvings of the refinement's step
REFINE_LEVELS = 4
#: directions tried around a view at each refinement level
REFINE_RING = 8
#: the camera's distance from the centre, in bounding-ball radii (the JSON's ``position``;
#: the projection is parallel, so it changes nothing in the picture)
CAMERA_DISTANCE = 3.0
#: a vertex is visible when no surface in its pixel lies nearer the camera by more than this
#: share of the bounding-ball radius (``visible_vertices``)
DEPTH_TOLERANCE = 0.01


@dataclass(frozen=True)
class View:
    """One camera looking at the shape's centre.

    Attributes
    ----------
    direction : (3,) float, unit vector from the shape's centre toward the camera (input axes).
    up : (3,) float, the picture's up, a unit vector perpendicular to ``direction``.
    focal_point : (3,) float, the shape's centre (the centre of its box), input units.
    position : (3,) float, ``focal_point + CAMERA_DISTANCE * radius * direction``, input units.
    radius : float, the bounding ball's radius about ``focal_point``, input units (a parallel
        projection of half-height ``radius`` shows the whole shape from any direction).
    score : float, visible saliency: saliency times projected area summed over the image,
        normalised units (the bounding ball has radius 1).
    visible_area : float, the projected area seen, normalised units.
    """

    direction: np.ndarray
    up: np.ndarray
    focal_point: np.ndarray
    position: np.ndarray
    radius: float
    score: float
    visible_area: float

    def to_json(self) -> dict:
        def listed(a):
            return [float(x) for x in a]

        return {
            "direction": listed(self.direction),
            "up": listed(self.up),
            "position": listed(self.position),
            "focal_point": listed(self.focal_point),
            "projection": "parallel",
            "parallel_scale": float(self.radius),
            "score": float(self.score),
            "visible_area": float(self.visible_area),
        }


@dataclass(frozen=True)
class BestViews:
    """The most salient distinct views of a shape, best first.

    Attributes
    ----------
    views : tuple of View, at most the number asked for (fewer when no more directions lie
        ``separation`` apart; ``warnings`` says so).
    separation : float, degrees.
    candidates : int; resolution : int (see the module notes).
    warnings : list of str.
    """

    views: tuple[View, ...]
    separation: float
    candidates: int
    resolution: int
    warnings: list[str]

    def to_json(self) -> dict:
        return {
            "n_views": len(self.views),
            "separation": self.separation,
            "candidates": self.candidates,
            "resolution": self.resolution,
            "views": [{"rank": i + 1, **v.to_json()} for i, v in enumerate(self.views)],
        }


def best_views(
    vertices,
    faces=None,
    values=None,
    n: int = 1,
    separation: float = SEPARATION,
    candidates: int = CANDIDATES,
    resolution: int = RESOLUTION,
    up=(0.0, 1.0, 0.0),
) -> BestViews:
    """The ``n`` distinct views that show the most saliency (Lee et al. 2005, §6).

    Parameters
    ----------
    vertices : (V, 3) array_like of float, or a validated ``Shape`` (then ``faces`` is
        ignored). A triangle mesh: a point cloud is refused.
    faces : (F, 3) array_like of int.
    values : (V,) array_like of float, one per vertex (a saliency map; all ones: visible area).
    n : int >= 1, views wanted.
    separation : float in [0, 180), least angle between two views, degrees.
    candidates : int >= 1, directions scored on the sphere before refinement.
    resolution : int in [16, 4096], depth-buffer pixels a side.
    up : (3,) float, the shape's up direction (input axes).

    Returns
    -------
    BestViews

    Examples
    --------
    >>> views = best_views(V, F, saliency, n=3)
    >>> views.views[0].direction, views.views[0].score
    """
    check_settings(n, separation, candidates, resolution)
    shape, values = _checked(vertices, faces, values)
    up = _unit(up, "up")
    scene = _Scene(shape, values, resolution)
    directions = sphere_directions(int(candidates))
    scores, _ = scene.scores(directions)
    order = np.argsort(-scores, kind="stable")
    cosine = np.cos(np.radians(separation))
    step = 0.5 * np.sqrt(4.0 * np.pi / int(candidates))  # half the lattice spacing, radians
    chosen: list[np.ndarray] = []
    results: list[tuple[np.ndarray, float, float]] = []
    for index in order:
        if len(chosen) == n:
            break
        d = directions[index]
        if any(d @ c > cosine + 1e-12 for c in chosen):
            continue
        refined = _refine(scene, d, float(scores[index]), step, chosen, cosine)
        chosen.append(refined[0])
        results.append(refined)
    warnings = []
    if len(results) < n:
        warnings.append(
            f"only {len(results)} of the {n} views asked for lie {separation:g} degrees apart "
            f"among {int(candidates)} candidate directions"
        )
    views = tuple(scene.view(d, score, area, up) for d, score, area in results)
    return BestViews(views, float(separation), int(candidates), int(resolution), warnings)


def view_scores(vertices, faces=None, values=None, directions=None, resolution=RESOLUTION):
    """(scores, visible areas), each (k,) float: the visible saliency and the projected area
    seen from each of ``directions`` ((k, 3), toward the camera; they need not be unit), in
    normalised units (see the module notes)."""
    shape, values = _checked(vertices, faces, values)
    _check_resolution(resolution)
    d = _directions(directions)
    return _Scene(shape, values, resolution).scores(d)


def visible_vertices(vertices, faces=None, direction=None, resolution=RESOLUTION) -> np.ndarray:
    """(V,) bool: the vertices seen from ``direction`` (toward the camera): those that no
    surface in their pixel of the depth buffer hides by more than ``DEPTH_TOLERANCE`` of the
    bounding-ball radius. Vertices no face uses are tested the same way."""
    shape, _ = _checked(vertices, faces, None)
    _check_resolution(resolution)
    d = _directions(direction)
    if len(d) != 1:
        raise InvalidInputError("direction should be one (3,) vector")
    scene = _Scene(shape, np.zeros(len(shape.vertices)), resolution)
    return scene.visible(d[0])


# ------------------------------------------------------------------ checks


def check_settings(n, separation, candidates=CANDIDATES, resolution=RESOLUTION) -> None:
    """InvalidInputError unless ``best_views`` can take these settings (each message starts
    with the setting's name)."""
    if not _whole(n) or n < 1:
        raise InvalidInputError(f"n should be a whole number >= 1, is {n!r}")
    if not 0.0 <= separation < 180.0:
        raise InvalidInputError(f"separation should be in [0, 180) degrees, is {separation}")
    if not _whole(candidates) or candidates < 1:
        raise InvalidInputError(f"candidates should be a whole number >= 1, is {candidates!r}")
    _check_resolution(resolution)
    if separation > 0 and n > _most_views(separation):
        raise InvalidInputError(
            f"n should be at most {_most_views(separation)} for views {separation:g} degrees "
            f"apart on the sphere, is {n}; ask for fewer or a smaller separation"
        )


def _whole(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _checked(vertices, faces, values) -> tuple[Shape, np.ndarray | None]:
    shape = vertices if isinstance(vertices, Shape) else validate_shape(vertices, faces)
    if shape.is_point_cloud:
        raise InvalidInputError(
            "a point cloud has no surface to see: views need a triangle mesh (faces)"
        )
    if values is None:
        return shape, None
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1 or values.size != len(shape.vertices):
        raise InvalidInputError(
            f"the map has {values.size} values but the mesh has {len(shape.vertices)} vertices"
        )
    if not np.all(np.isfinite(values)):
        raise InvalidInputError("the map has NaN or inf values")
    if not np.any(values[~shape.unreferenced]):
        raise InvalidInputError("the map is zero on every face: no view shows more than another")
    return shape, values


def _check_resolution(resolution) -> None:
    if not _whole(resolution) or not 16 <= resolution <= 4096:
        raise InvalidInputError(
            f"resolution should be a whole number in [16, 4096], is {resolution!r}"
        )


def _unit(vector, name: str) -> np.ndarray:
    v = np.asarray(vector, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.linalg.norm(v) > 0:
        raise InvalidInputError(f"{name} should be a finite, non-zero (3,) vector, is {vector!r}")
    return v / np.linalg.norm(v)


def _directions(directions) -> np.ndarray:
    if directions is None:
        raise InvalidInputError("directions should be given: (k, 3) vectors")
    d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    if d.ndim != 2 or d.shape[1] != 3 or not np.all(np.isfinite(d)):
        raise InvalidInputError(f"directions should be finite (k, 3) vectors, shape is {d.shape}")
    length = np.linalg.norm(d, axis=1, keepdims=True)
    if np.any(length == 0):
        raise InvalidInputError("a direction has zero length")
    return d / length


def _most_views(separation: float) -> int:
    """An upper bound on how many directions can lie ``separation`` degrees apart: caps of
    half that angle around each do not overlap (area 2 pi (1 - cos) each of 4 pi)."""
    half = np.radians(separation) / 2.0
    return int(np.floor(2.0 / (1.0 - np.cos(half)) + 1e-9))


# ------------------------------------------------------------------ the search


def _refine(scene, d, score, step, chosen, cosine):
    """(direction, score, visible area) after the pattern search around ``d``."""
    best = (d, score, None)
    for _ in range(REFINE_LEVELS):
        ring = _ring(best[0], step)
        scores, _ = scene.scores(ring)
        for i in np.argsort(-scores, kind="stable"):
            if scores[i] <= best[1]:
                break
            if all(ring[i] @ c <= cosine + 1e-12 for c in chosen):
                best = (ring[i], float(scores[i]), None)
                break
        step /= 2.0
    scores, areas = scene.scores(best[0][None])
    return best[0], float(scores[0]), float(areas[0])


def _ring(d: np.ndarray, angle: float) -> np.ndarray:
    """(REFINE_RING, 3) unit directions at ``angle`` radians around ``d``."""
    a, b = _perpendicular(d)
    turns = 2.0 * np.pi * np.arange(REFINE_RING) / REFINE_RING
    around = np.cos(turns)[:, None] * a + np.sin(turns)[:, None] * b
    ring = np.cos(angle) * d + np.sin(angle) * around
    return ring / np.linalg.norm(ring, axis=1, keepdims=True)


def _perpendicular(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``d`` to an orthonormal basis."""
    helper = np.eye(3)[int(np.argmin(np.abs(d)))]
    a = np.cross(d, helper)
    a /= np.linalg.norm(a)
    return a, np.cross(d, a)


def camera_up(direction, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(3,) the picture's up for a camera on ``direction``: ``up`` made perpendicular to it;
    along the up axis itself, the axis toward the viewer of a front view (so that a top view
    has the shape's front at the bottom)."""
    d, u = _unit(direction, "direction"), _unit(up, "up")
    projected = u - (u @ d) * d
    if np.linalg.norm(projected) < 1e-6:
        front = np.cross(np.eye(3)[0], u) if abs(u[0]) < 0.9 else np.cross(u, np.eye(3)[1])
        front /= np.linalg.norm(front)
        projected = -np.sign(u @ d) * front
    return projected / np.linalg.norm(projected)


class _Scene:
    """A mesh in the unit ball, its faces' saliency, and its depth buffers."""

    def __init__(self, shape: Shape, values: np.ndarray | None, resolution: int):
        used = shape.vertices[~shape.unreferenced]
        low, high = used.min(axis=0), used.max(axis=0)
        self.centre = 0.5 * (low + high)
        self.radius = float(np.linalg.norm(used - self.centre, axis=1).max())
        self.points = (shape.vertices - self.centre) / self.radius
        self.faces = np.ascontiguousarray(shape.faces, dtype=np.int64)
        corners = self.points[self.faces]
        self.doubled_normals = np.cross(
            corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
        )
        self.resolution = int(resolution)
        if values is not None:
            self.face_values = values[self.faces].mean(axis=1)

    def frames(self, directions: np.ndarray) -> np.ndarray:
        """(k, 3, 3): rows right, up, toward the camera, for each direction."""
        out = np.empty((len(directions), 3, 3))
        for i, d in enumerate(directions):
            a, b = _perpendicular(d)
            out[i] = (a, b, d)
        return out

    def scores(self, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _score_views(
            self.points,
            self.faces,
            self.face_values,
            self.doubled_normals,
            self.frames(directions),
            self.resolution,
            DEPTH_TOLERANCE,
        )

    def visible(self, direction: np.ndarray) -> np.ndarray:
        frame = self.frames(direction[None])[0]
        depth = np.full((self.resolution, self.resolution), -np.inf)
        ids = np.full((self.resolution, self.resolution), -1, dtype=np.int64)
        pixels = _pixels(self.points, frame, self.resolution)
        covered = np.zeros(len(self.faces), dtype=np.int64)
        _raster(pixels, self.faces, self.resolution, depth, ids, covered)
        pixel = np.clip(np.rint(pixels[:, :2]).astype(np.int64), 0, self.resolution - 1)
        nearest = depth[pixel[:, 0], pixel[:, 1]]
        return pixels[:, 2] >= nearest - DEPTH_TOLERANCE

    def view(self, d: np.ndarray, score: float, area: float, up: np.ndarray) -> View:
        return View(
            direction=d.copy(),
            up=camera_up(d, up),
            focal_point=self.centre.copy(),
            position=self.centre + CAMERA_DISTANCE * self.radius * d,
            radius=self.radius,
            score=score,
            visible_area=area,
        )


@numba.njit(cache=True)
def _pixels(points, frame, resolution):
    """(V, 3): each point in pixel units across the buffer (pixel i's centre at i) and its
    depth toward the camera, for the frame's rows (right, up, toward)."""
    scale = 0.5 * resolution
    out = np.empty((points.shape[0], 3))
    for p in range(points.shape[0]):
        x, y, z = points[p, 0], points[p, 1], points[p, 2]
        u = x * frame[0, 0] + y * frame[0, 1] + z * frame[0, 2]
        v = x * frame[1, 0] + y * frame[1, 1] + z * frame[1, 2]
        out[p, 0] = (u + 1.0) * scale - 0.5
        out[p, 1] = (v + 1.0) * scale - 0.5
        out[p, 2] = x * frame[2, 0] + y * frame[2, 1] + z * frame[2, 2]
    return out


@numba.njit(cache=True)
def _raster(pixels, faces, resolution, depth, ids, covered):
    """Draw every face into the depth buffer (``pixels`` from ``_pixels``): a pixel's centre
    is inside a face when all three barycentric coordinates are >= 0, and the face nearest
    the camera there (largest depth) wins; ``covered[f]`` counts the pixel centres inside
    face f, hidden or not."""
    top = resolution - 1
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        x0, y0 = pixels[a, 0], pixels[a, 1]
        x1, y1 = pixels[b, 0], pixels[b, 1]
        x2, y2 = pixels[c, 0], pixels[c, 1]
        i_lo = max(int(np.ceil(min(x0, x1, x2))), 0)
        i_hi = min(int(np.floor(max(x0, x1, x2))), top)
        if i_lo > i_hi:
            continue  # between pixel centres
        j_lo = max(int(np.ceil(min(y0, y1, y2))), 0)
        j_hi = min(int(np.floor(max(y0, y1, y2))), top)
        if j_lo > j_hi:
            continue
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if abs(area) < 1e-12:
            continue  # seen edge-on
        # barycentric coordinates are linear in (i, j): w = w(i_lo, j_lo) + di * i + dj * j
        inverse = 1.0 / area
        d0i, d0j = (y1 - y2) * inverse, (x2 - x1) * inverse
        d1i, d1j = (y2 - y0) * inverse, (x0 - x2) * inverse
        base0 = ((x1 - i_lo) * (y2 - j_lo) - (x2 - i_lo) * (y1 - j_lo)) * inverse
        base1 = ((x2 - i_lo) * (y0 - j_lo) - (x0 - i_lo) * (y2 - j_lo)) * inverse
        z0, z1, z2 = pixels[a, 2], pixels[b, 2], pixels[c, 2]
        for i in range(i_lo, i_hi + 1):
            row0 = base0 + d0i * (i - i_lo)
            row1 = base1 + d1i * (i - i_lo)
            for j in range(j_lo, j_hi + 1):
                w0 = row0 + d0j * (j - j_lo)
                w1 = row1 + d1j * (j - j_lo)
                w2 = 1.0 - w0 - w1
                if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                    continue
                covered[f] += 1
                z = z2 + w0 * (z0 - z2) + w1 * (z1 - z2)
                if z > depth[i, j]:
                    depth[i, j] = z
                    ids[i, j] = f


@numba.njit(parallel=True, cache=True)
def _score_views(points, faces, face_values, doubled_normals, frames, resolution, tolerance):
    """(scores, visible areas) of each frame's view: the sum over faces of value x projected
    area x the share of the face seen (of its pixel centres, those where it is the nearest
    face; a face holding no pixel centre is seen when its centroid is not hidden)."""
    k = frames.shape[0]
    n_faces = faces.shape[0]
    scores = np.zeros(k)
    areas = np.zeros(k)
    top = resolution - 1
    tolerance_pixels = tolerance  # depth is in normalised units, as the tolerance
    for v in numba.prange(k):
        depth = np.full((resolution, resolution), -np.inf)
        ids = np.full((resolution, resolution), -1, dtype=np.int64)
        covered = np.zeros(n_faces, dtype=np.int64)
        seen = np.zeros(n_faces, dtype=np.int64)
        pixels = _pixels(points, frames[v], resolution)
        _raster(pixels, faces, resolution, depth, ids, covered)
        for i in range(resolution):
            for j in range(resolution):
                if ids[i, j] >= 0:
                    seen[ids[i, j]] += 1
        dx, dy, dz = frames[v, 2, 0], frames[v, 2, 1], frames[v, 2, 2]
        total = 0.0
        area = 0.0
        for f in range(n_faces):
            projected = 0.5 * abs(
                doubled_normals[f, 0] * dx + doubled_normals[f, 1] * dy + doubled_normals[f, 2] * dz
            )
            if projected == 0.0:
                continue
            if covered[f] > 0:
                share = seen[f] / covered[f]
            else:
                a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
                x = (pixels[a, 0] + pixels[b, 0] + pixels[c, 0]) / 3.0
                y = (pixels[a, 1] + pixels[b, 1] + pixels[c, 1]) / 3.0
                z = (pixels[a, 2] + pixels[b, 2] + pixels[c, 2]) / 3.0
                i = min(max(int(np.floor(x + 0.5)), 0), top)
                j = min(max(int(np.floor(y + 0.5)), 0), top)
                share = 1.0 if z >= depth[i, j] - tolerance_pixels else 0.0
            total += face_values[f] * projected * share
            area += projected * share
        scores[v] = total
        areas[v] = area
    return scores, areas
