"""Our matcher against pyFM on non-isometric bodies: anny builds, posed and re-meshed.

Run from the repository root (``make matching-peers`` runs it, after the FAUST page)::

    python benchmarks/matching_bodies.py [--pairs 12] [--seed 26] [--page-only]

The second matching set beside FAUST (``benchmarks/matching_peers.py``), measured the same
way. The protocol was fixed, and written here, before any result was seen:

* **Bodies.** ``human.bodies.sample_bodies(2 * pairs, seed)`` (anny's WHO-calibrated
  ``SimpleShapeDistribution``, adults 18-80, either sex): pair k is body 2k (source) and body
  2k + 1 (target), so the two sides are different builds (height, weight, muscle,
  proportions) and the pair is not isometric. Body i is put in pose i of
  ``prior.sample_poses(2 * pairs, seed)`` of the bundled human prior, retargeted and skinned
  by ``human.export.pose_bodies``, so the two sides are also in different poses. 12 pairs,
  seed 26.
* **Surface.** The largest connected piece of anny's topology by area (the body; its eyes
  and tongue are separate pieces and are dropped from both sides for both methods).
* **Re-meshing.** Each posed body is simplified on its own by quadric decimation
  (``fast_simplification.simplify``, ``agg=7``) to about ``VERTICES`` (5,000) vertices, as
  FAUST's re-meshed shapes: the source and the target share no triangulation, and neither
  is anny's.
* **Ground truth** (``datasets.remeshed``): every re-meshed vertex is located on its own
  posed original (closest surface point: a triangle of anny's topology and barycentric
  coordinates); the true source vertex of a target vertex is the re-meshed source vertex
  nearest the same material point, judged on the source body in its rest pose (the A-pose,
  where no parts touch). Every target vertex is a ground-truth point.
* **Mirror truth.** The same with the material point reflected by the mirror map of anny's
  template (``datasets.remeshed.mirror_map``: each vertex paired with the one nearest its
  reflection through x = 0, checked to be an involution). A pair is *flipped* when a map is
  closer to the mirror truth; the mirror-aware error keeps the better truth, pair by pair.
* **Partial variant.** The same 12 pairs, the target with its left hand cut off before the
  decimation: every anny vertex whose largest skinning weight is on a bone below the left
  wrist (the hand and fingers, ``LIMB_CUTS["partial"]`` and its descendants) is removed
  with its faces. The target is the partial side; each of its vertices has a source vertex, so the
  truth covers every target vertex as above.
* **Strong non-isometry** (four more groups, added later; their protocol, below, was
  written before any of their results was seen). Each group is its own table and its own
  rows in the JSON; the whole-body and hand groups above are unchanged (same seed, same
  bodies, same poses). 12 pairs a group, pose i of the same ``sample_poses(2 * pairs,
  seed)`` for body i of every group, every side re-meshed and located as above, the truth
  through anny's topology on the source's rest pose as above.

  - **Leg cut off** (``leg``): the whole-body pairs, the target without its left leg below
    the hip: every anny vertex whose largest skinning weight is on ``upperleg01.L`` or
    below it (the thigh, shin, foot and toes).
  - **Back half missing** (``back``): the whole-body pairs, the target without every
    vertex behind its frontal plane: the plane y = c of the target's own rest pose, c the
    area-weighted mean y of its triangles (anny faces -y, ``human.posture.FRONT``; on the
    template about half the area lies behind it), judged in the rest pose and cut from the
    posed body.
  - Every cut (the hand too) removes its vertices with their faces before the decimation,
    which aims at ``VERTICES`` times the fraction of vertices kept. A cut that leaves more
    than one connected piece (the back cut may leave slivers) keeps the largest (by
    vertices), as ``match_meshes`` matches only the largest piece.
  - **Children against adults** (``children``): the sources of the whole-body pairs
    (adult bodies 2k, poses 2k) against children: body 2k + 1 of
    ``sample_bodies(2 * pairs, seed, age_range=CHILD_AGES)`` (anny's WHO-calibrated
    sampler, morphological age Uniform(3, 10) years, either sex) in pose 2k + 1. anny
    generates children through its age phenotype, so no stand-in was needed.
  - **Extremes of build** (``extremes``): 2 * pairs adult bodies built from chosen
    phenotypes (anny's parameters lie in [0, 1]): for pair k, the source's muscle, weight
    and height are the bits of k mod 8 (0 or 1, the eight corners in turn) and the
    target's the opposite ends (1 minus the source's), so corner 0 (least muscle, thinnest,
    shortest) meets corner 7 (most muscle, heaviest, tallest) and so on; proportions at
    one end for the source and the other for the target (which end drawn with
    ``numpy.random.default_rng(seed)``); gender Uniform(0, 1) and morphological age
    Uniform(18, 80) years (mapped to anny's age by its sampler's mapping), drawn from the
    same generator, per body. Bodies from anny's forward pass with those phenotypes.
* **Side checks** (ours only, pair 0): the target with anny's eyes and tongue kept as
  separate pieces (``match_meshes`` must match the body, say so, and still score on the
  body's vertices); the target in centimetres (x100), which must give the same map.
* **Methods and scores**: exactly those of ``benchmarks/matching_peers.py`` (its ``ours``,
  ``pyfm`` and ``_summary``, imported): ours with ``match_meshes`` defaults, pyFM with its
  README recipe; the Princeton error (heat-method geodesic on the re-meshed source over
  sqrt(its area)), flipped pairs, the fraction within 0.05 and seconds a pair, one pair
  after the other, one thread for everything (the make target sets the thread variables).
  Nothing was tuned on these bodies.

Added after the first run, outside the protocol above: the **area-weighted** mean error
(each target vertex weighted by a third of its triangles' area). The decimation keeps detail
where the surface bends, so about a quarter of each body's vertices lie on the hands (about
5 % of its area) and a third on the head, and the per-vertex mean weights those parts far
more than FAUST's evenly spread points do; the first run's errors of ours sat in the hands.

Generated meshes are cached under ``benchmarks/out/matching-bodies/`` (one file a set of
bodies, keyed by seed, pairs, vertex count and ``CACHE_TAG``) and rebuilt from the seed
when missing. The page also restates FAUST's mirror-aware scores from
``docs/results/matching-peers.json`` (not rerun here).
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from _bench import machine, pages, peers
from _bench.remeshing import Mesh, decimate
from shapemetric.datasets.remeshed import corresponding_vertices, locate, mirror_map
from shapemetric.evaluate.matching import (
    GeodesicDistances,
    MatchingCase,
    evaluate_case,
    geodesic_errors,
    surface_area,
)
from shapemetric.human.bodies import ADULT_AGE_RANGE
from shapemetric.matching.meshes import match_meshes

PAGE = pages.PAGES["matching-bodies"]
METHODS = ("ours", "pyFM")
SEED = 26
PAIRS = 12
#: vertices of each re-meshed body, about (FAUST's re-meshed shapes have 5,000)
VERTICES = 5000
#: limb cuts: variant -> the bone whose subtree its targets lose (the left hand and fingers;
#: the whole left leg below the hip)
LIMB_CUTS = {"partial": "wrist.L", "leg": "upperleg01.L"}
#: the children's morphological ages, years (the sources are the adult set's, 18-80)
CHILD_AGES = (3.0, 10.0)
#: the adults' morphological ages, years (``sample_bodies``' default, 18-80)
ADULT_AGES = ADULT_AGE_RANGE
#: the phenotypes the extremes group puts at opposite ends of their ranges, source and target
EXTREME_LABELS = ("muscle", "weight", "height")
#: the centimetre side check's scale
SCALE = 100.0
#: the groups of pairs, in the page's order
VARIANTS = ("full", "partial", "leg", "back", "children", "extremes")
#: part of the cache files' names (bumped when what they hold changes)
CACHE_TAG = "groups1"


def _pieces(faces: np.ndarray, n: int) -> np.ndarray:
    """(n,) connected-piece label of every vertex (by shared vertices)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    edges = np.r_[faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]
    graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _subset(faces: np.ndarray, keep: np.ndarray, n: int) -> np.ndarray:
    """Faces whose three corners are all in ``keep`` (sorted ids), renumbered onto it."""
    index = np.full(n, -1)
    index[keep] = np.arange(len(keep))
    inside = np.all(index[faces] >= 0, axis=1)
    return index[faces[inside]]


