"""Self-intersection of a triangle mesh: which faces pass through other parts of the surface.

A posed body whose hand goes into its chest, or whose thighs pass through each other, has
faces that cross faces they share no vertex with. `intersecting_faces` finds them exactly
(up to floating point) on any triangle mesh: a uniform-grid broad phase over the faces'
bounding boxes, then a triangle-triangle test on the candidate pairs, all vectorised.

Two triangles that share a vertex are never counted (neighbours meet along their common
edges and corners by construction). Two triangles in general position intersect exactly when
an edge of one crosses the other (the segment where they meet ends on the boundary of one of
them), so the test is six segment-triangle tests a pair, each from signed volumes
(orientation predicates): the segment's end points lie strictly on opposite sides of the
triangle's plane and the line through it passes inside the triangle's three edges. Touching
(an end point on the plane) and coplanar overlap, which a posed body does not produce except
by accident, are not counted.

`self_intersection` is the fraction of a mesh's faces that intersect some face they share no
vertex with (0: none). On a posed body (`body_self_intersection`) that fraction says how much
skin lies against or in other skin, which real poses do too (an arm resting on the chest,
thighs together, skinned so that they interpenetrate a little); it does not say how deep. A
limb passed through the body is told by its joints instead: a joint of one part inside
another part lies inside two layers of the (self-intersecting) closed skin, which its
generalised winding number counts (`joints_through`). `key_pose_check` is the check
`human animate` applies to the key poses it samples for a ``.glb``: no joint through the body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError

#: the broad phase's grid cell, in multiples of the median face's bounding-box diagonal
CELL_FACTOR = 2.0
#: candidate pairs tested at a time (bounds the narrow phase's temporaries)
PAIR_CHUNK = 200_000


def _check(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise InvalidInputError(f"vertices should be (V >= 1, 3), are {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
        raise InvalidInputError(f"faces should be (F, 3) integer vertex indices, are {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise InvalidInputError(f"faces index vertices outside 0..{len(vertices) - 1}")
    if not np.isfinite(vertices).all():
        raise InvalidInputError("vertices hold NaN or infinite coordinates")
    return vertices, faces.astype(np.int64)


def candidate_pairs(vertices, faces) -> np.ndarray:
    """(P, 2) pairs i < j of faces whose bounding boxes overlap and that share no vertex,
    sorted: the broad phase (a uniform grid of cells about two faces wide; each pair of faces
    whose boxes overlap is listed once)."""
    vertices, faces = _check(vertices, faces)
    if len(faces) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    corners = vertices[faces]  # (F, 3, 3)
    low, high = corners.min(axis=1), corners.max(axis=1)
    size = float(np.median(np.linalg.norm(high - low, axis=1)))
    if size <= 0:
        size = float(np.linalg.norm(vertices.max(0) - vertices.min(0))) or 1.0
    cell = CELL_FACTOR * size
    origin = low.min(axis=0)
    first = np.floor((low - origin) / cell).astype(np.int64)
    last = np.floor((high - origin) / cell).astype(np.int64)
    span = last - first + 1  # (F, 3) cells along each axis
    # one entry (face, cell) for every cell a face's box touches
    counts = span.prod(axis=1)
    face_of = np.repeat(np.arange(len(faces)), counts)
    local = np.arange(len(face_of)) - np.repeat(np.cumsum(counts) - counts, counts)
    sx, sy = span[face_of, 0], span[face_of, 1]
    offset = np.stack([local % sx, (local // sx) % sy, local // (sx * sy)], axis=1)
    cells = first[face_of] + offset
    dims = cells.max(axis=0) + 1
    key = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    order = np.argsort(key, kind="stable")
    key, face_of, cells = key[order], face_of[order], cells[order]
    # every pair within a cell: entry p pairs with the entries after it in its cell
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    ends = np.r_[starts[1:], len(key)]
    after = np.repeat(ends, ends - starts) - np.arange(len(key)) - 1
    a = np.repeat(np.arange(len(key)), after)
    b = a + 1 + (np.arange(len(a)) - np.repeat(np.cumsum(after) - after, after))
    i, j = face_of[a], face_of[b]
    overlap = np.all((low[i] <= high[j]) & (low[j] <= high[i]), axis=1)
    a, i, j = a[overlap], i[overlap], j[overlap]
    # a pair of boxes shares several cells: it is kept in one, the cell of the lowest corner
    # of the boxes' overlap (so no pair is listed twice)
    corner = np.floor((np.maximum(low[i], low[j]) - origin) / cell).astype(np.int64)
    own = np.all(corner == cells[a], axis=1)
    i, j = np.minimum(i[own], j[own]), np.maximum(i[own], j[own])
    shared = (faces[i][:, :, None] == faces[j][:, None, :]).any(axis=(1, 2))
    i, j = i[~shared], j[~shared]
    order = np.lexsort((j, i))
    return np.stack([i[order], j[order]], axis=1)


def _orient(a, b, c, d) -> np.ndarray:
    """Signed volume (times 6) of tetrahedra (a, b, c, d), each (..., 3)."""
    return np.einsum("...i,...i->...", np.cross(b - a, c - a), d - a)


def _segments_cross(p, q, triangle) -> np.ndarray:
    """(P,) whether segments p-q (P, 3) cross triangles (P, 3, 3): the end points strictly on
    opposite sides of the plane and the line through the triangle's inside (or an edge)."""
    a, b, c = triangle[:, 0], triangle[:, 1], triangle[:, 2]
    sides = _orient(a, b, c, p) * _orient(a, b, c, q) < 0
    u, v, w = _orient(p, q, a, b), _orient(p, q, b, c), _orient(p, q, c, a)
    inside = ((u >= 0) & (v >= 0) & (w >= 0)) | ((u <= 0) & (v <= 0) & (w <= 0))
    return sides & inside


