"""Telling a map from its mirror image by the surfaces' orientation.

No intrinsic quantity (Laplacian eigenvectors, a learned metric of rotation-invariant inputs)
separates a bilaterally symmetric shape from its mirror image, so an intrinsic matcher returns
the true map or its left-right mirror image about equally often. The surfaces' orientation
does separate them, and one number measures it: place the target's triangles at the source
positions of their mapped corners and take the signed volume they enclose. For a map of one
closed surface onto another, that is the map's degree times the source's volume (the pulled
back integral of ``x dy dz``): +1 times for a map that keeps the orientation, -1 times for a
reflection. Noise in the map mostly cancels in the sum, and a map that folds or scrambles
the surface encloses little.

On FAUST (5,000 vertices, closed), refined maps close to the truth score about +0.8 to +0.9
and those close to its mirror image as much below 0; the coarse maps of the matcher's
hypothesis stage are too rough for a reliable sign, so ``match`` tests finished maps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.matching.quadrature import quadrature_subset
from shapemetric.mesh.validate import validate_shape


@dataclass(frozen=True)
class Surface:
    """A triangle mesh whose orientation a map is tested against.

    Attributes
    ----------
    vertices : (n, 3) float64
    faces : (F, 3) int64, wound consistently (either way round: the sign of the enclosed
        volume tells which).
    volume : float
        Signed volume enclosed (cubed length units), > 0 for outward-wound faces.
    """

    vertices: np.ndarray
    faces: np.ndarray
    volume: float

    @property
    def n(self) -> int:
        return len(self.vertices)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume enclosed by triangles (divergence theorem), measured from the vertices'
    centroid so that it does not lose digits far from the origin; exact for a closed mesh."""
    corners = vertices[faces] - vertices.mean(axis=0)
    triple = np.einsum("fi,fi->f", corners[:, 0], np.cross(corners[:, 1], corners[:, 2]))
    return float(triple.sum() / 6.0)


def surface(vertices, faces) -> Surface:
    """Check a triangle mesh (``validate_shape``: degenerate faces dropped, which enclose
    nothing) and measure its signed volume.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (F, 3) int
    """
    shape = validate_shape(vertices, faces)
    if shape.faces is None:
        raise InvalidInputError("an oriented surface needs (F, 3) triangle faces")
    vertices, faces = shape.vertices, shape.faces
    volume = signed_volume(vertices, faces)
    size = float(np.ptp(vertices, axis=0).max())
    if not abs(volume) > 1e-9 * size**3:  # flat or open-and-thin: no inside to point away from
        raise InvalidInputError("the surface encloses no volume: its orientation is undefined")
    return Surface(vertices, faces, volume)


def orientation_agreement(p2p: np.ndarray, source: Surface, target: Surface) -> float:
    """The map's signed mapped volume over the source's: +1 keeps orientation, -1 reflects.

    Parameters
    ----------
    p2p : (n_target,) int
        Source vertex of every target vertex.
    source, target : Surface

    Returns
    -------
    float
        ``V(source vertices[p2p] on target faces) / V(source)``, times the sign of the
        target's own volume (so the faces' winding of either mesh does not matter). Exactly
        +-1 for a bijection between the vertices of two closed meshes of the same
        connectivity; close to +-1 for a good map; near 0 for a map that scrambles.
    """
    p2p = np.asarray(p2p)
    if p2p.shape != (target.n,) or not np.issubdtype(p2p.dtype, np.integer):
        raise InvalidInputError("the map should hold one source vertex id per target vertex")
    if p2p.size and (p2p.min() < 0 or p2p.max() >= source.n):
        raise InvalidInputError(f"the map's source ids should lie in [0, {source.n})")
    mapped = signed_volume(source.vertices[p2p], target.faces)
    return float(mapped / source.volume * np.sign(target.volume))