def _limb_vertices(model, bone: str) -> np.ndarray:
    """(V,) bool: vertices whose largest skinning weight is on ``bone`` or below it."""
    labels = list(model.bone_labels)
    parents = np.asarray(model.bone_parents)
    below = {labels.index(bone)}
    changed = True
    while changed:
        changed = False
        for b, p in enumerate(parents):
            if p in below and b not in below:
                below.add(b)
                changed = True
    weights = model.vertex_bone_weights.detach().cpu().numpy()
    bones = model.vertex_bone_indices.detach().cpu().numpy()
    strongest = bones[np.arange(len(bones)), np.argmax(weights, axis=1)]
    return np.isin(strongest, sorted(below))


def _topology(model) -> dict:
    """anny's body piece (module notes: Surface), its faces, the mirror map and the cuts."""
    template = model.template_vertices.detach().cpu().numpy().astype(np.float64)
    faces = model.get_triangular_faces().cpu().numpy()
    nv = len(template)
    label = _pieces(faces, nv)
    corners = template[faces]
    areas = 0.5 * np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )
    body_label = np.argmax(np.bincount(label[faces[:, 0]], weights=areas))
    keep = np.flatnonzero(label == body_label)
    other = np.flatnonzero(label != body_label)
    return {
        "keep": keep,
        "other": other,
        "body_faces": _subset(faces, keep, nv),
        "other_faces": _subset(faces, other, nv),
        "mirror": mirror_map(template[keep]),
        "limbs": {cut: _limb_vertices(model, bone)[keep] for cut, bone in LIMB_CUTS.items()},
    }