def triangles_intersect(first, second) -> np.ndarray:
    """(P,) whether triangles first[k] and second[k] (each (P, 3, 3)) intersect: some edge of
    one crosses the other (general position; touching and coplanar overlap excluded)."""
    first = np.asarray(first, dtype=np.float64)
    second = np.asarray(second, dtype=np.float64)
    hit = np.zeros(len(first), dtype=bool)
    for one, other in ((first, second), (second, first)):
        for k in range(3):
            hit |= _segments_cross(one[:, k], one[:, (k + 1) % 3], other)
    return hit


def intersecting_pairs(vertices, faces) -> np.ndarray:
    """(P, 2) pairs i < j of faces that intersect and share no vertex, sorted."""
    vertices, faces = _check(vertices, faces)
    candidates = candidate_pairs(vertices, faces)
    # shift to the mesh's centre: signed volumes of small faces far from the origin lose
    # precision otherwise
    corners = vertices[faces] - vertices.mean(axis=0)
    found = []
    for start in range(0, len(candidates), PAIR_CHUNK):
        chunk = candidates[start : start + PAIR_CHUNK]
        hit = triangles_intersect(corners[chunk[:, 0]], corners[chunk[:, 1]])
        found.append(chunk[hit])
    return np.concatenate(found) if found else np.zeros((0, 2), dtype=np.int64)


def intersecting_faces(vertices, faces) -> np.ndarray:
    """(F,) bool: the faces that intersect some face they share no vertex with."""
    vertices, faces = _check(vertices, faces)
    mask = np.zeros(len(faces), dtype=bool)
    mask[intersecting_pairs(vertices, faces).ravel()] = True
    return mask


def self_intersection(vertices, faces) -> float:
    """The fraction of faces (0..1) that intersect a face they share no vertex with."""
    mask = intersecting_faces(vertices, faces)
    return float(mask.mean()) if len(mask) else 0.0


# -- posed bodies ----------------------------------------------------------------------------
#: two faces of a body whose centres lie at least this far apart on the rest body (metres)
#: belong to different parts of it: an arm against the chest, one thigh against the other, a
#: hand in the belly. Faces closer than that meet at the creases of bent joints, where linear
#: blend skinning folds the skin into itself.
PART_SEPARATION = 0.1
#: a joint whose winding number in the posed skin is at least this lies inside two layers of
#: it: inside its own limb and inside another part of the body (1 inside one layer)
THROUGH_WINDING = 1.5
#: anny's bones whose heads are not checked: small joints under the skin of fingers and toes
#: (the toes touch their neighbours even at rest, so their joints lie in two layers), the
#: eyes (inside the head, outside the skin)
UNCHECKED_BONES = ("finger", "toe", "metacarpal", "eye")


@dataclass(frozen=True)
class BodyIntersection:
    """How much of a posed body passes through itself.

    Attributes
    ----------
    total : the fraction of the skin's faces that intersect a skin face they share no vertex
        with (creases of bent joints included).
    parts : the fraction that intersect a skin face at least ``PART_SEPARATION`` away on the
        rest body: one part of the body against or through another.
    joints : the names of the checked joints (`checked_joints`) inside another part of the
        body: a joint through the body (empty: none).
    """

    total: float
    parts: float
    joints: tuple[str, ...] = ()


