"""Matching two triangle meshes as a user gives them: any size, several pieces, any scale.

``match_meshes`` is the one call behind ``shapemetric match``:

1. **Pieces.** Each mesh is split into connected components (by shared vertices); the largest
   by area is matched and the result says so. Target vertices outside it (and vertices no
   face uses) take the map of the nearest matched vertex in space.
2. **Scale.** Each piece is scaled to unit area before its Laplacian is built, so two meshes
   of very different sizes match as well as two of one size.
3. **Size.** Up to ``LARGE_MESH`` vertices the embedding is the exact cotangent spectrum
   (``mesh_embedding``); above, a reduced basis of ``REDUCED_SAMPLES`` spread vertices
   (``reduced_mesh_embedding``), one row per vertex either way. The matcher then works on a
   spread sample and carries the map to every vertex through its functional map (the last
   step of ``correspond.match_details``).
4. **Orientation.** With ``oriented`` (the default) the meshes' orientation tells a map from
   its mirror image; a surface whose orientation is undefined (open and flat, or
   inconsistently wound) is one clear error, naming ``--intrinsic``.
5. **A learned metric.** With ``learned`` (``shapemetric.learned.load_model()``), each
   matched piece's learned embedding (eq. 4.2), rescaled to the piece's unit area, refines
   the final map beside the spectral one (``correspond.match_details``' step 8), or, with
   ``learned_only``, replaces it. ``second`` does the same for any other embedding.
6. **Descriptors.** By default each piece's point descriptors are its wave kernel signature
   beside those of the bundled descriptor network (``descriptor_net``: learned on FAUST's
   training shapes, it tells a body's front from its back where the signature cannot), and
   the network's descriptors refine the final map beside the spectral embedding
   (``descriptor_refine``); ``descriptors="wks"`` uses the signature alone, and a
   ``DescriptorNet`` of one's own may be given.
7. **Trust.** The map's trust in [0, 1] (``trust.map_trust``), from the map and the two
   pieces' embeddings alone, so that a failed map can be told without ground truth.
8. **A second route.** When the network's map has a trust below ``trust.WARN_BELOW`` (a map
   the user would be warned about), the same embeddings are matched again with the
   hypotheses drawn from the wave kernel signature alone (the network's descriptors still
   refine the final map), and the map of higher trust is kept (the result's notes say
   which); a map of good trust costs nothing more.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from shapemetric import cores
from shapemetric.errors import InvalidInputError
from shapemetric.matching.correspond import match_details
from shapemetric.matching.embedding import (
    DEFAULT_DIMENSION,
    LARGE_MESH,
    REDUCED_SAMPLES,
    ZOOMOUT_DIMENSION,
    Embedding,
    mesh_embedding,
    reduced_mesh_embedding,
)
from shapemetric.matching.joint import DEFAULT_WEIGHT
from shapemetric.matching.trust import WARN_BELOW, Trust, map_trust


@dataclass(frozen=True)
class MeshMatch:
    """A map between two meshes and how it was found.

    Attributes
    ----------
    map : (n_target,) int64
        Source vertex (0-based, of the input source mesh) of every input target vertex.
    orientation : str
        ``correspond.Correspondence.orientation``: "kept", "kept, mirror image undone",
        "not found" or "not tested".
    agreement : float or None
        Orientation agreement of the map on the matched pieces (+1 keeps, -1 reflects).
    m : int
        The spectral embedding size used.
    reduced : bool
        Whether either mesh was embedded through the reduced basis (more than
        ``LARGE_MESH`` vertices).
    notes : tuple of str
        What the user should know: a piece dropped, vertices no face uses.
    seconds : dict
        Wall seconds: ``embedding``, the matcher's stages, ``total``.
    trust : trust.Trust
        How far the map can be trusted, from the map and the shapes alone
        (``trust.map_trust``: ``trust.score`` in [0, 1], below ``trust.WARN_BELOW`` the map
        has probably failed).
    """

    map: np.ndarray
    orientation: str
    agreement: float | None
    m: int
    reduced: bool
    notes: tuple[str, ...]
    seconds: dict
    trust: Trust | None = None


def _largest_piece(vertices: np.ndarray, faces: np.ndarray):
    """(kept vertex ids, faces renumbered onto them, pieces) of the largest component by area."""
    n = len(vertices)
    edges = np.r_[faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]
    graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    used = np.zeros(n, dtype=bool)
    used[faces.ravel()] = True
    corners = vertices[faces]
    areas = 0.5 * np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )
    face_label = label[faces[:, 0]]
    piece_area = np.bincount(face_label, weights=areas, minlength=count)
    best = int(np.argmax(piece_area))
    keep = np.flatnonzero((label == best) & used)
    index = np.full(n, -1)
    index[keep] = np.arange(len(keep))
    pieces = len(np.unique(face_label))
    return keep, index[faces[face_label == best]], pieces, piece_area[best] / piece_area.sum()


def prepare_piece(vertices, faces, name: str):
    """(all vertices, kept vertex ids, the kept piece's vertices centred at unit area, its
    faces, notes for the user, its area in the units given) of one mesh (module notes, 1-2)."""
    from shapemetric.mesh.validate import validate_shape

    shape = validate_shape(vertices, faces)
    if shape.faces is None or len(shape.faces) == 0:
        raise InvalidInputError(f"the {name} mesh has no triangle faces to match")
    keep, piece_faces, pieces, fraction = _largest_piece(shape.vertices, shape.faces)
    notes = []
    if pieces > 1:
        notes.append(
            f"{name}: {pieces} separate pieces; matched the largest ({len(keep)} of "
            f"{len(shape.vertices)} vertices, {100 * fraction:.0f} % of the area)"
        )
    elif len(keep) < len(shape.vertices):
        notes.append(f"{name}: {len(shape.vertices) - len(keep)} vertices are used by no face")
    points = shape.vertices[keep]
    corners = points[piece_faces]
    area = (
        0.5
        * np.linalg.norm(
            np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
        ).sum()
    )
    points = (points - points.mean(axis=0)) / np.sqrt(area)  # unit area
    return shape.vertices, keep, points, piece_faces, notes, area


def _at_unit_area(embedding: Embedding, area: float, n: int, name: str) -> Embedding:
    """A piece's second embedding (orthonormal in its vertex areas, in the units given) for
    the piece scaled to unit area, where the spectral embedding lives."""
    if not isinstance(embedding, Embedding) or embedding.n != n:
        raise InvalidInputError(f"the second {name} embedding should be an Embedding of {n} rows")
    return Embedding(
        embedding.basis * np.sqrt(area), embedding.eigenvalues * area, embedding.mass / area
    )


def match_meshes(
    source_vertices,
    source_faces,
    target_vertices,
    target_faces,
    *,
    m: int = ZOOMOUT_DIMENSION,
    oriented: bool = True,
    large: int = LARGE_MESH,
    progress: bool = False,
    learned=None,
    learned_only: bool = False,
    learned_m: int | None = None,
    theta: float | None = None,
    memory_limit: float | None = None,
    second=None,
    second_weight: float = DEFAULT_WEIGHT,
    descriptors="learned",
) -> MeshMatch:
    """For each target vertex, the source vertex it corresponds to (module notes).

    Parameters
    ----------
    source_vertices, target_vertices : (n, 3) float
        Any units; the two meshes need not share a scale.
    source_faces, target_faces : (F, 3) int
    m : int
        Spectral embedding size (ZoomOut's final size).
    oriented : bool
        Tell maps from their mirror images by the surfaces' orientation.
    large : int
        Vertices above which a mesh is embedded through the reduced basis.
    progress : bool
        Show the stages on stderr (a bar on a terminal).
    learned : LearnedMetric, optional
        A learned metric (``shapemetric.learned.load_model``; anything with its
        ``embedder(m, theta, memory_limit)``): its embeddings refine the map beside the
        spectral ones with weight ``second_weight``.
    learned_only : bool
        Match in the learned embeddings alone (needs ``learned``).
    learned_m : int, optional
        The learned embeddings' size (default: ``embedding.DEFAULT_DIMENSION``).
    theta : float in [0, 1], optional
        The learned affinity's weight (default: the learned package's, alone or beside).
    memory_limit : float, optional
        Megabytes the learned embeddings may hold; more is refused before any work.
    second : callable, optional
        ``second(vertices, faces) -> Embedding``: a second embedding of a matched piece (its
        vertices in the units given, its faces renumbered onto them), orthonormal in the
        piece's vertex areas (``learned.embedding.learned_embedding``'s). The final map is
        refined in both (module notes, step 5).
    second_weight : float >= 0
        The second embedding's weight (``joint.joint_refine``).
    descriptors : "learned", "wks" or DescriptorNet
        The point descriptors of the hypotheses and of the choice between final maps (module
        notes, step 6); ignored with ``learned_only``.

    Returns
    -------
    MeshMatch
    """
    from shapemetric.matching.orientation import surface
    from shapemetric.progress import progress_bar

    network = _descriptor_network(descriptors)
    if not 0.0 <= second_weight < float("inf"):
        raise InvalidInputError(f"the learned weight should be a number >= 0, is {second_weight}")
    if learned is None and (learned_only or theta is not None or memory_limit is not None):
        raise InvalidInputError("learned_only, theta and memory_limit need a learned metric")
    if learned is not None and second is not None:
        raise InvalidInputError("give a learned metric or a second embedding, not both")
    started = time.perf_counter()
    prepared = [
        prepare_piece(source_vertices, source_faces, "source"),
        prepare_piece(target_vertices, target_faces, "target"),
    ]
    notes = [note for p in prepared for note in p[4]]
    reduced = any(len(p[1]) > large for p in prepared)
    needed = (learned_m or DEFAULT_DIMENSION) if learned_only else m
    for _, keep, _, _, _, _ in prepared:
        if len(keep) < needed + 2:
            raise InvalidInputError(
                f"a mesh of {len(keep)} vertices is too small for {needed} eigenvectors"
            )

    if learned is not None:
        embedder = learned.embedder(m=learned_m, theta=theta, memory_limit=memory_limit)
        learned_notes = [
            note
            for (_, keep, *_), name in zip(prepared, ("source", "target"), strict=True)
            if (note := embedder.note(name, len(keep))) is not None
        ]
        notes += learned_notes
        reduced = reduced or bool(learned_notes)

        def second(vertices, faces):
            return embedder(vertices, faces, alone=learned_only)

    learned_pieces = []
    if second is not None:  # the long part when learned (minutes for large meshes): first
        with progress_bar(2, "learned embeddings", progress, unit="shape") as bar:
            for vertices, keep, _, faces, _, _ in prepared:
                learned_pieces.append(second(vertices[keep], faces))
                bar.update(1)
        learned_pieces = [
            _at_unit_area(found, area, len(keep), name)
            for found, (_, keep, _, _, _, area), name in zip(
                learned_pieces, prepared, ("source", "target"), strict=True
            )
        ]

    def embed(piece) -> tuple[Embedding, tuple | None]:
        """A piece's spectral embedding, and its network descriptors when there is a network
        (computed where the embedding is: on the second core for one of the two)."""
        _, keep, points, faces, _, _ = piece
        if len(keep) > large:
            found = reduced_mesh_embedding(points, faces, m, REDUCED_SAMPLES)
        else:
            found = mesh_embedding(points, faces, m=m)
        if network is None:
            return found, None
        return found, network_descriptors(network, found)

    options = {}
    if learned_pieces and not learned_only:
        options.update(
            source_extra=learned_pieces[0],
            target_extra=learned_pieces[1],
            extra_weight=second_weight,
        )
    with (
        cores.small_products(),  # small products: threads only spin
        progress_bar(4, "matching", progress, unit="stage") as bar,
    ):
        if learned_only:
            embeddings = learned_pieces
        else:  # the two meshes at once, on two cores when the caller allows them
            embedded_pieces = cores.both(lambda: embed(prepared[0]), lambda: embed(prepared[1]))
            embeddings = [found for found, _ in embedded_pieces]
        bar.update(2)
        if network is not None and not learned_only:
            (paired_s, features_s), (paired_t, features_t) = (
                descriptors for _, descriptors in embedded_pieces
            )
            options.update(
                source_descriptors=paired_s,
                target_descriptors=paired_t,
                source_features=features_s,
                target_features=features_t,
            )
        embedded = time.perf_counter()
        if oriented:
            for key, (_, _, points, faces, _, _), name in zip(
                ("source_surface", "target_surface"), prepared, ("source", "target"), strict=True
            ):
                try:
                    options[key] = surface(points, faces)
                except InvalidInputError as error:
                    raise InvalidInputError(
                        f"the {name} mesh: {error} (match with --intrinsic)"
                    ) from None
        found = match_details(*embeddings, intrinsic=not oriented, **options)
        trusted = map_trust(*embeddings, found.map, found.agreement)
        if network is not None and not learned_pieces and trusted.score < WARN_BELOW:
            found, trusted, note = _second_route(embeddings, oriented, options, found, trusted)
            notes.append(note)
        bar.update(2)
    if found.swapped:
        notes.append(
            f"{found.swapped} part{'s' if found.swapped > 1 else ''} matched onto a "
            "mirror twin (a limb onto the other side's) sent back through the source's "
            "reflection"
        )
    (source_all, source_keep, *_), (target_all, target_keep, *_) = prepared
    full = np.empty(len(target_all), dtype=np.int64)
    full[target_keep] = source_keep[found.map]
    rest = np.setdiff1d(np.arange(len(target_all)), target_keep)
    if rest.size:
        from scipy.spatial import cKDTree

        nearest = cKDTree(target_all[target_keep]).query(target_all[rest])[1]
        full[rest] = full[target_keep[nearest]]
    seconds = {
        "embedding": embedded - started,
        **found.seconds,
        "total": time.perf_counter() - started,
    }
    size = learned_pieces[0].m if learned_only else m
    return MeshMatch(
        full, found.orientation, found.agreement, size, reduced, tuple(notes), seconds, trusted
    )


#: the options that give ``match_details`` the network's descriptors for its hypotheses (its
#: ``source_features``, ``target_features`` refine the final map)
HYPOTHESIS_OPTIONS = ("source_descriptors", "target_descriptors")


def _second_route(embeddings, oriented: bool, options: dict, found, trusted: Trust):
    """(found, trust, note): the pair matched again with hypotheses from the wave kernel
    signature alone (``options`` without ``HYPOTHESIS_OPTIONS``; the refinement kept), and the
    map of the higher trust."""
    start = time.perf_counter()
    plain = {key: value for key, value in options.items() if key not in HYPOTHESIS_OPTIONS}
    other = match_details(*embeddings, intrinsic=not oriented, **plain)
    other_trust = map_trust(*embeddings, other.map, other.agreement)
    seconds = {"second route": time.perf_counter() - start}
    if other_trust.score > trusted.score:
        note = (
            f"the map from the descriptor network's hypotheses had trust {trusted.score:.2f}; "
            f"the one from the wave kernel signature's (trust {other_trust.score:.2f}) was kept"
        )
        return replace(other, seconds={**found.seconds, **seconds}), other_trust, note
    note = (
        f"the map has trust {trusted.score:.2f}; hypotheses from the wave kernel signature "
        f"alone gave no better (trust {other_trust.score:.2f})"
    )
    return replace(found, seconds={**found.seconds, **seconds}), trusted, note


def _descriptor_network(descriptors):
    """The ``DescriptorNet`` that ``descriptors`` names, or None for the wave kernel
    signature."""
    from shapemetric.matching.descriptor_net import DescriptorNet, bundled_descriptor_net

    if isinstance(descriptors, DescriptorNet):
        return descriptors
    if descriptors == "wks":
        return None
    if descriptors == "learned":
        return bundled_descriptor_net()
    raise InvalidInputError(
        f"descriptors should be 'learned', 'wks' or a DescriptorNet, not {descriptors!r}"
    )


def network_descriptors(network, embedding: Embedding) -> tuple[np.ndarray, np.ndarray]:
    """A piece's descriptors from its embedding (any scale): its (n, INPUT_ENERGIES +
    network.dimension) paired descriptors and the network's (n, network.dimension) unit
    descriptors. The paired ones are the wave kernel signature beside the network's, scaled
    so that each column of either has about the same norm (``descriptor_net.paired_scale``)."""
    from shapemetric.matching.descriptor_net import descriptor_inputs, paired_scale

    unit, signature = descriptor_inputs(embedding)
    features = network(unit, signature)
    return np.concatenate([signature, paired_scale(network) * features], axis=1), features


#: shapes whose trust parts (piece, embedding, surface) are kept, by content
_TRUST_PARTS: dict = {}
TRUST_CACHE_SIZE = 32


def _trust_parts(vertices, faces, name: str):
    """(prepared piece, its embedding at ``trust.TRUST_SIZE``, its surface or None) of a mesh,
    computed once per content (scoring many maps on the same shapes embeds each once)."""
    import hashlib

    from shapemetric.matching.orientation import surface
    from shapemetric.matching.trust import TRUST_SIZE

    vertices, faces = np.asarray(vertices), np.asarray(faces)
    key = (name, hashlib.sha256(vertices.tobytes() + faces.tobytes()).hexdigest())
    if key not in _TRUST_PARTS:
        prepared = prepare_piece(vertices, faces, name)
        _, keep, points, piece_faces, _, _ = prepared
        embedding = mesh_embedding(points, piece_faces, m=min(TRUST_SIZE, len(keep) - 2))
        try:
            oriented = surface(points, piece_faces)
        except InvalidInputError:  # an open, flat or inconsistently wound surface
            oriented = None
        _TRUST_PARTS[key] = (prepared, embedding, oriented)
        while len(_TRUST_PARTS) > TRUST_CACHE_SIZE:
            _TRUST_PARTS.pop(next(iter(_TRUST_PARTS)))
    return _TRUST_PARTS[key]


def mesh_map_trust(source_vertices, source_faces, target_vertices, target_faces, p2p) -> Trust:
    """The trust of any map between two meshes (``trust.map_trust``), however it was found:
    ``p2p`` (n_target,) gives the source vertex of every target vertex, as ``MeshMatch.map``.

    Measured on the largest piece of each mesh, scaled to unit area, as ``match_meshes`` does;
    target vertices mapped outside the source's piece are taken to its nearest vertex.
    """
    from scipy.spatial import cKDTree

    from shapemetric.matching.orientation import orientation_agreement

    source, source_embedding, source_surface = _trust_parts(source_vertices, source_faces, "source")
    target, target_embedding, target_surface = _trust_parts(target_vertices, target_faces, "target")
    p2p = np.asarray(p2p)
    n_source, n_target = len(source[0]), len(target[0])
    if p2p.shape != (n_target,) or not np.issubdtype(p2p.dtype, np.integer):
        raise InvalidInputError(f"the map should be {n_target} integer source vertex ids")
    if p2p.size and (p2p.min() < 0 or p2p.max() >= n_source):
        raise InvalidInputError(f"the map names vertices outside the source's 0-{n_source - 1}")
    all_s, keep_s = source[0], source[1]
    keep_t = target[1]
    index = np.full(n_source, -1)
    index[keep_s] = np.arange(len(keep_s))
    piece_map = index[p2p[keep_t]]
    outside = piece_map < 0
    if outside.any():
        piece_map[outside] = cKDTree(all_s[keep_s]).query(all_s[p2p[keep_t][outside]])[1]
    agreement = None
    if source_surface is not None and target_surface is not None:
        agreement = orientation_agreement(piece_map, source_surface, target_surface)
    return map_trust(source_embedding, target_embedding, piece_map, agreement)
