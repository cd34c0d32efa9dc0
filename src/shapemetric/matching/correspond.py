"""Dense correspondences between two embedded shapes: sign hypotheses + ZoomOut.

``match(source, target)`` returns, for every target vertex, a source vertex. Eigenvectors are
defined only up to sign (and up to a rotation inside repeated eigenvalues), and two shapes may
order close eigenvalues differently, so no vertex is matched by comparing raw eigenvector
values. Instead, with a functional map ``C`` (k x k, source coefficients to target
coefficients; Ovsjanikov et al. 2012), on embeddings rescaled to unit area (so the shapes'
sizes do not matter) and on a **sample**: ``samples`` (1,000) source vertices in
farthest-point order and half as many target vertices (``embedding.spread_sample``):

1. **Hypotheses.** Each of the ``2^k0`` sign patterns of the first ``k0`` eigenvectors
   (``C = diag(+-1)``; default ``k0 = 4``: 16 hypotheses); a map from paired descriptors
   (``functional_map``; by default each shape's wave kernel signature, Aubry et al. 2011);
   and an initial point map where one is given. Sign patterns cannot express eigenvectors
   that mix inside a repeated eigenvalue; the descriptor map can. When both surfaces are
   given, two more descriptor maps (sizes ``ORIENTED_SIZES``) are fitted with the
   orientation term of Ren et al. 2018 (``orientation.orientation_operators``): they keep
   the orientation from the start.
2. **ZoomOut** (Melzi et al. 2019) from each hypothesis: point map from ``C`` (each target
   vertex to the source vertex whose embedding, mapped by ``C^T``, is nearest), then
   ``C = Phi_t^T B_t Phi_s[map]`` one step larger, up to ``k_select`` (12).
3. **Selection.** The hypothesis whose refined map is closest to an isometry: align the
   embeddings by the nearest orthogonal matrix to the map's functional map (the thesis'
   view: a non-rigid deformation becomes a rigid motion in embedding space) and take the
   smallest area-weighted mean squared nearest-neighbour distance (the *rigid residual*).
4. **Orientation** (when both surfaces are given). An intrinsic map may be the mirror image
   of the truth, or, on FAUST, reflected front to back in parts: both reverse the surfaces'
   orientation (``orientation.orientation_agreement`` < 0) and can fit the embeddings as
   well as the truth. So more candidates are finished by ZoomOut to ``k_orient`` (30) on the
   sample: the ``ORIENTATION_TRIES`` best hypotheses, the oriented descriptor maps, the best
   one with each of its first ``k_select`` source eigenvectors negated in turn, and every
   clear mirror image composed with the source's own reflection (a self-map found the same
   way, ``reflection.self_reflection``, accepted only when its rigid residual is below
   ``reflection.REFLECTION_RESIDUAL``). Each is carried to every target vertex through its
   functional map for the test. Of those that keep the orientation (agreement >
   ``KEEPS_ORIENTATION``) and whose rigid residual is at most ``RESIDUAL_RATIO`` times the
   smallest, the one chosen has the least product of two failures: to keep the areas of the
   sample's cells, and to commute with the orientation operators (``Stages.commutator``).
   The second tells the truth from a map turned front to back, which keeps the orientation
   and fits the embeddings as well. The intrinsic choice is returned if none qualifies
   (verdict "not found").
5. **Completion.** ZoomOut of the chosen map to ``k_final`` (all the eigenfunctions given,
   120 from ``meshes.match_meshes``) by ``zoomout.COMPLETION_STEP`` on a sample twice as
   large; the functional map then carries it to every vertex, followed by ``FULL_ROUNDS``
   ZoomOut steps on all vertices (none above ``functional_maps.EXACT_PAIRS`` vertex pairs,
   where one carrying step is already the largest cost; none with refinement descriptors,
   whose refinement takes their place).
   With both surfaces, a second final map comes from one descriptor map of size 35 refined
   by ZoomOut from its own size (``descriptor_map``: at the small sizes above, a body's front
   and back look alike); it replaces the first when it keeps the orientation and carries the
   descriptors better (``descriptor_map.disagreement``).
6. **Swapped parts** (when both surfaces are given): a limb matched onto its mirror twin
   while the rest of the body is right leaves a seam of target edges whose ends land far
   apart; each part cut off by seams is sent through the source's own reflection when that
   brings the two sides of its rim together (``swapped_parts``).
7. **Descriptor refinement** (with ``source_features``, ``target_features``: a descriptor
   network's unit descriptors): the final map is refined in the spectral embedding beside
   the descriptors (``descriptor_refine``), which pull each point onto its like where the
   two shapes are not isometric (not above ``functional_maps.EXACT_PAIRS`` vertex pairs).
8. **Second embeddings** (when given): the final map is refined in the stacked space of both
   pairs of embeddings (``joint.joint_refine``), as the thesis adds its saliency-induced
   embeddings to the spectral ones (§4.4.5).

All stages run with one BLAS thread (small products), but for the searches over every
vertex at the final size, which take the caller's threads (``cores``). When the caller allows
two cores, a second process takes one shape's own parts (spread sample, descriptors,
orientation operators), then the source's own reflection while the hypotheses are refined,
then half the orientation candidates, then the descriptor map's final map while the first is
completed (``benchmarks/matching_peers.py`` for the times); the
result is the same on one core. The matcher sees only arrays (``Embedding``: eigenvectors,
eigenvalues, inner product; and optionally the two triangle meshes, for step 4), so the
spectral baseline and a learned metric's embeddings go through the same code.
"""

