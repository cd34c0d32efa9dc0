"""Saliency-weighted simplification: quadric-error edge collapse (Garland and Heckbert 1997)
whose costs are amplified where a saliency map is high (Lee, Varshney and Jacobs 2005, "Mesh
saliency", §5), so that salient regions keep their detail.

**The decimator** (``simplify_mesh``). Every vertex holds a quadric: the sum over its faces of
the squared distance to each face's plane, weighted by the face's area, plus, on an open
boundary, the plane through each boundary edge perpendicular to its face (weight
``BOUNDARY_WEIGHT`` times the edge's length squared, QSlim's default), so that boundaries keep
their outline. A vertex's quadric is multiplied by ``1 + w`` for its weight ``w >= 0``; with
all weights 0 this is plain quadric-error decimation. Edges are collapsed cheapest first, each
to the point that minimises the sum of its two quadrics (the pseudo-inverse solution nearest
the edge's midpoint, eigenvalues below ``EIGEN_CUTOFF`` of the largest taken as 0, so that a
flat or straight neighbourhood keeps the vertex where it is along the flat directions), until
at most ``faces_target`` faces are left. A collapse is refused when it would

- break the manifold: the two ends' common neighbours must be exactly the corners opposite
  the edge (the link condition), an interior edge between two boundary vertices is never
  collapsed, no face may come out twice, no vertex may lose its last face;
- flip or flatten a face: a moved face whose normal turns by more than ``acos(FLIP_COSINE)``
  (78 degrees, the guard of the fast-simplification decimator) or whose area vanishes.

Vertices on non-manifold input edges (three or more faces) or with more than two boundary
edges are never moved. A pass that empties the queue short of the target is followed by
another over the remaining edges while collapses are still made; where none is possible the
result says so (``reached``). No randomness: the same input gives the same output.

fast-simplification, the project's other decimator, takes no per-vertex weights, which is why
this one exists (numba, as the other compiled loops).

**Saliency weights** (``saliency_weights``). Lee et al. weight each vertex's quadric by
``A(S)``: the saliency ``S`` amplified by ``lambda`` where it is at least the ``alpha``
percentile, ``A(S) = lambda S`` for ``S >= alpha`` and ``S`` below, with ``alpha`` the 30th
percentile and ``lambda = 100``. Here ``S`` is the map scaled so that its largest value is 1
and the quadric is multiplied by ``1 + A(S)``: a sparse map (chapter 3's is zero over most of
the surface) would otherwise weight most quadrics by 0, and those regions could then move
anywhere at no cost (docs/decisions/salient-simplification.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numba
import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.mesh.validate import Shape, validate_shape
from shapemetric.saliency.parameters import ALPHA_PERCENTILE, AMPLIFICATION, MIN_FACES

#: weight of the boundary planes, times the boundary edge's length squared (QSlim's default)
BOUNDARY_WEIGHT = 1000.0
#: a moved face whose normal's cosine with its normal before falls below this is refused
FLIP_COSINE = 0.2
#: eigenvalues of the quadric below this share of the largest count as 0 when placing a vertex
EIGEN_CUTOFF = 1e-3
#: a moved face whose doubled area falls below this share of its area before is refused
AREA_FLOOR = 1e-10


@dataclass(frozen=True)
class SimplifiedMesh:
    """A simplified triangle mesh.

    Attributes
    ----------
    vertices : (V', 3) float64, input units; a vertex that never moved keeps its input
        coordinates exactly.
    faces : (F', 3) int64, the input's orientation kept.
    values : (V',) float64 or None
        The ``values`` given, carried along: a merged vertex takes the two ends' values
        interpolated at its position along the collapsed edge; None when none were given.
    source : (V',) int64
        The input vertex each output vertex is (the survivor of its collapses).
    target : int
        The faces asked for.
    reached : bool
        Whether at most ``target`` faces are left (False where every remaining collapse
        would break the manifold or flip a face).
    collapses : int
    seconds : float
    """

    vertices: np.ndarray
    faces: np.ndarray
    values: np.ndarray | None
    source: np.ndarray
    target: int
    reached: bool
    collapses: int
    seconds: float

    def summary(self) -> dict:
        """JSON-ready numbers."""
        return {
            "vertices": int(len(self.vertices)),
            "faces": int(len(self.faces)),
            "target_faces": int(self.target),
            "reached": bool(self.reached),
            "collapses": int(self.collapses),
            "seconds": round(float(self.seconds), 4),
        }


def face_target(shape: Shape, faces: float) -> int:
    """The number of faces ``faces`` asks of ``shape``'s simplification: a whole number is a
    count, a number in (0, 1) a share of the mesh's faces (rounded). It must be at least
    ``MIN_FACES`` and below the mesh's faces.

    Raises
    ------
    InvalidInputError
        ``shape`` is a point cloud, or the target is out of range.
    """
    if shape.faces is None:
        raise InvalidInputError("simplification needs a triangle mesh; this is a point cloud")
    n = int(len(shape.faces))
    value = float(faces)
    if not np.isfinite(value) or value <= 0:
        raise InvalidInputError(f"the target should be a count or a share in (0, 1), is {faces}")
    if value < 1:
        count = int(round(value * n))
        what = f"{value:g} of the mesh's {n} faces is {count}"
    elif value == int(value):
        count = int(value)
        what = f"the mesh has {n} faces"
    else:
        raise InvalidInputError(
            f"the target should be a whole number of faces or a share in (0, 1), is {faces}"
        )
    if count < MIN_FACES or count >= n:
        raise InvalidInputError(
            f"{what}; the target should be at least {MIN_FACES} faces and below {n}"
        )
    return count


def saliency_weights(
    values, amplification: float = AMPLIFICATION, percentile: float = ALPHA_PERCENTILE
) -> np.ndarray:
    """Lee et al.'s weights of a saliency map: ``A(S) = amplification * S`` where ``S`` is at
    least its ``percentile``-th percentile, ``S`` elsewhere, with ``S`` the map divided by its
    largest value (a map of zeros gives zeros). ``simplify_mesh`` multiplies each vertex's
    quadric by ``1 + A(S)``.

    Raises
    ------
    InvalidInputError
        Values that are not finite or are negative, or settings out of range.
    """
    s = np.asarray(values, dtype=np.float64)
    if s.ndim != 1:
        raise InvalidInputError(f"saliency values should be one per vertex, shape is {s.shape}")
    if not np.all(np.isfinite(s)):
        raise InvalidInputError("saliency values should be finite (found NaN or inf)")
    if s.size and s.min() < 0:
        raise InvalidInputError(f"saliency values should be >= 0, the least is {s.min():g}")
    if not 0 <= amplification < np.inf:
        raise InvalidInputError(f"amplification should be >= 0, is {amplification}")
    if not 0 <= percentile <= 100:
        raise InvalidInputError(f"percentile should be in [0, 100], is {percentile}")
    top = s.max() if s.size else 0.0
    if top <= 0:
        return np.zeros_like(s)
    s = s / top
    alpha = np.percentile(s, percentile)
    return np.where(s >= alpha, amplification * s, s)


def simplify_shape(shape: Shape, faces_target: float, saliency=None) -> SimplifiedMesh:
    """Simplify a validated mesh to ``faces_target`` faces (a count, or a share in (0, 1),
    ``face_target``) keeping detail where ``saliency`` (one value per vertex, >= 0, input
    order) is high, by Lee et al.'s weights (``saliency_weights``); None: plain quadric-error
    decimation. The values are carried to the output (``SimplifiedMesh.values``)."""
    target = face_target(shape, faces_target)
    weights = None
    values = None
    if saliency is not None:
        values = np.asarray(saliency, dtype=np.float64)
        if values.shape != (len(shape.vertices),):
            raise InvalidInputError(
                f"{values.size} saliency values but the mesh has {len(shape.vertices)} vertices"
            )
        weights = saliency_weights(values)
    return simplify_mesh(shape.vertices, shape.faces, target, weights, values)


def simplify_mesh(vertices, faces, faces_target: int, weights=None, values=None) -> SimplifiedMesh:
    """Quadric-error edge collapse of a triangle mesh to at most ``faces_target`` faces, each
    vertex's quadric multiplied by ``1 + weights`` (see the module notes).

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int; degenerate faces are left out (``mesh.validate_shape``), as are the
        vertices no face uses.
    faces_target : int, in [``MIN_FACES``, F).
    weights : (V,) float >= 0 or None (all 0: plain quadric-error decimation).
    values : (V,) float or None, carried to the output vertices.

    Raises
    ------
    InvalidInputError
        A point cloud, bad arrays, or a target or weights out of range.
    """
    start = time.perf_counter()
    shape = validate_shape(vertices, faces)
    if shape.faces is None:
        raise InvalidInputError("simplification needs a triangle mesh; this is a point cloud")
    n_faces = len(shape.faces)
    target = int(faces_target)
    if target != faces_target or not MIN_FACES <= target < n_faces:
        raise InvalidInputError(
            f"faces_target should be a whole number in [{MIN_FACES}, {n_faces}), is {faces_target}"
        )
    n = len(shape.vertices)
    multiplier = np.ones(n)
    if weights is not None:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (n,):
            raise InvalidInputError(f"weights should have shape ({n},), shape is {w.shape}")
        if not np.all(np.isfinite(w)) or w.min() < 0:
            raise InvalidInputError("weights should be finite and >= 0")
        multiplier += w
    carried = np.zeros(n)
    if values is not None:
        carried = np.array(values, dtype=np.float64)
        if carried.shape != (n,):
            raise InvalidInputError(f"values should have shape ({n},), shape is {carried.shape}")
        if not np.all(np.isfinite(carried)):
            raise InvalidInputError("values should be finite (found NaN or inf)")

    original = shape.vertices
    lo, hi = original.min(axis=0), original.max(axis=0)
    centre = 0.5 * (lo + hi)
    scale = float(np.linalg.norm(hi - lo)) or 1.0
    points = (original - centre) / scale
    tri = np.ascontiguousarray(shape.faces, dtype=np.int64)
    quadrics, boundary, locked = _quadrics(points, tri, multiplier)
    alive_v, alive_f, moved, points, tri, carried, left, collapses = _decimate(
        points,
        tri.copy(),
        quadrics,
        carried,
        boundary,
        locked,
        target,
        FLIP_COSINE,
        EIGEN_CUTOFF,
        AREA_FLOOR,
    )
    keep = np.flatnonzero(alive_v)
    index = np.full(n, -1, dtype=np.int64)
    index[keep] = np.arange(len(keep))
    out_faces = index[tri[alive_f]]
    out_vertices = np.where(moved[keep, None], points[keep] * scale + centre, original[keep])
    return SimplifiedMesh(
        vertices=out_vertices,
        faces=out_faces,
        values=None if values is None else carried[keep],
        source=keep,
        target=target,
        reached=bool(left <= target),
        collapses=int(collapses),
        seconds=time.perf_counter() - start,
    )


def _quadrics(points: np.ndarray, faces: np.ndarray, multiplier: np.ndarray):
    """Per-vertex quadrics (V, 10): area-weighted face planes plus boundary planes, times
    ``multiplier``; the boundary vertices; the vertices never to move (non-manifold)."""
    n = len(points)
    p0, p1, p2 = (points[faces[:, k]] for k in range(3))
    normal = np.cross(p1 - p0, p2 - p0)
    twice = np.linalg.norm(normal, axis=1)
    unit = normal / np.where(twice > 0, twice, 1.0)[:, None]
    d = -np.einsum("ij,ij->i", unit, p0)
    q = _plane_quadrics(unit, d, 0.5 * twice)
    quadrics = np.zeros((n, 10))
    for k in range(3):
        np.add.at(quadrics, faces[:, k], q)

    corners = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1)
    edges = np.sort(corners.reshape(-1, 2), axis=1)
    keys, inverse, counts = np.unique(
        edges[:, 0] * n + edges[:, 1], return_inverse=True, return_counts=True
    )
    unique = np.column_stack([keys // n, keys % n])
    per_edge = counts[inverse.ravel()]
    boundary = np.zeros(n, dtype=np.bool_)
    locked = np.zeros(n, dtype=np.bool_)
    locked[unique[counts > 2].ravel()] = True
    on_boundary = np.flatnonzero(per_edge == 1)
    if on_boundary.size:
        face = on_boundary // 3
        a, b = corners.reshape(-1, 2)[on_boundary].T
        direction = points[b] - points[a]
        length2 = np.einsum("ij,ij->i", direction, direction)
        across = np.cross(direction, unit[face])
        norm = np.linalg.norm(across, axis=1)
        ok = norm > 0
        across = across[ok] / norm[ok, None]
        bd = -np.einsum("ij,ij->i", across, points[a[ok]])
        bq = _plane_quadrics(across, bd, BOUNDARY_WEIGHT * length2[ok])
        np.add.at(quadrics, a[ok], bq)
        np.add.at(quadrics, b[ok], bq)
        ends = unique[counts == 1].ravel()
        boundary[ends] = True
        locked |= np.bincount(ends, minlength=n) > 2
    return quadrics * multiplier[:, None], boundary, locked


def _plane_quadrics(normal: np.ndarray, d: np.ndarray, weight: np.ndarray) -> np.ndarray:
    a, b, c = normal.T
    return weight[:, None] * np.stack(
        [a * a, a * b, a * c, a * d, b * b, b * c, b * d, c * c, c * d, d * d], axis=1
    )


# ------------------------------------------------------------------ the compiled collapse


@numba.njit(cache=True)
def _eigen3(a, u):
    """Eigen-decomposition of the symmetric 3 x 3 ``a`` in place by cyclic Jacobi rotations:
    its diagonal becomes the eigenvalues, the columns of ``u`` the eigenvectors."""
    for i in range(3):
        for j in range(3):
            u[i, j] = 1.0 if i == j else 0.0
    for _ in range(32):
        off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
        diagonal = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]
        if off <= 1e-24 * diagonal or off == 0.0:
            return
        for p, q in ((0, 1), (0, 2), (1, 2)):
            apq = a[p, q]
            if apq == 0.0:
                continue
            theta = (a[q, q] - a[p, p]) / (2.0 * apq)
            t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
            if theta < 0.0:
                t = -t
            c = 1.0 / np.sqrt(t * t + 1.0)
            s = t * c
            for k in range(3):  # a <- a J
                akp, akq = a[k, p], a[k, q]
                a[k, p] = c * akp - s * akq
                a[k, q] = s * akp + c * akq
            for k in range(3):  # a <- J' a
                apk, aqk = a[p, k], a[q, k]
                a[p, k] = c * apk - s * aqk
                a[q, k] = s * apk + c * aqk
            for k in range(3):
                ukp, ukq = u[k, p], u[k, q]
                u[k, p] = c * ukp - s * ukq
                u[k, q] = s * ukp + c * ukq


@numba.njit(cache=True)
def _place(quadrics, i, j, points, cutoff, out, q, a, u):
    """The position minimising the quadric of vertices i and j nearest the midpoint of their
    edge (in ``out``); its cost. ``q``, ``a``, ``u``: work arrays (10,), (3, 3), (3, 3)."""
    for k in range(10):
        q[k] = quadrics[i, k] + quadrics[j, k]
    for k in range(3):
        out[k] = 0.5 * (points[i, k] + points[j, k])
    x, y, z = out[0], out[1], out[2]
    # the gradient's half at the midpoint: A m + g
    r0 = q[0] * x + q[1] * y + q[2] * z + q[3]
    r1 = q[1] * x + q[4] * y + q[5] * z + q[6]
    r2 = q[2] * x + q[5] * y + q[7] * z + q[8]
    a[0, 0], a[0, 1], a[0, 2] = q[0], q[1], q[2]
    a[1, 0], a[1, 1], a[1, 2] = q[1], q[4], q[5]
    a[2, 0], a[2, 1], a[2, 2] = q[2], q[5], q[7]
    _eigen3(a, u)
    top = max(a[0, 0], a[1, 1], a[2, 2])
    if top > 0.0:
        for k in range(3):
            lam = a[k, k]
            if lam > cutoff * top:
                c = (u[0, k] * r0 + u[1, k] * r1 + u[2, k] * r2) / lam
                for m in range(3):
                    out[m] -= c * u[m, k]
    x, y, z = out[0], out[1], out[2]
    cost = (
        q[0] * x * x
        + 2 * q[1] * x * y
        + 2 * q[2] * x * z
        + 2 * q[3] * x
        + q[4] * y * y
        + 2 * q[5] * y * z
        + 2 * q[6] * y
        + q[7] * z * z
        + 2 * q[8] * z
        + q[9]
    )
    return max(cost, 0.0)


@numba.njit(cache=True)
def _has(f, v, faces):
    return faces[f, 0] == v or faces[f, 1] == v or faces[f, 2] == v


@numba.njit(cache=True)
def _turns(f, v, p, points, faces, flip_cosine, area_floor):
    """Whether moving vertex ``v`` of face ``f`` to ``p`` flips or flattens the face."""
    i, j, k = faces[f, 0], faces[f, 1], faces[f, 2]
    ax, ay, az = points[i, 0], points[i, 1], points[i, 2]
    bx, by, bz = points[j, 0], points[j, 1], points[j, 2]
    cx, cy, cz = points[k, 0], points[k, 1], points[k, 2]
    ux, uy, uz = bx - ax, by - ay, bz - az
    wx, wy, wz = cx - ax, cy - ay, cz - az
    n0x, n0y, n0z = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
    if i == v:
        ax, ay, az = p[0], p[1], p[2]
    elif j == v:
        bx, by, bz = p[0], p[1], p[2]
    else:
        cx, cy, cz = p[0], p[1], p[2]
    ux, uy, uz = bx - ax, by - ay, bz - az
    wx, wy, wz = cx - ax, cy - ay, cz - az
    n1x, n1y, n1z = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
    l0 = np.sqrt(n0x * n0x + n0y * n0y + n0z * n0z)
    l1 = np.sqrt(n1x * n1x + n1y * n1y + n1z * n1z)
    if l1 <= area_floor * l0 or l1 == 0.0:
        return True
    return n0x * n1x + n0y * n1y + n0z * n1z < flip_cosine * l0 * l1


@numba.njit(cache=True)
def _allowed(
    a,
    b,
    p,
    points,
    faces,
    face_alive,
    refs,
    start,
    count,
    boundary,
    mark,
    tag,
    flip_cosine,
    area_floor,
):
    """Whether collapsing b into a at p keeps the mesh manifold and flips no face; the
    number of faces it removes (0 when refused)."""
    shared = 0
    for i in range(start[a], start[a] + count[a]):
        f = refs[i]
        if not face_alive[f]:
            continue
        if _has(f, b, faces):
            shared += 1
        for k in range(3):
            if faces[f, k] != a:
                mark[faces[f, k]] = tag
    if shared == 0 or shared > 2:
        return 0
    if shared == 2 and boundary[a] and boundary[b]:
        return 0
    common = 0
    for i in range(start[b], start[b] + count[b]):
        f = refs[i]
        if not face_alive[f]:
            continue
        for k in range(3):
            w = faces[f, k]
            if w != a and w != b and mark[w] == tag:
                mark[w] = tag + 1
                common += 1
    if common != shared:
        return 0
    # the corners opposite the edge keep at least one face
    for i in range(start[a], start[a] + count[a]):
        f = refs[i]
        if not face_alive[f] or not _has(f, b, faces):
            continue
        for k in range(3):
            c = faces[f, k]
            if c == a or c == b:
                continue
            left = 0
            for j in range(start[c], start[c] + count[c]):
                if face_alive[refs[j]]:
                    left += 1
            if left <= 1:
                return 0
    # no face twice: a face (b, x, y) becomes (a, x, y), which a may have already
    for i in range(start[b], start[b] + count[b]):
        f = refs[i]
        if not face_alive[f] or _has(f, a, faces):
            continue
        x = -1
        y = -1
        for k in range(3):
            if faces[f, k] != b:
                if x < 0:
                    x = faces[f, k]
                else:
                    y = faces[f, k]
        for j in range(start[a], start[a] + count[a]):
            g = refs[j]
            if face_alive[g] and _has(g, x, faces) and _has(g, y, faces):
                return 0
    # no face flips or flattens
    for v, other in ((a, b), (b, a)):
        for i in range(start[v], start[v] + count[v]):
            f = refs[i]
            if face_alive[f] and not _has(f, other, faces):
                if _turns(f, v, p, points, faces, flip_cosine, area_floor):
                    return 0
    return shared


@numba.njit(cache=True)
def _heap_push(cost, ids, size, c, e):
    i = size
    cost[i] = c
    ids[i] = e
    while i > 0:
        parent = (i - 1) // 2
        if cost[parent] < cost[i] or (cost[parent] == cost[i] and ids[parent] < ids[i]):
            break
        cost[parent], cost[i] = cost[i], cost[parent]
        ids[parent], ids[i] = ids[i], ids[parent]
        i = parent
    return size + 1


@numba.njit(cache=True)
def _heap_pop(cost, ids, size):
    """Remove the top (read it before); the new size."""
    size -= 1
    cost[0] = cost[size]
    ids[0] = ids[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        best = left
        right = left + 1
        if right < size and (
            cost[right] < cost[left] or (cost[right] == cost[left] and ids[right] < ids[left])
        ):
            best = right
        if cost[i] < cost[best] or (cost[i] == cost[best] and ids[i] < ids[best]):
            break
        cost[best], cost[i] = cost[i], cost[best]
        ids[best], ids[i] = ids[i], ids[best]
        i = best
    return size


@numba.njit(cache=True)
def _grown(array, size):
    out = np.empty((max(size, 2 * array.shape[0]),) + array.shape[1:], dtype=array.dtype)
    out[: array.shape[0]] = array
    return out


@numba.njit(cache=True)
def _decimate(
    points, faces, quadrics, carried, boundary, locked, target, flip_cosine, cutoff, area_floor
):
    nv = points.shape[0]
    nf = faces.shape[0]
    face_alive = np.ones(nf, dtype=np.bool_)
    alive = np.zeros(nv, dtype=np.bool_)
    moved = np.zeros(nv, dtype=np.bool_)
    version = np.zeros(nv, dtype=np.int64)
    count = np.zeros(nv, dtype=np.int64)
    for f in range(nf):
        for k in range(3):
            count[faces[f, k]] += 1
    start = np.zeros(nv, dtype=np.int64)
    used = 0
    for v in range(nv):
        start[v] = used
        used += count[v]
        alive[v] = count[v] > 0
    refs = np.empty(2 * used + 16, dtype=np.int64)
    fill = start.copy()
    for f in range(nf):
        for k in range(3):
            v = faces[f, k]
            refs[fill[v]] = f
            fill[v] += 1

    capacity = 4 * used + 16
    heap_cost = np.empty(capacity)
    heap_id = np.empty(capacity, dtype=np.int64)
    entry_a = np.empty(capacity, dtype=np.int64)
    entry_b = np.empty(capacity, dtype=np.int64)
    entry_va = np.empty(capacity, dtype=np.int64)
    entry_vb = np.empty(capacity, dtype=np.int64)
    entry_p = np.empty((capacity, 3))
    mark = np.zeros(nv, dtype=np.int64)
    tag = 1
    spot = np.empty(3)
    work_q = np.empty(10)
    work_a = np.empty((3, 3))
    work_u = np.empty((3, 3))
    left = nf
    collapses = 0
    progress = True
    while left > target and progress:
        progress = False
        size = 0
        entries = 0
        # every edge once (from its lower end), cheapest first
        for a in range(nv):
            if not alive[a] or locked[a]:
                continue
            tag += 2
            for i in range(start[a], start[a] + count[a]):
                f = refs[i]
                if not face_alive[f]:
                    continue
                for k in range(3):
                    b = faces[f, k]
                    if b <= a or locked[b] or mark[b] == tag:
                        continue
                    mark[b] = tag
                    if entries >= entry_a.shape[0]:
                        entry_a = _grown(entry_a, entries + 1)
                        entry_b = _grown(entry_b, entries + 1)
                        entry_va = _grown(entry_va, entries + 1)
                        entry_vb = _grown(entry_vb, entries + 1)
                        entry_p = _grown(entry_p, entries + 1)
                        heap_cost = _grown(heap_cost, entries + 1)
                        heap_id = _grown(heap_id, entries + 1)
                    c = _place(quadrics, a, b, points, cutoff, spot, work_q, work_a, work_u)
                    entry_a[entries], entry_b[entries] = a, b
                    entry_va[entries], entry_vb[entries] = version[a], version[b]
                    entry_p[entries] = spot
                    size = _heap_push(heap_cost, heap_id, size, c, entries)
                    entries += 1
        while size > 0 and left > target:
            e = heap_id[0]
            size = _heap_pop(heap_cost, heap_id, size)
            a = entry_a[e]
            b = entry_b[e]
            if not (alive[a] and alive[b]):
                continue
            if version[a] != entry_va[e] or version[b] != entry_vb[e]:
                continue
            p = entry_p[e]
            tag += 2
            removed = _allowed(
                a,
                b,
                p,
                points,
                faces,
                face_alive,
                refs,
                start,
                count,
                boundary,
                mark,
                tag,
                flip_cosine,
                area_floor,
            )
            if removed == 0:
                continue
            # collapse b into a, at p
            for i in range(start[b], start[b] + count[b]):
                f = refs[i]
                if face_alive[f] and _has(f, a, faces):
                    face_alive[f] = False
            need = used + count[a] + count[b]
            if need > refs.shape[0]:
                refs = _grown(refs, need)
            first = used
            for i in range(start[a], start[a] + count[a]):
                f = refs[i]
                if face_alive[f]:
                    refs[used] = f
                    used += 1
            for i in range(start[b], start[b] + count[b]):
                f = refs[i]
                if face_alive[f]:
                    for k in range(3):
                        if faces[f, k] == b:
                            faces[f, k] = a
                    refs[used] = f
                    used += 1
            start[a] = first
            count[a] = used - first
            edge = points[b] - points[a]
            length2 = edge @ edge
            t = 0.0
            if length2 > 0.0:
                t = min(max((p - points[a]) @ edge / length2, 0.0), 1.0)
            carried[a] = (1.0 - t) * carried[a] + t * carried[b]
            points[a] = p
            quadrics[a] += quadrics[b]
            boundary[a] = boundary[a] or boundary[b]
            alive[b] = False
            moved[a] = True
            version[a] += 1
            left -= removed
            collapses += 1
            progress = True
            # the new edges of a
            tag += 2
            for i in range(start[a], start[a] + count[a]):
                f = refs[i]
                for k in range(3):
                    n = faces[f, k]
                    if n == a or locked[n] or mark[n] == tag:
                        continue
                    mark[n] = tag
                    if entries >= entry_a.shape[0] or size >= heap_id.shape[0]:
                        grow = max(entries, size) + 1
                        entry_a = _grown(entry_a, grow)
                        entry_b = _grown(entry_b, grow)
                        entry_va = _grown(entry_va, grow)
                        entry_vb = _grown(entry_vb, grow)
                        entry_p = _grown(entry_p, grow)
                        heap_cost = _grown(heap_cost, grow)
                        heap_id = _grown(heap_id, grow)
                    c = _place(quadrics, a, n, points, cutoff, spot, work_q, work_a, work_u)
                    entry_a[entries], entry_b[entries] = a, n
                    entry_va[entries], entry_vb[entries] = version[a], version[n]
                    entry_p[entries] = spot
                    size = _heap_push(heap_cost, heap_id, size, c, entries)
                    entries += 1
    return alive, face_alive, moved, points, faces, carried, left, collapses