def skin_faces(faces) -> np.ndarray:
    """(F,) bool: the faces of the mesh's largest connected piece (faces joined by shared
    vertices). On anny's topology that is the skin; the eyes and the inside of the mouth are
    separate pieces inside it (the eyes cross the eyelids even at rest)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    faces = np.asarray(faces, dtype=np.int64)
    n = int(faces.max()) + 1 if faces.size else 0
    rows = np.repeat(faces[:, 0], 2)
    cols = faces[:, 1:].ravel()
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    counts = np.bincount(label[faces[:, 0]])
    return label[faces[:, 0]] == counts.argmax()


def winding_numbers(points, vertices, faces) -> np.ndarray:
    """(P,) the generalised winding number of each point (P, 3) in a closed triangle mesh:
    the solid angle its faces span seen from the point over 4 pi (Van Oosterom and Strackee's
    formula for each face). 1 inside one layer of an outward-facing surface, 0 outside, 2
    inside two overlapping layers (-1, -2 for inward-facing ones); 1/2 on the surface."""
    vertices, faces = _check(vertices, faces)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    corners = vertices[faces]
    out = np.empty(len(points))
    for k, point in enumerate(points):
        a, b, c = (corners[:, i] - point for i in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        dots = (
            la * lb * lc
            + np.einsum("ij,ij->i", a, b) * lc
            + np.einsum("ij,ij->i", b, c) * la
            + np.einsum("ij,ij->i", c, a) * lb
        )
        out[k] = 2.0 * np.arctan2(det, dots).sum() / (4.0 * np.pi)
    return out


def checked_joints(labels) -> np.ndarray:
    """(B,) bool: the bones of anny's rig (its labels) whose heads `body_self_intersection`
    checks: all but those named in ``UNCHECKED_BONES``."""
    return np.array([not str(x).lower().startswith(UNCHECKED_BONES) for x in labels])


def joints_through(posed, faces, joints, skin=None) -> np.ndarray:
    """(J,) bool: which joints (J, 3) of a posed body lie inside two layers of its skin (a
    `winding_numbers` magnitude of at least ``THROUGH_WINDING``): inside another part."""
    faces = np.asarray(faces)
    skin = skin_faces(faces) if skin is None else np.asarray(skin, dtype=bool)
    return np.abs(winding_numbers(joints, posed, faces[skin])) >= THROUGH_WINDING


def body_self_intersection(
    posed,
    rest,
    faces,
    joints=None,
    names=None,
    separation: float = PART_SEPARATION,
    skin=None,
) -> BodyIntersection:
    """The self-intersection of a posed body (V, 3) on its skin, `BodyIntersection`;
    ``rest`` (V, 3) is the same body at rest, which says which faces lie in different parts;
    ``joints`` (J, 3) are posed joint positions to check (`joints_through`), ``names`` theirs
    (default: their indices). ``skin`` is `skin_faces` (computed when None)."""
    posed, faces = _check(posed, faces)
    rest = np.asarray(rest, dtype=np.float64)
    if rest.shape != posed.shape:
        raise InvalidInputError(f"the rest body is {rest.shape}, the posed one {posed.shape}")
    skin = skin_faces(faces) if skin is None else np.asarray(skin, dtype=bool)
    index = np.flatnonzero(skin)
    pairs = intersecting_pairs(posed, faces[index])
    centres = rest[faces[index]].mean(axis=1)
    apart = np.linalg.norm(centres[pairs[:, 0]] - centres[pairs[:, 1]], axis=1) >= separation

    def fraction(chosen) -> float:
        mask = np.zeros(len(index), dtype=bool)
        mask[chosen.ravel()] = True
        return float(mask.mean()) if len(mask) else 0.0

    through: tuple[str, ...] = ()
    if joints is not None:
        joints = np.asarray(joints, dtype=np.float64).reshape(-1, 3)
        names = [str(i) for i in range(len(joints))] if names is None else list(names)
        inside = joints_through(posed, faces, joints, skin)
        through = tuple(name for name, x in zip(names, inside, strict=True) if x)
    return BodyIntersection(total=fraction(pairs), parts=fraction(pairs[apart]), joints=through)


def pose_self_intersections(
    prior, bodies, rotations, model=None, faces: bool = True
) -> list[BodyIntersection]:
    """`body_self_intersection` of each body (n, V, 3) (anny's topology, at rest) put in the
    pose of the same row of ``rotations`` (n, J, 3, 3) on the prior's skeleton, posed as
    `export.pose_bodies` poses them (anny's skinning), its `checked_joints` checked. With
    ``faces`` False only the joints are (``total`` and ``parts`` are NaN): about a third of
    the time (the face test dominates)."""
    from .export import pose_bodies

    posed = pose_bodies(prior, bodies, rotations, model=model)
    skin = skin_faces(prior.faces)
    out = []
    for i in range(len(posed.posed)):
        labels = posed.rigs[i].labels
        checked = checked_joints(labels)
        heads = posed.bone_poses[i][checked, :3, 3]
        names = [x for x, keep in zip(labels, checked, strict=True) if keep]
        if faces:
            out.append(
                body_self_intersection(
                    posed.posed[i], posed.rest[i], prior.faces, heads, names, skin=skin
                )
            )
        else:
            inside = joints_through(posed.posed[i], prior.faces, heads, skin)
            through = tuple(x for x, k in zip(names, inside, strict=True) if k)
            out.append(BodyIntersection(float("nan"), float("nan"), through))
    return out


def key_pose_check(prior, body, model=None):
    """A check of key poses for `motion.animate`: a function of poses (K, J, 3, 3) on the
    prior's skeleton returning (K,) bool, True where ``body`` (V, 3, at rest) put in the pose
    has no joint through another part of it (`BodyIntersection.joints` empty). anny's model
    is built once, when the check is made."""
    from .bodies import anny_model

    model = anny_model() if model is None else model
    body = np.asarray(body)

    def check(rotations) -> np.ndarray:
        rotations = np.asarray(rotations)
        bodies = np.repeat(body[None], len(rotations), axis=0)
        found = pose_self_intersections(prior, bodies, rotations, model=model, faces=False)
        return np.array([not r.joints for r in found], dtype=bool)

    return check