from __future__ import annotations

import contextlib
import itertools
import time
from dataclasses import dataclass

import numpy as np

from shapemetric import cores
from shapemetric.errors import InvalidInputError
from shapemetric.matching.descriptor_map import (
    DESCRIPTOR_MAP_SIZE,
    DESCRIPTOR_MAP_STEP,
    descriptor_map,
    disagreement,
    shape_operators,
)
from shapemetric.matching.descriptor_refine import descriptor_refine
from shapemetric.matching.embedding import Embedding, spread_sample
from shapemetric.matching.functional_maps import (
    DEFAULT_COMMUTATIVITY,
    EXACT_PAIRS,
    functional_map,
    nearest_rows,
)
from shapemetric.matching.joint import DEFAULT_WEIGHT, check_second, joint_refine
from shapemetric.matching.orientation import (
    Surface,
    operators_in,
    orientation_agreement,
    surface,
)
from shapemetric.matching.reflection import self_reflection
from shapemetric.matching.swapped_parts import send_back_swapped_parts
from shapemetric.matching.zoomout import (
    Stages,
    even_sample,
    fit_map,
    rigid_residual,
    zoomout_sampled,
)

#: eigenvectors whose signs are searched (2^k hypotheses)
DEFAULT_SIGN_SEARCH = 4
#: embedding size at which the hypotheses are compared
DEFAULT_SELECT_SIZE = 12
#: size at which candidate maps are finished and their orientation tested
DEFAULT_ORIENT_SIZE = 30
#: ZoomOut's size increment
DEFAULT_STEP = 2
#: source vertices ZoomOut matches onto before its last step (half as many target vertices)
SAMPLE = 1000
#: a candidate that keeps the orientation is chosen only if its rigid residual is at most this
#: times the smallest of all candidates (on FAUST the truth and its mirror image differ by up
#: to 2.2 times either way; other candidates of a shape without symmetry, far more)
RESIDUAL_RATIO = 3.0
#: residual below which two maps count as equally good (an exact isometry and its mirror
#: image score 0 to rounding; FAUST pairs 1 and more)
RESIDUAL_FLOOR = 0.01
#: sizes of the descriptor maps fitted with the orientation term (Ren et al. 2018), and its
#: weight (``functional_map``): chosen on 6 FAUST training pairs, where of sizes 10 and 20
#: and weights 0, 1, 10 and 100 no one setting found every pair, and these two together did
#: (``docs/decisions/oriented-maps.md``)
ORIENTED_SIZES = (10, 20)
ORIENTED_WEIGHT = 10.0
#: descriptors (evenly spaced WKS energies) in the oriented maps: 20 match 40 training pairs
#: as all 100 do, in a fifth of the time
ORIENTED_DESCRIPTORS = 20
#: functional map size of a descriptor-based hypothesis
DEFAULT_DESCRIPTOR_SIZE = 10
#: energies of the wave kernel signature
DEFAULT_ENERGIES = 100
#: WKS bandwidth in units of the energy step (Aubry et al. 2011 use 7)
WKS_VARIANCE = 7.0
#: best hypotheses refined to the end when the surfaces' orientation is tested
ORIENTATION_TRIES = 4
#: orientation agreement above which a map counts as keeping the orientation (good maps
#: score about 0.8 to 0.9 on FAUST, their mirror images as much below 0)
KEEPS_ORIENTATION = 0.5