def orientation_operators(shape: Surface, basis: np.ndarray, descriptors: np.ndarray):
    """(p, k, k) the orientation operators of ``p`` descriptors in a ``k``-function basis
    (Ren et al. 2018): operator ``f`` takes a function ``g`` to ``<n x grad f, grad g>``, the
    rate of change of ``g`` across the level lines of ``f``, turning one way round.

    A map that keeps the orientation commutes with these operators (``C O_s = O_t C``); its
    mirror image anti-commutes. Entry ``[f, i, j]`` is ``sum_F a_F phi_i(F) <n x grad f,
    grad phi_j>_F`` over faces ``F`` of area ``a_F``, with ``phi_i(F)`` the mean of
    ``phi_i`` at ``F``'s corners: areas and the two gradients cancel each other's units, so
    it does not change with the shape's scale; ``n`` points outward (the sign of the volume
    is taken out). On a mesh of more than ``QUADRATURE_LIMIT`` faces the sum runs over a
    seeded subset of them (``quadrature_subset``).

    The operators are linear in the descriptor's values at the vertices, so they are summed
    per vertex once (``OrientationTensor``, ``(t, k, k)``) and any number of descriptors
    then costs one product; above ``TENSOR_ENTRIES`` (vertices times ``k^2``) the faces are
    summed block by block for each descriptor instead (the same sums, in bounded memory).

    Parameters
    ----------
    shape : Surface
    basis : (n, k) float
        Functions on the vertices (a unit-area embedding's eigenvectors).
    descriptors : (n, p) float
    """
    return operators_in(shape, basis)(descriptors)


def operators_in(shape: Surface, basis: np.ndarray):
    """A callable ``(descriptors (n, p), k=None) -> (p, k, k)``: the ``orientation_operators``
    of any descriptors in the first ``k`` functions of ``basis`` (all when None), from one
    ``OrientationTensor`` when vertices times ``k^2`` is at most ``TENSOR_ENTRIES``, else from
    the face sums for each call."""
    if shape.n * basis.shape[1] ** 2 <= TENSOR_ENTRIES:
        return orientation_tensor(shape, basis).operators

    def by_faces(descriptors: np.ndarray, k: int | None = None) -> np.ndarray:
        return face_operators(shape, basis[:, : basis.shape[1] if k is None else k], descriptors)

    return by_faces


@dataclass(frozen=True)
class OrientationTensor:
    """The orientation operators of one shape summed per vertex: ``operators[f] = sign *
    sum_v f(v) values[v]`` over the vertices ``rows`` that the quadrature's faces touch.

    Attributes
    ----------
    rows : (t,) int64, vertex ids
    values : (t, k, k) float64
    sign : float, the sign of the shape's enclosed volume
    """

    rows: np.ndarray
    values: np.ndarray
    sign: float

    def operators(self, descriptors: np.ndarray, k: int | None = None) -> np.ndarray:
        """(p, k, k) ``orientation_operators`` of ``descriptors`` (n, p) in the first ``k``
        basis functions (all when None): the leading block of the full operators."""
        size = self.values.shape[1] if k is None else k
        block = self.values[:, :size, :size].reshape(len(self.rows), size * size)
        at = np.asarray(descriptors, dtype=np.float64)[self.rows]
        return self.sign * (at.T @ block).reshape(-1, size, size)


