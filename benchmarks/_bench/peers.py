"""The matchers the matching benchmarks compare, and how a set of scored pairs is summed up.

Part of the scripts' helper package (``_bench``): ``ours`` and ``pyfm`` take two shapes with
``vertices`` and ``faces`` and return (map, details), the map giving the source vertex of
every target vertex; ``summary`` turns rows of ``evaluate.matching.evaluate_case`` into the
numbers a page shows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shapemetric.datasets.faust import read_pairs
from shapemetric.matching import match_meshes, mesh_map_trust
from shapemetric.matching.trust import WARN_BELOW
from shapemetric.measures import roc_auc

REPO = Path(__file__).resolve().parents[2]
#: the shared FAUST_r data (BCICP's 5k re-meshing)
DATA = REPO / ".." / "shared" / "data" / "correspondence" / "bcicp" / "Dataset" / "FAUST"

#: a map is a failure above this mean geodesic error (trust is judged against it)
FAILED = 0.1
#: the issue's bar for the worst pair
WORST_BAR = 0.06


def held_out_pairs(data: Path, count: int) -> list[tuple[str, str]]:
    """The first ``count`` ``test_pairs.txt`` pairs of two different people held out of the
    learned metric's training (people 7-9), in file order."""
    from shapemetric.learned.data import faust_split

    pairs = read_pairs(data)
    _, held_out = faust_split(sorted({n for pair in pairs for n in pair}))
    group = set(held_out)

    def person(name: str) -> int:
        return int(name.rsplit("_", 1)[-1]) // 10

    chosen = [p for p in pairs if p[0] in group and p[1] in group and person(p[0]) != person(p[1])]
    return chosen[:count]


def ours(source, target) -> tuple[np.ndarray, dict]:
    """``match_meshes`` with its defaults; the orientation verdict, stage times and trust."""
    found = match_meshes(source.vertices, source.faces, target.vertices, target.faces)
    details = {"orientation": found.orientation, "stages": found.seconds}
    return found.map, {**details, **found.trust.to_json()}


def pyfm(source, target) -> tuple[np.ndarray, dict]:
    """pyFM's README recipe (WKS, 35 x 35 map with the orientation term, ZoomOut to 115)."""
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    mesh1 = TriMesh(source.vertices, source.faces, area_normalize=True, center=True)
    mesh2 = TriMesh(target.vertices, target.faces, area_normalize=True, center=True)
    model = FunctionalMapping(mesh1, mesh2)
    model.preprocess(descr_type="WKS", subsample_step=2)
    model.fit(K=35, w_descr=1e0, w_lap=1e-1, w_dcomm=1e0, w_orient=1e0)
    refined = model.zoomout_refine(nit=16, step=5)
    return np.asarray(model.get_p2p(refined), dtype=np.int64), {}  # mesh2 -> mesh1


def trust_of(source, target, p2p) -> dict:
    """The trust of any map (``matching.mesh_map_trust``), as ``ours`` reports its own."""
    return mesh_map_trust(
        source.vertices, source.faces, target.vertices, target.faces, p2p
    ).to_json()


def trust_check(rows: list[dict]) -> dict:
    """How well the maps' trust tells the failed ones (mean error > ``FAILED``) from the
    others: AUROC (None without both kinds, or without trust), and the maps warned about
    (trust below ``trust.WARN_BELOW``) and how many of those failed."""
    failed = np.array([r["mean_error"] > FAILED for r in rows])
    trust = np.array([r.get("trust", np.nan) for r in rows], dtype=np.float64)
    if not np.isfinite(trust).all():
        return {"maps": len(rows), "failed": int(failed.sum()), "auroc": None}
    auroc = float(roc_auc(-trust, failed)) if failed.any() and (~failed).any() else None
    warned = trust < WARN_BELOW
    return {
        "maps": len(rows),
        "failed": int(failed.sum()),
        "auroc": auroc,
        "warned": int(warned.sum()),
        "warned_failed": int((warned & failed).sum()),
    }


def summary_line(name: str, block: dict) -> str:
    """One method's ``summary`` in a line, as the scripts print it when done."""
    return (
        f"{name}: mean {block['mean_error']:.4f}, {block['failed_pairs']} failed, "
        f"{block['flipped_pairs']} flipped, median {block['median_seconds']:.2f} s"
    )


def summary(rows: list[dict]) -> dict:
    """Means with their spread over pairs, the worst pairs, flips, time, and the trust AUROC
    (trust telling maps with mean error > ``FAILED`` from the others)."""
    errors = np.array([r["mean_error"] for r in rows])
    flipped = np.array([r.get("symmetric", {}).get("flipped", False) for r in rows])
    seconds = np.array([r["seconds"] for r in rows])
    failed = errors > FAILED
    trust = trust_check(rows)
    return {
        "pairs": len(rows),
        "mean_error": float(errors.mean()),
        "std_error": float(errors.std(ddof=1)) if len(errors) > 1 else 0.0,
        "median_pair_error": float(np.median(errors)),
        "worst_pair_error": float(errors.max()),
        "pairs_above_bar": int((errors > WORST_BAR).sum()),
        "failed_pairs": int(failed.sum()),
        "flipped_pairs": int(flipped.sum()),
        "mean_error_not_flipped": float(errors[~flipped].mean()) if (~flipped).any() else None,
        "within_0.05": float(np.mean([r["curve"][20] for r in rows])),
        "median_seconds": float(np.median(seconds)),
        "mean_seconds": float(seconds.mean()),
        "seconds_quartiles": [float(q) for q in np.percentile(seconds, [25, 75])],
        "seconds_range": [float(seconds.min()), float(seconds.max())],
        "trust_auroc": trust["auroc"],
        "trusted_below_0.5": trust.get("warned"),
    }