def _embedding(value, name: str) -> Embedding:
    if isinstance(value, Embedding):
        basis = value.basis
    else:
        basis = np.asarray(value, dtype=np.float64)
    if basis.ndim != 2 or basis.shape[1] < 1 or basis.shape[0] < 2:
        raise InvalidInputError(f"the {name} embedding should have shape (n, m), is {basis.shape}")
    if not np.all(np.isfinite(basis)):
        raise InvalidInputError(f"the {name} embedding has NaN or inf values")
    if isinstance(value, Embedding):
        if np.shape(value.mass) != (value.n,) or np.shape(value.eigenvalues) != (value.m,):
            raise InvalidInputError(
                f"the {name} embedding's mass or eigenvalues do not fit its {basis.shape} basis"
            )
        return value
    n = basis.shape[0]  # Euclidean-orthonormal columns, no eigenvalues
    return Embedding(basis * np.sqrt(n), np.full(basis.shape[1], np.nan), np.ones(n) / n)


def wave_kernel_signature(embedding: Embedding, n_energies: int = DEFAULT_ENERGIES) -> np.ndarray:
    """WKS (Aubry et al. 2011) from an embedding's eigenpairs; (n, n_energies) float.

    Energies are log-eigenvalues spread over the shape's own range, so the descriptor does not
    change with the shape's scale. Each column is scaled to unit norm in the embedding's inner
    product. Sign-free: it uses squared eigenvectors only.
    """
    values = np.asarray(embedding.eigenvalues, dtype=np.float64)
    if not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise InvalidInputError("the wave kernel signature needs positive eigenvalues")
    log_values = np.log(values)
    low, high = log_values.min(), log_values.max()
    if embedding.m < 2 or high - low < 1e-12:
        raise InvalidInputError("the wave kernel signature needs two or more distinct eigenvalues")
    sigma = WKS_VARIANCE * (high - low) / n_energies
    energies = np.linspace(low + 2 * sigma, high - 2 * sigma, n_energies)
    if energies[0] > energies[-1]:  # few, close eigenvalues: use their whole range
        energies = np.linspace(low, high, n_energies)
    weights = np.exp(-((energies[:, None] - log_values[None, :]) ** 2) / (2 * sigma**2))
    signature = (embedding.basis**2) @ weights.T / weights.sum(axis=1)
    norms = np.sqrt(embedding.mass @ signature**2)
    return signature / np.where(norms > 0, norms, 1.0)


def _has_spectrum(embedding: Embedding) -> bool:
    values = embedding.eigenvalues
    return bool(
        embedding.m >= 2 and np.all(np.isfinite(values)) and np.all(values > 0) and np.ptp(values)
    )


def _check_map(p2p, n_target: int, n_source: int) -> np.ndarray:
    p2p = np.asarray(p2p)
    if p2p.shape != (n_target,):
        raise InvalidInputError(f"the initial map should have shape ({n_target},), is {p2p.shape}")
    if not np.issubdtype(p2p.dtype, np.integer):
        raise InvalidInputError(f"the initial map should hold integer vertex ids, is {p2p.dtype}")
    if p2p.size and (p2p.min() < 0 or p2p.max() >= n_source):
        raise InvalidInputError(f"the initial map's source ids should lie in [0, {n_source})")
    return p2p.astype(np.int64)


def _check_descriptors(values, n: int, name: str) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or values.shape[0] != n:
        raise InvalidInputError(f"the {name} descriptors should have shape ({n}, p)")
    if not np.all(np.isfinite(values)):
        raise InvalidInputError(f"the {name} descriptors have NaN or inf values")
    return values


def _surface(value, n: int, name: str) -> Surface:
    if not isinstance(value, Surface):
        try:
            vertices, faces = value
        except (TypeError, ValueError):
            raise InvalidInputError(
                f"the {name} surface should be (vertices, faces) or a Surface"
            ) from None
        value = surface(vertices, faces)
    if value.n != n:
        raise InvalidInputError(
            f"the {name} surface has {value.n} vertices for {n} embedding rows; they should be "
            "one per row"
        )
    return value


