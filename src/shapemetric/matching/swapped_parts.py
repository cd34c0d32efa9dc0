"""Limbs matched onto their mirror twins, found by the seams they leave and swapped back.

A bilaterally symmetric body has two of each limb, and an intrinsic matcher can send one
forearm (or a whole arm) onto the other side's while the rest of the body is right: the
map's large-scale orientation is kept, so the orientation test of ``correspond`` (step 4)
does not see it, and the spectral refinement keeps it (a functional map of 120
eigenfunctions can express the swap). On FAUST's test shapes such swaps were the whole of
the matcher's failed maps: both forearms of one person, exchanged.

Such a part leaves a **seam**: target edges whose two ends land far apart on the source (at
the elbow, one end on the left arm, the other on the right). Cut at those edges, the target
falls apart into the body and the swapped parts; each part that is not the largest is
offered its mirror image through the source's own reflection (``correspond``'s self-map that
reverses the orientation), and the swap is kept when it brings the two sides of the part's
rim closer together on the source (the summed landing distance over the rim's edges) without
lowering the map's orientation agreement by more than ``AGREEMENT_LOSS`` (a part that was
right, beside a wrong neighbour, would be turned inside out by the swap, which lowers the
mapped volume: closing its rim that way is refused). The parts are offered again after each
kept swap, since where two parts were exchanged, one swap may pay only once the other is
made. Inside the part the reflection, found at a coarse size, is rougher than the map was;
the refinement that follows pulls the swapped part onto the source's surface detail. A map
without seams is returned unchanged.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from shapemetric.matching.functional_maps import nearest_rows
from shapemetric.matching.orientation import Surface, orientation_agreement
from shapemetric.matching.zoomout import fit_map
from shapemetric.mesh.area import surface_area

#: a target edge is a seam when its ends land farther apart on the source than this, in
#: units of the source's sqrt(area) (a FAUST edge is about 0.01 of it)
SEAM_JUMP = 0.1
#: parts smaller than this fraction of the target's vertices are left alone (a fingertip)
SMALLEST_PART = 0.01
#: the most a kept swap may lower the map's orientation agreement: sending a part that was
#: right through the reflection turns it inside out, which lowers the agreement by about
#: twice the part's share of the enclosed volume, while a right swap moves it by little
#: (by at most 0.002 down on the FAUST training pairs: the reflection is rough inside the part)
AGREEMENT_LOSS = 0.1


def edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) int64 the unique edges of (F, 3) triangles, each as (lower id, higher id)."""
    pairs = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(pairs, axis=1), axis=0)


def _landing_lengths(p2p, source_vertices, target_edges) -> np.ndarray:
    """(E,) straight-line source distance between where each target edge's ends land."""
    ends = source_vertices[p2p[target_edges]]
    return np.linalg.norm(ends[:, 0] - ends[:, 1], axis=1)


def seams(p2p: np.ndarray, source_vertices: np.ndarray, scale: float, target_edges) -> np.ndarray:
    """(E,) bool: the target edges whose ends land more than ``SEAM_JUMP * scale`` apart on
    the source (straight-line distance, a lower bound of the geodesic one)."""
    return _landing_lengths(p2p, source_vertices, target_edges) > SEAM_JUMP * scale


def stretch(p2p: np.ndarray, source_vertices: np.ndarray, target_edges: np.ndarray) -> float:
    """The summed source distance (straight line) between the landing points of the ends of
    the given target edges: small where the map is continuous, large across a seam."""
    return float(_landing_lengths(p2p, source_vertices, target_edges).sum())


def cut_parts(p2p, source_vertices, scale, target_edges, n_target) -> list[np.ndarray]:
    """The target's parts when cut at the map's seams, but for the largest, largest first
    and none below ``SMALLEST_PART`` of the vertices: a list of vertex id arrays."""
    kept = target_edges[~seams(p2p, source_vertices, scale, target_edges)]
    graph = sp.csr_matrix(
        (np.ones(len(kept)), (kept[:, 0], kept[:, 1])), shape=(n_target, n_target)
    )
    _, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    order = np.argsort(-sizes, kind="stable")[1:]
    return [
        np.flatnonzero(labels == label)
        for label in order
        if sizes[label] >= SMALLEST_PART * n_target
    ]


def mend_swapped_parts(
    p2p: np.ndarray, source: Surface, target: Surface, reflection
) -> tuple[np.ndarray, int]:
    """(map, parts swapped back): ``p2p`` with each part cut off by seams sent through the
    source's own reflection where that closes its rim and does not turn the part inside out
    (module notes).

    Parameters
    ----------
    p2p : (n_target,) int, a source vertex per target vertex.
    source, target : orientation.Surface
    reflection : callable () -> (n_source,) int or None
        The source's mirror self-map on every vertex, asked for only when there are parts.
    """
    p2p = np.asarray(p2p, dtype=np.int64)
    n_target = len(p2p)
    target_edges = edges(np.asarray(target.faces))
    scale = float(np.sqrt(surface_area(source.vertices, source.faces)))
    parts = cut_parts(p2p, source.vertices, scale, target_edges, n_target)
    if not parts:
        return p2p, 0
    own = reflection()
    if own is None:
        return p2p, 0
    agreement = orientation_agreement(p2p, source, target)
    waiting = list(range(len(parts)))  # a swap may pay only once another part is swapped
    changed = True
    while changed:
        changed = False
        for index in list(waiting):
            part = parts[index]
            rim = target_edges[np.isin(target_edges, part).sum(axis=1) == 1]
            candidate = p2p.copy()
            candidate[part] = own[p2p[part]]
            closer = stretch(candidate, source.vertices, rim) < stretch(p2p, source.vertices, rim)
            kept = orientation_agreement(candidate, source, target) if closer else -np.inf
            if closer and kept >= agreement - AGREEMENT_LOSS:
                p2p, agreement, changed = candidate, kept, True
                waiting.remove(index)
    return p2p, len(parts) - len(waiting)


def send_back_swapped_parts(
    source, target, p2p, source_surface, target_surface, reflection, smooth: int | None
) -> tuple[np.ndarray, int]:
    """(map, parts swapped back): ``mend_swapped_parts`` inside the matcher.

    Parameters
    ----------
    source, target : Embedding, at unit area (``correspond``'s).
    p2p : (n_target,) int
    source_surface, target_surface : orientation.Surface
    reflection : callable () -> (sampled reflection or None, sample ids, size k)
        The source's own reflection on its sample (``reflection.self_reflection``'s loose
        one), carried here to every vertex through its functional map of size ``k``.
    smooth : int or None
        After a swap, one ZoomOut step at this size (when no refinement follows), or none.
    """

    def everywhere():
        own, columns, k = reflection()
        if own is None:
            return None
        C = fit_map(source, source, own[columns], columns, k)
        return nearest_rows(source, C, source.basis[:, :k])[1]

    p2p, swapped = mend_swapped_parts(p2p, source_surface, target_surface, everywhere)
    if swapped and smooth is not None:
        C = fit_map(source, target, p2p, np.arange(target.n), smooth)
        p2p = nearest_rows(source, C, target.basis[:, :smooth])[1]
    return p2p, swapped