def orientation_tensor(shape: Surface, basis: np.ndarray) -> OrientationTensor:
    """The ``OrientationTensor`` of ``shape`` in ``basis`` (n, k): for each face corner
    ``(F, c)``, ``n x grad f`` on ``F`` is ``f(v_c) (n x s_c)``, ``s_c`` the corner's gradient
    spoke, so ``O_f[i, j] = sum_(F, c) f(v_c) w_F phi_i(F) <n x s_c, grad phi_j>_F``: the
    products of the last three factors are added up per vertex ``v_c``, as one small matrix
    product per vertex over its corners (memory: vertices x k^2, and twice vertices x
    valence x k)."""
    faces, spokes, unit, weight = _quadrature_faces(shape)
    k = basis.shape[1]
    rows, corner_rows = _touched(faces)
    at = basis[faces]  # (F, 3, k)
    gradients = np.einsum("fcd,fcj->fdj", spokes, at)  # grad phi_j on each face, (F, 3, k)
    weights = (weight / 2)[:, None] * at.mean(axis=1)  # w_F phi_i(F), (F, k)
    turned = np.cross(unit[:, None, :], spokes)  # n x s_c, (F, 3, 3)
    across = np.einsum("fcd,fdj->fcj", turned, gradients)  # <n x s_c, grad phi_j>, (F, 3, k)
    # each vertex's corners side by side (padded with zeros to the largest valence)
    corners = corner_rows.ravel()
    order = np.argsort(corners, kind="stable")
    counts = np.bincount(corners, minlength=len(rows))
    slot = np.arange(len(corners)) - np.repeat(np.cumsum(counts) - counts, counts)
    left = np.zeros((len(rows), counts.max(), k))
    right = np.zeros_like(left)
    left[corners[order], slot] = weights[order // 3]
    right[corners[order], slot] = across.reshape(-1, k)[order]
    values = np.matmul(left.transpose(0, 2, 1), right)  # (t, k, k)
    return OrientationTensor(rows, values, float(np.sign(shape.volume)))


def _quadrature_faces(shape: Surface):
    """(faces, spokes, unit normals, weights) of the faces the operators sum over: the
    non-degenerate faces, or their seeded ``quadrature_subset``; ``spokes[F, c]`` is the
    gradient of the hat function of corner ``c`` on ``F`` (``grad g = sum_c g_c spokes_c``)
    and the weight twice the face's area (or its share of the whole, when sampled)."""
    corners = shape.vertices[shape.faces]  # (F, 3, 3)
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    double_area = np.linalg.norm(normal, axis=1)
    keep = np.flatnonzero(double_area > 0)
    chosen, weight = quadrature_subset(double_area[keep])
    keep = keep[chosen]
    corners, normal, double_area = corners[keep], normal[keep], double_area[keep]
    unit = normal / double_area[:, None]
    # grad g on a face = sum over corners c of g_c (n x e_c) / (2 a), e_c the edge opposite c
    edges = np.stack([corners[:, (c + 2) % 3] - corners[:, (c + 1) % 3] for c in range(3)], 1)
    spokes = np.cross(unit[:, None, :], edges) / double_area[:, None, None]  # (F, 3, 3)
    return shape.faces[keep], spokes, unit, weight


def _touched(faces: np.ndarray):
    """(vertex ids the faces use, ascending; each corner's row among them, (F, 3))."""
    rows, corner_rows = np.unique(faces, return_inverse=True)
    return rows, corner_rows.reshape(faces.shape)


def face_operators(shape: Surface, basis: np.ndarray, descriptors: np.ndarray) -> np.ndarray:
    """``orientation_operators`` summed over the faces block by block, for each descriptor:
    memory bounded by ``BLOCK_ENTRIES`` whatever the mesh's size."""
    faces, spokes, unit, weight = _quadrature_faces(shape)
    k = basis.shape[1]
    operators = np.zeros((descriptors.shape[1], k * k))
    size = max(1, min(FACE_BLOCK, BLOCK_ENTRIES // max(1, descriptors.shape[1] * k)))
    for start in range(0, len(faces), size):  # bounded memory on large meshes
        block = slice(start, start + size)
        operators += _operator_block(
            faces[block], spokes[block], unit[block], weight[block], basis, descriptors
        )
    return np.sign(shape.volume) * operators.reshape(-1, k, k)


#: entries (vertices x functions^2) up to which the operators are summed per vertex
TENSOR_ENTRIES = 16 * 10**6
#: faces per block of ``orientation_operators`` at most
FACE_BLOCK = 32_768
#: entries of its largest temporary, faces x descriptors x functions (32 MB of float64)
BLOCK_ENTRIES = 4 * 10**6


def _operator_block(faces, spokes, unit, double_area, basis, descriptors) -> np.ndarray:
    """(p, k^2) the sums of ``orientation_operators`` over some of the faces; ``double_area``
    (F,): each face's weight, twice its area (or its share of the whole, when sampled)."""

    def gradient(values: np.ndarray) -> list[np.ndarray]:  # (n, q) -> 3 x (F, q)
        at = [values[faces[:, c]] for c in range(3)]
        return [sum(spokes[:, c, d, None] * at[c] for c in range(3)) for d in range(3)]

    gx, gy, gz = gradient(descriptors)
    nx, ny, nz = (unit[:, d, None] for d in range(3))
    turned = (ny * gz - nz * gy, nz * gx - nx * gz, nx * gy - ny * gx)  # n x grad f, (F, p)
    weights = (double_area / 2)[:, None] * basis[faces].mean(axis=1)  # (F, k)
    # operators[f, i, j] = sum_F weights[F, i] <n x grad f, grad phi_j>_F
    #                    = sum_(F, d) turned_d[F, f] (weights[F, i] grad_d phi_j[F]):
    # one product over faces and axes together, whose temporary (3 F, k^2) does not grow
    # with the number of descriptors
    n_faces, k = weights.shape
    paired = np.concatenate(
        [(weights[:, :, None] * g[:, None, :]).reshape(n_faces, k * k) for g in gradient(basis)]
    )
    return np.concatenate(turned).T @ paired  # (p, k^2): [f, i k + j]