def _check_size(value, low: int, high: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InvalidInputError(f"{name} should be an integer, got {value!r}")
    if not low <= value <= high:
        raise InvalidInputError(f"{name} should lie in [{low}, {high}], got {value}")
    return int(value)


@dataclass(frozen=True)
class Correspondence:
    """A map and what the matcher knows about it.

    Attributes
    ----------
    map : (n_target,) int64
        Source vertex of every target vertex.
    orientation : str
        ``"kept"`` (the map keeps the surfaces' orientation), ``"kept, mirror image undone"``
        (the intrinsic choice was a mirror image, composed with the source's own reflection),
        ``"not found"`` (no candidate kept it: the intrinsic choice is returned) or
        ``"not tested"`` (no surfaces given).
    agreement : float or None
        ``orientation_agreement`` of the returned map (+1 keeps, -1 reflects); None untested.
    candidates : int
        Distinct maps finished and compared at the orientation stage (1 when untested).
    seconds : dict
        Wall seconds of the stages: ``hypotheses``, ``orientation``, ``refinement``.
    swapped : int
        Parts (a limb matched onto its mirror twin) sent back through the source's own
        reflection (``swapped_parts``; module notes, step 6).
    """

    map: np.ndarray
    orientation: str
    agreement: float | None
    candidates: int
    seconds: dict
    swapped: int = 0


def _unit_area(embedding: Embedding) -> Embedding:
    """The same eigenfunctions for the shape scaled to unit total mass (area): rows of two
    shapes of any sizes are then on one scale."""
    total = float(embedding.mass.sum())
    return Embedding(
        embedding.basis * np.sqrt(total), embedding.eigenvalues * total, embedding.mass / total
    )


def _spread_points(embedding: Embedding, shape: Surface | None) -> np.ndarray:
    """Where the sample is spread: the surface's vertices, else the embedding's first 8
    eigenfunctions over the square roots of their eigenvalues (Rustamov's GPS)."""
    if shape is not None:
        return shape.vertices
    k = min(8, embedding.m)
    scale = np.sqrt(embedding.eigenvalues[:k]) if _has_spectrum(embedding) else np.ones(k)
    return embedding.basis[:, :k] / scale


class IntrinsicMatchWarning(UserWarning):
    """Embeddings matched without their surfaces: a bilaterally symmetric shape (a person, an
    animal) may come out as its mirror image, with nothing to say so."""


def match(source, target, **options) -> np.ndarray:
    """For each target vertex, the source vertex it corresponds to: ``match_details(...).map``.

    The matcher's engine, on embeddings; for two meshes use ``matching.match_meshes``, which
    also scales them, picks their pieces, tells mirror images apart and reports its trust.
    Takes the arguments of ``match_details``.

    Returns
    -------
    (n_target,) int64
        Source vertex ids.
    """
    _warn_intrinsic(options, stacklevel=3)
    return match_details(source, target, intrinsic=True, **options).map


def _warn_intrinsic(options: dict, stacklevel: int) -> None:
    """Take ``intrinsic`` out of ``options``; warn when no surfaces are given without it."""
    if not options.pop("intrinsic", False) and options.get("source_surface") is None:
        import warnings

        warnings.warn(
            "matching embeddings without their surfaces: a symmetric shape may come out as its "
            "mirror image; give source_surface and target_surface, or use "
            "shapemetric.matching.match_meshes (intrinsic=True silences this)",
            IntrinsicMatchWarning,
            stacklevel=stacklevel,
        )


def match_details(source, target, **options) -> Correspondence:
    """For each target vertex, the source vertex it corresponds to, with the verdicts.

    The matcher's engine, on embeddings; for two meshes use ``matching.match_meshes``.
    Without the surfaces (and without ``intrinsic=True``, which says the caller wants the
    intrinsic choice) it warns (``IntrinsicMatchWarning``): a symmetric shape may then be
    matched to its mirror image. Runs with one BLAS thread: its matrix products are small, and
    more threads only spin (ten times slower on two busy cores).

    Parameters
    ----------
    source, target : Embedding or (n, m) array
        The shapes' embeddings (``mesh_embedding``, ``reduced_mesh_embedding``,
        ``metric_embedding``); a plain array is taken as Euclidean-orthonormal columns. The
        shapes' sizes do not matter (each is rescaled to unit area first).
    initial_map : (n_target,) int, optional
        A first guess (source vertex per target vertex): one more hypothesis.
    source_descriptors, target_descriptors : (n, p) float, optional
        Paired point descriptors (both or neither): one more hypothesis, a
        ``functional_map`` of size 10. Default: see ``wks``.
    sign_search : int in [0, 8]
        ``k0``: the signs of the first ``k0`` eigenvectors are searched (``2^k0``
        hypotheses); 0 for none (then give an initial map or descriptors). At most
        ``k_select``.
    k_select : int
        Embedding size at which hypotheses are compared; at most ``k_orient``.
    k_orient : int
        Size at which candidate maps are finished and their orientation tested; at most
        ``k_final``.
    k_final : int, optional
        Final ZoomOut size, default the smaller embedding dimension.
    step : int
        ZoomOut's size increment (every stage).
    samples : int >= 8
        Source vertices (farthest-point order) the stages before the last match onto;
        half as many target vertices are matched. All vertices when fewer.
    source_features, target_features : (n, d) float, optional
        Paired unit point descriptors (both or neither; a descriptor network's): the final
        map is refined in the spectral embedding beside them (``descriptor_refine``) instead
        of by plain ZoomOut steps on every vertex.
    wks : bool
        Without descriptors, use each shape's ``wave_kernel_signature`` for the descriptor
        hypothesis (when both embeddings have positive, distinct eigenvalues).
    commutativity : float
        Weight of the Laplacian term of the descriptor hypothesis (``functional_map``).
    source_surface, target_surface : (vertices, faces) or orientation.Surface, optional
        Both or neither: the shapes' triangle meshes, whose orientation decides between a map
        and its mirror image (module notes, step 4). Vertex i of a mesh is row i of its
        embedding. Without them the choice is intrinsic only, and a bilaterally symmetric
        shape may come out mirrored.
    source_extra, target_extra : Embedding or (n, q) array, optional
        Both or neither: a second pair of embeddings of the same vertices, orthonormal in the
        same inner product as the first (a learned metric's, beside the spectral ones; plain
        arrays only beside plain arrays), in which the final map is refined jointly with the
        first ``k_final`` eigenvectors, with weight ``extra_weight`` (module notes, step 8;
        ``joint.joint_refine``).

    intrinsic : bool
        Match without surfaces on purpose (no warning).

    Returns
    -------
    Correspondence
    """
    _warn_intrinsic(options, stacklevel=3)
    with cores.small_products():
        return _match_details(source, target, **options)


def _match_details(
    source,
    target,
    *,
    initial_map=None,
    source_descriptors=None,
    target_descriptors=None,
    source_features=None,
    target_features=None,
    sign_search: int = DEFAULT_SIGN_SEARCH,
    k_select: int = DEFAULT_SELECT_SIZE,
    k_orient: int = DEFAULT_ORIENT_SIZE,
    k_final: int | None = None,
    step: int = DEFAULT_STEP,
    samples: int = SAMPLE,
    wks: bool = True,
    commutativity: float = DEFAULT_COMMUTATIVITY,
    source_surface=None,
    target_surface=None,
    source_extra=None,
    target_extra=None,
    extra_weight: float = DEFAULT_WEIGHT,
) -> Correspondence:
    """``match_details`` without the thread limit."""
    source = _embedding(source, "source")
    target = _embedding(target, "target")
    m = min(source.m, target.m)
    k_final = m if k_final is None else _check_size(k_final, 1, m, "k_final")
    k_orient = min(_check_size(k_orient, 1, 10**6, "k_orient"), k_final)
    k_select = min(_check_size(k_select, 1, 10**6, "k_select"), k_orient)
    sign_search = min(_check_size(sign_search, 0, 8, "sign_search"), k_select)
    step = _check_size(step, 1, 10**6, "step")
    samples = _check_size(samples, 8, 10**9, "samples")
    if (source_descriptors is None) != (target_descriptors is None):
        raise InvalidInputError("give descriptors for both shapes or for neither")
    if (source_surface is None) != (target_surface is None):
        raise InvalidInputError("give surfaces for both shapes or for neither")
    if (source_features is None) != (target_features is None):
        raise InvalidInputError("give refinement descriptors for both shapes or for neither")
    if source_features is not None:
        source_features = _check_descriptors(source_features, source.n, "source")
        target_features = _check_descriptors(target_features, target.n, "target")
        if source_features.shape[1] != target_features.shape[1]:
            raise InvalidInputError("the shapes' refinement descriptors should pair")
    if source_surface is not None:
        source_surface = _surface(source_surface, source.n, "source")
        target_surface = _surface(target_surface, target.n, "target")
    if (source_extra is None) != (target_extra is None):
        raise InvalidInputError("give second embeddings for both shapes or for neither")
    if source_extra is not None:
        source_extra = _embedding(source_extra, "second source")
        target_extra = _embedding(target_extra, "second target")
        check_second(source, target, source_extra, target_extra, extra_weight)
        found = _match_details(
            source,
            target,
            initial_map=initial_map,
            source_descriptors=source_descriptors,
            target_descriptors=target_descriptors,
            source_features=source_features,
            target_features=target_features,
            sign_search=sign_search,
            k_select=k_select,
            k_orient=k_orient,
            k_final=k_final,
            step=step,
            samples=samples,
            wks=wks,
            commutativity=commutativity,
            source_surface=source_surface,
            target_surface=target_surface,
        )
        start = time.perf_counter()
        refined = joint_refine(
            source.truncated(k_final),
            target.truncated(k_final),
            found.map,
            source_extra,
            target_extra,
            extra_weight,
        )
        seconds = {**found.seconds, "joint": time.perf_counter() - start}
        agreement = (
            None if source_surface is None else _agreement(refined, source_surface, target_surface)
        )
        return Correspondence(refined, found.orientation, agreement, found.candidates, seconds)

    started = time.perf_counter()
    source_input, target_input = source, target
    source, target = _unit_area(source), _unit_area(target)
    # sampled stages: target vertices ``rows`` onto source vertices ``columns``; the rows are
    # the first half of the target's own spread order, so that a shape matched to itself
    # stays exactly itself
    big = 2 * samples
    use_wks = source_descriptors is None and wks and _has_spectrum(source) and _has_spectrum(target)
    fs = ft = None
    if source_descriptors is not None:
        fs = _check_descriptors(source_descriptors, source.n, "source")
        ft = _check_descriptors(target_descriptors, target.n, "target")
        if fs.shape[1] != ft.shape[1]:
            raise InvalidInputError(
                f"the shapes have {fs.shape[1]} and {ft.shape[1]} descriptors; they should pair"
            )
    # each shape's own parts, the two shapes at once on two cores when the caller allows them
    (order_s, fs, source_ops, source_map_ops), (order_t, ft, target_ops, target_map_ops) = (
        cores.both(
            lambda: _shape_parts(source_input, source, source_surface, fs, use_wks, big),
            lambda: _shape_parts(target_input, target, target_surface, ft, use_wks, big),
        )
    )
    operators = None if source_ops is None else (source_ops, target_ops)
    map_operators = None if source_map_ops is None else (source_map_ops, target_map_ops)
    columns, rows = order_s[:samples], order_t[: max(samples // 2, 1)]
    if len(rows) < 4 * k_orient:  # too few samples to fit C: use every vertex
        columns, rows = np.arange(source.n), np.arange(target.n)
    wide_columns, wide_rows = order_s, order_t[: max(big // 2, 1)]
    if len(wide_rows) < 4 * k_final:
        wide_columns, wide_rows = np.arange(source.n), np.arange(target.n)
    stages = Stages(source, target, rows, columns, k_select, k_orient, k_final, step)
    stages.wide = (wide_rows, wide_columns)  # twice the sample, for the last stage
    # the descriptor refinement replaces the last rounds, below the size where every round
    # on all vertices is skipped (one carrying step is then already the largest cost)
    refine = source_features is not None and source.n * target.n <= EXACT_PAIRS
    if refine:
        stages.full_rounds = 0
    # the source's own reflection, which undoes mirror images at the orientation stage: begun
    # now on the second core when there is one, else found only if a mirror image turns up
    own_reflection = (
        cores.started(
            lambda: self_reflection(
                stages, source_surface, sign_search, ORIENTATION_TRIES, KEEPS_ORIENTATION
            )
        )
        if source_surface is not None
        else contextlib.nullcontext()
    )
    with own_reflection as reflection:
        hypotheses, oriented_hypotheses = _hypotheses(
            source, target, initial_map, fs, ft, operators, sign_search, k_select, commutativity
        )
        stages.operators = operators

        def point_map(C, p2p):
            if p2p is not None:
                return p2p[rows]
            return nearest_rows(source, C, target.basis[rows, : C.shape[0]], columns)[1]

        starts = [(min(k + step, k_select), point_map(C, p2p)) for k, C, p2p in hypotheses]
        refined, order = stages.refine(starts)
        best = stages.finish(refined[order[0]])
        seconds = {"hypotheses": time.perf_counter() - started}
        started = time.perf_counter()
        verdict, candidates = "not tested", 1
        if source_surface is not None:
            best, verdict, candidates = _oriented(
                stages,
                refined,
                order,
                oriented_hypotheses,
                best,
                source_surface,
                target_surface,
                reflection,
            )
    seconds["orientation"] = time.perf_counter() - started
    started = time.perf_counter()
    # the descriptor map's own final map does not depend on the first: begun now, on the
    # second core when there is one, while the first is completed here
    with_descriptor_map = map_operators is not None and verdict != "not tested"
    with (
        cores.started(lambda: _descriptor_final(stages, fs, ft, map_operators, commutativity))
        if with_descriptor_map
        else contextlib.nullcontext()
    ) as other:
        final = stages.complete(best)
        seconds["refinement"] = time.perf_counter() - started
        agreement = (
            None if source_surface is None else _agreement(final, source_surface, target_surface)
        )
        if with_descriptor_map:
            started = time.perf_counter()
            final, agreement = _descriptor_choice(
                other.result(),
                fs,
                ft,
                final,
                agreement,
                stages.target,
                source_surface,
                target_surface,
            )
            candidates += 1
            seconds["descriptor map"] = time.perf_counter() - started
    swapped = 0
    if source_surface is not None:  # limbs on their mirror twins (module notes, step 6)
        started = time.perf_counter()

        def own():
            return reflection.result()[1], stages.columns, stages.k_orient

        size = None if refine else k_final  # the descriptor refinement smooths seams itself
        final, swapped = send_back_swapped_parts(
            source, target, final, source_surface, target_surface, own, size
        )
        agreement = _agreement(final, source_surface, target_surface) if swapped else agreement
        seconds["swapped parts"] = time.perf_counter() - started
    if refine:
        started = time.perf_counter()
        final = descriptor_refine(source, target, final, source_features, target_features)
        if source_surface is not None:
            agreement = _agreement(final, source_surface, target_surface)
        seconds["descriptor refinement"] = time.perf_counter() - started
    return Correspondence(final, verdict, agreement, candidates, seconds, swapped)


def _descriptor_final(stages, fs, ft, operators, commutativity) -> np.ndarray:
    """(n_target,) the descriptor map's final map (module notes, step 5): one descriptor map
    on the wide sample, completed by ZoomOut from its own size."""
    rows, columns = stages.wide
    k, sampled = descriptor_map(
        stages.source, stages.target, fs, ft, operators, commutativity, rows, columns
    )
    return stages.completed_wide(sampled, k, DESCRIPTOR_MAP_STEP)


def _descriptor_choice(other, fs, ft, final, agreement, target, source_surface, target_surface):
    """(map, agreement): the final map, or the descriptor map's ``other`` when it keeps the
    orientation and carries the descriptors better."""
    if np.array_equal(other, final):
        return final, agreement
    other_agreement = _agreement(other, source_surface, target_surface)
    if other_agreement > KEEPS_ORIENTATION and disagreement(
        other, fs, ft, target.mass
    ) < disagreement(final, fs, ft, target.mass):
        return other, other_agreement
    return final, agreement


def _shape_parts(embedding, unit, shape, descriptors, use_wks, big):
    """One shape's own parts of the matcher: (its first ``big`` vertices in spread order,
    its descriptors, or None, its orientation operators and its descriptor map's operators
    (``descriptor_map.shape_operators``), both None without a surface or descriptors).
    ``unit``: the embedding at unit area; ``use_wks``: descriptors are the
    ``wave_kernel_signature`` of ``embedding``."""
    order = spread_sample(_spread_points(unit, shape), big)
    if use_wks:
        descriptors = wave_kernel_signature(embedding)
    operators = map_operators = None
    if descriptors is not None and shape is not None:
        chosen = even_sample(descriptors.shape[1], ORIENTED_DESCRIPTORS)  # evenly spaced columns
        size = min(max(ORIENTED_SIZES), unit.m)
        # both sets of operators from one sum per vertex (when it fits)
        summed = operators_in(shape, unit.basis[:, : max(size, DESCRIPTOR_MAP_SIZE)])
        operators = summed(descriptors[:, chosen], size)
        map_operators = shape_operators(unit, shape, descriptors, summed)
    return order, descriptors, operators, map_operators


def _hypotheses(source, target, initial_map, fs, ft, operators, sign_search, k_select, comm):
    """(hypotheses, indices of the oriented ones) of the module notes' step 1; a hypothesis is
    (starting size, functional map or None, point map or None), on the unit-area embeddings
    ``source``, ``target``; ``fs``, ``ft``: paired descriptors or None; ``operators``: the
    shapes' orientation operators or None; ``comm``: the commutativity weight."""
    m = min(source.m, target.m)
    hypotheses = [
        (sign_search, np.diag(signs), None)
        for signs in itertools.product((1.0, -1.0), repeat=sign_search)
        if sign_search > 0
    ]
    oriented_hypotheses = []  # their indices
    if initial_map is not None:
        hypotheses.append((1, None, _check_map(initial_map, target.n, source.n)))
    if fs is not None:
        k = min(DEFAULT_DESCRIPTOR_SIZE, k_select)
        hypotheses.append((k, functional_map(source, target, fs, ft, k, comm), None))
        if operators is not None:  # maps that keep the orientation, finished always
            chosen = even_sample(fs.shape[1], ORIENTED_DESCRIPTORS)
            gs, gt = fs[:, chosen], ft[:, chosen]
            for k in (k for k in ORIENTED_SIZES if k <= m):
                C = functional_map(source, target, gs, gt, k, comm, operators, ORIENTED_WEIGHT)
                oriented_hypotheses.append(len(hypotheses))
                hypotheses.append((k, C, None))
    if not hypotheses:
        raise InvalidInputError("sign_search = 0 needs an initial map or descriptors")
    return hypotheses, oriented_hypotheses


def _agreement(p2p: np.ndarray, source_surface: Surface, target_surface: Surface) -> float:
    return orientation_agreement(p2p, source_surface, target_surface)


def _oriented(stages, refined, order, oriented, best, source_surface, target_surface, reflection):
    """(sampled map, verdict, candidates): of the finished candidates (module notes, step 4),
    the one that keeps the orientation with the least area distortion times commutator
    (``oriented``: the indices of the oriented descriptor maps in ``refined``, finished
    whatever their rank). ``reflection`` (a ``cores.Later``) gives ``reflection.self_reflection``'s
    map, asked for only when a candidate is a mirror image. The candidates are finished on
    two cores when the caller allows them and the reflection is already found."""

    def agreement(sampled: np.ndarray) -> float:
        return _agreement(stages.upsampled(sampled), source_surface, target_surface)

    source, target, rows, columns = stages.source, stages.target, stages.rows, stages.columns
    tried = [
        *order[1:ORIENTATION_TRIES],
        *(i for i in oriented if i not in order[:ORIENTATION_TRIES]),
    ]
    starts = [refined[i] for i in tried]
    C = fit_map(source, target, best, rows, stages.k_select)
    for j in range(stages.k_select):  # the best map with one source eigenvector's sign flipped
        flipped = C.copy()
        flipped[:, j] *= -1
        starts.append(
            nearest_rows(source, flipped, target.basis[rows, : stages.k_select], columns)[1]
        )

    def finished(start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sampled = stages.finish(start)
        return sampled, stages.upsampled(sampled)

    if reflection.forked:  # its end frees the second core for the candidates
        with contextlib.suppress(Exception):  # its error, if any, is raised where it is used
            reflection.result()
    done = cores.mapped(finished, starts)  # on two cores when there are two
    for sampled, full in done:
        stages.remember(sampled, full)
    finals = [best, *(sampled for sampled, _ in done)]
    finals = list({p2p.tobytes(): p2p for p2p in finals}.values())  # many candidates agree
    scores = [agreement(p2p) for p2p in finals]
    undone = len(finals)
    mirrored = [p2p for p2p, a in zip(finals, scores, strict=True) if a < -KEEPS_ORIENTATION]
    if mirrored:  # undo mirror images by the source's own reflection
        own = reflection.result()[0]
        if own is not None:
            for p2p in mirrored:
                k = stages.k_orient
                finals.append(
                    zoomout_sampled(source, target, own[p2p], k, k, 1, rows, stages.columns)
                )
                scores.append(agreement(finals[-1]))
    residuals = [
        rigid_residual(source, target, p2p, rows, stages.k_orient, columns) for p2p in finals
    ]
    plausible = RESIDUAL_RATIO * max(min(residuals), RESIDUAL_FLOOR)
    kept = [
        (stages.area_distortion(p2p) * stages.commutator(p2p), i)
        for i, (p2p, a, r) in enumerate(zip(finals, scores, residuals, strict=True))
        if a > KEEPS_ORIENTATION and r <= plausible
    ]
    if not kept:
        return best, "not found", len(finals)
    chosen = min(kept)[1]
    verdict = "kept" if chosen < undone else "kept, mirror image undone"
    return finals[chosen], verdict, len(finals)