def _behind(rest: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V,) bool: vertices behind the frontal plane through the rest body's surface centroid
    (anny faces -y, so behind is y above the area-weighted mean y of its triangles)."""
    corners = rest[faces]
    areas = 0.5 * np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )
    plane = float(corners.mean(axis=1)[:, 1] @ areas / areas.sum())
    return rest[:, 1] > plane


def _largest_piece(faces: np.ndarray, n: int) -> np.ndarray:
    """Sorted ids of the vertices of the largest connected piece (by vertex count)."""
    label = _pieces(faces, n)
    used = np.unique(faces)
    biggest = np.argmax(np.bincount(label[used]))
    return used[label[used] == biggest]


def _cut(
    arrays: dict, prefix: str, i: int, original: np.ndarray, body_faces, removed, count: int
) -> None:
    """Target ``i`` without the ``removed`` vertices (the largest piece left), decimated in
    proportion and located on its uncut original, stored under ``prefix``."""
    nv = len(original)
    kept = np.flatnonzero(~removed)
    faces = _subset(body_faces, kept, nv)
    piece = kept[_largest_piece(faces, len(kept))]
    cut = original[piece]
    cut_faces = _subset(body_faces, piece, nv)
    mesh = decimate(cut, cut_faces, int(round(count * len(cut) / nv)))
    where = locate(mesh.vertices, original, body_faces)
    arrays.update(
        {
            f"{prefix}vertices_{i}": mesh.vertices,
            f"{prefix}faces_{i}": mesh.faces,
            f"{prefix}triangles_{i}": where.triangles,
            f"{prefix}barycentric_{i}": where.barycentric,
            f"{prefix}gap_{i}": where.distances,
            f"{prefix}kept_{i}": np.int64(len(cut)),
        }
    )


def _sides(
    arrays: dict, indices, rest_bodies, posed_bodies, top: dict, count: int, cuts: bool
) -> None:
    """Decimate and locate bodies ``indices`` (rest and posed, anny's whole topology) into
    ``arrays``; with ``cuts``, the odd (target) ones also lose each cut of the protocol."""
    keep, other, body_faces = top["keep"], top["other"], top["body_faces"]
    for i, rest_i, posed_i in zip(indices, rest_bodies, posed_bodies, strict=True):
        original = posed_i[keep].astype(np.float64)
        rest = rest_i[keep].astype(np.float64)
        mesh = decimate(original, body_faces, count)
        found = locate(mesh.vertices, original, body_faces)
        arrays.update(
            {
                f"original_{i}": original,
                f"rest_{i}": rest,
                f"vertices_{i}": mesh.vertices,
                f"faces_{i}": mesh.faces,
                f"triangles_{i}": found.triangles,
                f"barycentric_{i}": found.barycentric,
                f"gap_{i}": found.distances,
                f"others_{i}": posed_i[other].astype(np.float64),
            }
        )
        if cuts and i % 2 == 1:
            for cut, removed in top["limbs"].items():
                _cut(arrays, f"{cut}_", i, original, body_faces, removed, count)
            _cut(arrays, "back_", i, original, body_faces, _behind(rest, body_faces), count)


def _cached(path: Path) -> dict | None:
    if not path.is_file():
        return None
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _setup():
    import torch

    from shapemetric import models
    from shapemetric.human.bodies import anny_model
    from shapemetric.human.prior import read_prior

    torch.set_num_threads(1)
    prior, _ = read_prior(models.bundled(models.DEFAULTS["human"]))
    return anny_model(), prior


def extreme_phenotypes(pairs: int, seed: int, model) -> dict:
    """The extremes-of-build phenotypes (module notes), {label: (2 * pairs,) float64}."""
    import anny
    import torch

    rng = np.random.default_rng(seed)
    n = 2 * pairs
    values = {label: np.zeros(n) for label in model.phenotype_labels}
    for k in range(pairs):
        corner = [(k >> bit) & 1 for bit in range(len(EXTREME_LABELS))]
        for label, end in zip(EXTREME_LABELS, corner, strict=True):
            values[label][2 * k] = end
            values[label][2 * k + 1] = 1 - end
        ends = int(rng.integers(2))
        values["proportions"][2 * k], values["proportions"][2 * k + 1] = ends, 1 - ends
    values["gender"] = rng.uniform(0.0, 1.0, n)
    sampler = anny.shape_distribution.SimpleShapeDistribution(model)
    years = torch.as_tensor(rng.uniform(*ADULT_AGES, n), dtype=model.dtype)
    mapping = sampler.morphological_age_mapping
    values["age"] = mapping.morphological_to_anny_age(years).cpu().numpy()
    values["morphological_age"] = years.cpu().numpy()
    return values


def build_group(out: Path, group: str, pairs: int, seed: int, count: int = VERTICES) -> dict:
    """The bodies of one group of the protocol (module notes), cached as one ``.npz`` in
    ``out``: ``adults`` (both sides, the targets' cuts too, and anny's topology),
    ``children`` (the targets only, bodies 2k + 1; their sources are the adults') or
    ``extremes`` (both sides)."""
    path = out / f"{group}-seed{seed}-pairs{pairs}-v{count}-{CACHE_TAG}.npz"
    found = _cached(path)
    if found is not None:
        return found
    import torch

    from shapemetric.human.bodies import sample_bodies
    from shapemetric.human.export import pose_bodies

    model, prior = _setup()
    n = 2 * pairs
    poses = prior.sample_poses(n, seed=seed)
    labels = list(model.phenotype_labels)
    indices = np.arange(1, n, 2) if group == "children" else np.arange(n)
    if group == "extremes":
        values = extreme_phenotypes(pairs, seed, model)
        kwargs = {k: torch.as_tensor(values[k], dtype=model.dtype) for k in labels}
        with torch.no_grad():
            rest = model(phenotype_kwargs=kwargs)["rest_vertices"].cpu().numpy()
        phenotypes = np.stack([values[k] for k in labels], axis=1)
        ages = values["morphological_age"]
    else:
        ages = CHILD_AGES if group == "children" else ADULT_AGES
        bodies = sample_bodies(n, seed=seed, age_range=ages, model=model)
        rest = bodies.vertices[indices]
        phenotypes = bodies.phenotypes[indices]
        ages = bodies.morphological_age[indices]
    posed = pose_bodies(prior, rest, poses[indices], model=model)
    top = _topology(model)
    arrays = {
        "seed": np.int64(seed),
        "indices": indices,
        "phenotypes": phenotypes,
        "phenotype_labels": np.array(labels),
        "morphological_age": ages,
    }
    if group == "adults":
        arrays.update(
            {k: top[k] for k in ("body_faces", "mirror", "other_faces")},
        )
    _sides(arrays, indices, rest, posed.posed, top, count, cuts=group == "adults")
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)
    return arrays


def _located(data: dict, i: int, prefix: str = ""):
    from shapemetric.datasets.remeshed import SurfacePoints

    return SurfacePoints(
        data[f"{prefix}triangles_{i}"],
        data[f"{prefix}barycentric_{i}"],
        data[f"{prefix}gap_{i}"],
    )


def vertex_areas(mesh: Mesh) -> np.ndarray:
    """(V,) a third of the area of each vertex's triangles (the area-weighted score)."""
    corners = mesh.vertices[mesh.faces]
    areas = 0.5 * np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )
    return np.bincount(mesh.faces.ravel(), np.repeat(areas / 3, 3), len(mesh.vertices))


def _height(vertices: np.ndarray) -> float:
    return float(np.ptp(vertices[:, 2]))


#: variant -> (the group whose bodies are its sources, the group of its targets, the
#: targets' cut prefix)
SIDES = {
    "full": ("adults", "adults", ""),
    "partial": ("adults", "adults", "partial_"),
    "leg": ("adults", "adults", "leg_"),
    "back": ("adults", "adults", "back_"),
    "children": ("adults", "children", ""),
    "extremes": ("extremes", "extremes", ""),
}


def _phenotype(data: dict, i: int) -> dict:
    """Body ``i``'s phenotype parameters and morphological age, from its group's arrays."""
    row = int(np.flatnonzero(data["indices"] == i)[0]) if "indices" in data else i
    labels = [str(x) for x in data["phenotype_labels"]]
    out = {k: float(v) for k, v in zip(labels, data["phenotypes"][row], strict=True)}
    if "morphological_age" in data:
        out["morphological_age"] = float(data["morphological_age"][row])
    return out


def run_pairs(groups: dict, pairs: int, variant: str) -> dict:
    """Both methods on every pair of one variant; {method: [per-pair results]}.

    ``groups`` maps ``adults``, and ``children`` and ``extremes`` where the variant needs
    them, to their arrays (`build_group`)."""
    faces = groups["adults"]["body_faces"]
    mirror_of = groups["adults"]["mirror"]
    sources, targets, prefix = SIDES[variant]
    src, tgt = groups[sources], groups[targets]
    results = {name: [] for name in METHODS}
    for k in range(pairs):
        s, t = 2 * k, 2 * k + 1
        source = Mesh(src[f"vertices_{s}"], src[f"faces_{s}"])
        target = Mesh(tgt[f"{prefix}vertices_{t}"], tgt[f"{prefix}faces_{t}"])
        reference = src[f"rest_{s}"]
        truth = corresponding_vertices(_located(tgt, t, prefix), _located(src, s), faces, reference)
        mirror = corresponding_vertices(
            _located(tgt, t, prefix), _located(src, s), faces, reference, mirror_of
        )
        distances = GeodesicDistances(source.vertices, source.faces, "heat")
        area = surface_area(source.vertices, source.faces)
        points = np.arange(len(target.vertices))
        weights = vertex_areas(target)
        about = {
            "source_vertices": len(source.vertices),
            "target_vertices": len(target.vertices),
            "source_height": _height(src[f"rest_{s}"]),
            "target_height": _height(tgt[f"rest_{t}"]),
            "area_ratio": surface_area(tgt[f"original_{t}"], faces)
            / surface_area(src[f"original_{s}"], faces),
        }
        if prefix:
            about["target_kept_fraction"] = float(
                tgt[f"{prefix}kept_{t}"] / len(tgt[f"original_{t}"])
            )
        if variant in ("children", "extremes"):
            about["source_phenotype"] = _phenotype(src, s)
            about["target_phenotype"] = _phenotype(tgt, t)
        for name, method in zip(METHODS, (peers.ours, peers.pyfm), strict=True):
            start = time.perf_counter()
            predicted, extra = method(source, target)
            seconds = time.perf_counter() - start
            case = MatchingCase(
                f"body_{s:02d}", f"body_{t:02d}", predicted, points, truth, mirror, seconds
            )
            result = evaluate_case(case, distances, area)
            errors = geodesic_errors(predicted, points, truth, distances, area)
            result["area_weighted_error"] = float(errors @ weights / weights.sum())
            result.update(extra)
            result.update(about)
            results[name].append(result)
            print(
                f"{variant} {case.source} {case.target} {name}: {result['mean_error']:.4f}"
                f"{' (flipped)' if result['symmetric']['flipped'] else ''} ({seconds:.1f} s)",
                flush=True,
            )
    return results


def side_checks(data: dict) -> dict:
    """Ours on pair 0 with the target's eyes and tongue kept, and in centimetres."""
    faces = data["body_faces"]
    source = Mesh(data["vertices_0"], data["faces_0"])
    target = Mesh(data["vertices_1"], data["faces_1"])
    truth = corresponding_vertices(_located(data, 1), _located(data, 0), faces, data["rest_0"])
    mirror = corresponding_vertices(
        _located(data, 1), _located(data, 0), faces, data["rest_0"], data["mirror"]
    )
    distances = GeodesicDistances(source.vertices, source.faces, "heat")
    area = surface_area(source.vertices, source.faces)
    points = np.arange(len(target.vertices))
    checks = {}
    plain = match_meshes(source.vertices, source.faces, target.vertices, target.faces)
    others = data["others_1"]
    pieces = Mesh(
        np.r_[target.vertices, others],
        np.r_[target.faces, data["other_faces"] + len(target.vertices)],
    )
    scaled = Mesh(target.vertices * SCALE, target.faces)
    for label, mesh in (("several pieces", pieces), ("centimetres", scaled)):
        start = time.perf_counter()
        found = match_meshes(source.vertices, source.faces, mesh.vertices, mesh.faces)
        seconds = time.perf_counter() - start
        predicted = found.map[: len(target.vertices)]
        case = MatchingCase("body_00", "body_01", predicted, points, truth, mirror, seconds)
        result = evaluate_case(case, distances, area)
        checks[label] = {
            "target_vertices": len(mesh.vertices),
            "mean_error": result["mean_error"],
            "flipped": result["symmetric"]["flipped"],
            "notes": list(found.notes),
            "same_map_as_plain": float(np.mean(predicted == plain.map)),
            "seconds": seconds,
        }
        print(f"side check {label}: {checks[label]}", flush=True)
    return checks


def summary(rows: list[dict]) -> dict:
    """``peers.summary`` and the mirror-aware scores."""
    s = peers.summary(rows)
    s["mirror_aware_mean_error"] = float(np.mean([r["symmetric"]["mean_error"] for r in rows]))
    s["mirror_aware_within_0.05"] = float(np.mean([r["symmetric"]["curve"][20] for r in rows]))
    if all("area_weighted_error" in r for r in rows):
        s["area_weighted_mean_error"] = float(np.mean([r["area_weighted_error"] for r in rows]))
    return s


def faust_mirror_aware(folder: Path) -> dict | None:
    """FAUST's mirror-aware scores from the matching-peers page's JSON, where it exists."""
    path = pages.PAGES["matching-peers"].json_path(folder)
    if not path.is_file():
        return None
    report = json.loads(path.read_text())
    out = {"from": "docs/results/matching-peers.json", "commit": report["provenance"]["commit"]}
    for name in METHODS:
        rows = report["pairs"][name]
        out[name] = {
            **summary(rows),
            "median_seconds": report["summary"][name]["median_seconds"],
        }
    return out


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/matching-bodies.md.j2``): a section a
    variant, the side checks and FAUST's mirror-aware scores where the report has them."""
    groups = []
    for variant in report["variants"]:
        rows = report["pairs"][variant]
        pairs = list(zip(rows["ours"], rows["pyFM"], strict=True))
        groups.append(
            {
                "variant": variant,
                "block": report["summary"][variant],
                "pairs": pairs,
                "better": sum(a["mean_error"] < b["mean_error"] for a, b in pairs),
            }
        )
    return pages.render_template(
        "matching-bodies",
        report=report,
        methods=METHODS,
        groups=groups,
        checks=report.get("side_checks"),
        faust=report.get("faust_mirror_aware"),
    )


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--pairs", type=int, default=PAIRS, help=f"pairs (default {PAIRS})")
    parser.add_argument("--seed", type=int, default=SEED, help=f"bodies and poses ({SEED})")
    parser.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"comma-separated, of {', '.join(VARIANTS)} (default all)",
    )
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    import importlib.metadata

    variants = [v for v in args.variants.split(",") if v]
    unknown = sorted(set(variants) - set(VARIANTS))
    if unknown:
        raise SystemExit(f"unknown variants {unknown}; choose from {', '.join(VARIANTS)}")
    record = pages.provenance(PAGE, argv)
    load_start = machine.load_average()
    started = time.perf_counter()
    out = PAGE.out_for(args.results)
    data = build_group(out, "adults", args.pairs, args.seed)
    groups = {"adults": data}
    for group in ("children", "extremes"):
        if any(group in SIDES[v][:2] for v in variants):
            groups[group] = build_group(out, group, args.pairs, args.seed)
    print(f"bodies ready ({time.perf_counter() - started:.0f} s)", flush=True)
    gaps = np.concatenate([g[k] for g in groups.values() for k in g if k.startswith("gap_")])
    results = {variant: run_pairs(groups, args.pairs, variant) for variant in variants}
    report = {
        "provenance": record,
        "dataset": "anny bodies (anny SimpleShapeDistribution, adults and children; "
        "phenotype extremes; bundled pose prior), each re-meshed by quadric decimation",
        "platform": f"{platform.platform()}; Python {platform.python_version()}, numpy "
        f"{np.__version__}",
        "pyfm_version": importlib.metadata.version("pyfmaps"),
        "anny_version": importlib.metadata.version("anny"),
        "seed": args.seed,
        "vertices": VERTICES,
        "pairs_run": args.pairs,
        "variants": variants,
        "remeshed_gap_m": {"median": float(np.median(gaps)), "max": float(gaps.max())},
        "summary": {v: {n: summary(rows) for n, rows in r.items()} for v, r in results.items()},
        "pairs": results,
        "side_checks": side_checks(data),
        "faust_mirror_aware": faust_mirror_aware(args.results),
        "load_start": load_start,
        "load_end": machine.load_average(),
    }
    pages.write(PAGE, report, markdown(report), args.results)
    for variant in variants:
        for name in METHODS:
            r = report["summary"][variant][name]
            print(
                f"{variant} {name}: mean {r['mean_error']:.4f}, {r['flipped_pairs']} flipped, "
                f"mirror-aware {r['mirror_aware_mean_error']:.4f}, "
                f"median {r['median_seconds']:.2f} s"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
