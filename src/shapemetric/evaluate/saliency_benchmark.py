"""Run saliency methods over a human-data set and measure them (thesis §3.4.3).

For every shape and method: AUC of the human salient points against all points after
blurring the map at scales 0-0.2 (the curve and its peak, thesis Fig. 3.7), LCC with the
continuous fixation map, and NSS at the salient points. Shapes with a mesh are run as
meshes; the others as point clouds (their gaze points). Scales are in normalised units
(radius 1), the points being normalised by the same frame as the method uses.

Two reference predictors that need no method are measured alongside: ``height`` (the
coordinate along the data's up axis, y, in the data's own frame) and ``uniform-random`` (a
seeded random map), to show what chance and a trivial cue achieve on the same data.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.files import atomic_path
from shapemetric.measures.gini import gini_index, lorenz_curve
from shapemetric.measures.maps import auc_blur_curves, lcc, nss
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import validate_shape
from shapemetric.progress import progress_bar
from shapemetric.saliency.methods import saliency_map
from shapemetric.saliency.parameters import METHODS
from shapemetric.saliency.sparse_metric import SaliencyParameters

#: blur scales of the AUC curve, normalised units
BLUR_SCALES = tuple(np.round(np.linspace(0.0, 0.2, 11), 3))

#: predictors measured beside the methods; not saliency methods
REFERENCES = ("height", "uniform-random")

#: points of each Lorenz curve kept in the results
LORENZ_POINTS = 101


def _read_vr_gaze(directory: Path, on_error=None):
    from shapemetric.datasets.vr_gaze import read_vr_gaze

    return read_vr_gaze(directory, on_error)


#: data set kind -> reader(directory, on_error=None) -> list of shapes with points, faces,
#: fixation maps; ``on_error(name, message)`` hears of each broken shape left out
DATASETS = {"vr-gaze": _read_vr_gaze}


#: fraction of points counted as a map's top, for the where-does-it-look statistics
TOP_FRACTION = 0.05


@dataclass(frozen=True)
class ShapeScores:
    """Scores of one map on one shape (``top_*``: where its top 5 % of points lie)."""

    auc: float
    lcc: float
    nss: float
    auc_curve: list
    gini: float
    mode: str
    top_height: float
    top_extremity: float


def where_it_looks(points: np.ndarray, chosen: np.ndarray) -> tuple[float, float]:
    """Mean relative height (0 lowest point, 1 highest, along y) and relative distance from
    the centroid (1 the farthest point) of the chosen points."""
    y = points[:, 1]
    height = (y[chosen] - y.min()) / max(np.ptp(y), 1e-12)
    reach = np.linalg.norm(points - points.mean(axis=0), axis=1)
    return float(height.mean()), float((reach[chosen] / reach.max()).mean())


def _top(values: np.ndarray) -> np.ndarray:
    count = max(1, int(TOP_FRACTION * len(values)))
    return np.argsort(-values, kind="stable")[:count]


def _reference_map(name: str, points: np.ndarray, seed: int) -> np.ndarray:
    if name == "height":
        return points[:, 1] - points[:, 1].min()
    return np.random.default_rng(seed).uniform(size=len(points))


def _scores(values, curve, points, fixation_time, salient, mode) -> ShapeScores:
    shifted = values - values.min()
    gini = gini_index(shifted) if shifted.max() > 0 else 0.0
    top_height, top_extremity = where_it_looks(points, _top(values))
    return ShapeScores(
        auc=float(curve.peak_auc),
        lcc=lcc(values, fixation_time),
        nss=nss(values, salient),
        auc_curve=[float(a) for a in curve.auc],
        gini=gini,
        mode=mode,
        top_height=top_height,
        top_extremity=top_extremity,
    )


def _shape_digest(shape_data) -> str:
    """SHA-256 of what a shape's scores depend on: its points, faces and human data."""
    h = hashlib.sha256()
    for part in (shape_data.points, shape_data.faces, shape_data.fixation_time,
                 shape_data.salient):  # fmt: skip
        if part is not None:
            array = np.ascontiguousarray(part)
            h.update(f"{array.dtype}{array.shape}".encode())
            h.update(array.tobytes())
    return h.hexdigest()


def _key(settings: dict) -> str:
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def model_digest(model) -> str | None:
    """A digest of a learned model's settings and weights (None without a model)."""
    if model is None:
        return None
    h = hashlib.sha256(json.dumps(model.config, sort_keys=True, default=str).encode())
    h.update(str(model.shape_up).encode())
    for name, tensor in sorted(model.net.state_dict().items()):
        h.update(name.encode())
        h.update(tensor.detach().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


def evaluate_dataset(
    shapes,
    methods: list[str],
    dataset: str,
    seed: int = 0,
    progress: bool = False,
    model=None,
    samples: int | None = None,
    journal=None,
) -> dict:
    """Scores of each method (and of the references) on each shape.

    Returns the JSON-ready ``{"dataset", "scales", "methods": {NAME: {"mean": {"auc",
    "lcc", "nss"}, "per_shape": {SHAPE: {...}}, "auc_curve": [...], "lorenz": [...]}},
    "failed": {SHAPE: error}, "reused": count}``, with ``auc`` the peak of the blur curve.
    ``model`` is the trained model that method ``learned`` needs; ``samples`` overrides the
    methods' default sample count (for ``learned``, the points of each draw). A shape whose
    maps fail is listed in ``failed`` and the others go on; with a ``journal``, each shape's
    scores are kept as they are made and earlier ones with the same key are reused
    (``journal.get(entry, key) -> {"scores", "lorenz"} or None`` and ``journal.add(entry,
    key, scores=..., lorenz=...)``, as ``batch.record.KeyedJournal``).
    """
    from shapemetric import __version__

    names = list(methods) + list(REFERENCES)
    per_shape = {name: {} for name in names}
    human = {}
    lorenz = {name: [] for name in names + ["human"]}
    failed: dict[str, str] = {}
    reused = 0
    parameters = SaliencyParameters(
        seed=seed, **({"n_samples": samples} if samples is not None else {})
    )
    learned_key = model_digest(model) if "learned" in names else None
    with progress_bar(len(shapes), "shapes", progress, unit="shape") as bar:
        for shape_data in shapes:
            digest = _shape_digest(shape_data)
            keys = {
                name: _key({
                    "shape": digest, "map": name, "seed": seed, "samples": samples,
                    "model": learned_key if name == "learned" else None,
                    "scales": list(BLUR_SCALES), "version": __version__,
                })
                for name in names
            }  # fmt: skip
            entry = {name: f"{shape_data.name}/{name}" for name in names}
            kept = {}
            if journal is not None:
                kept = {n: journal.get(entry[n], keys[n]) for n in names}
                kept = {n: r for n, r in kept.items() if r is not None}
            try:
                shape = validate_shape(shape_data.points, shape_data.faces)
                fixation = np.asarray(shape_data.fixation_time, dtype=np.float64)
                salient = np.asarray(shape_data.salient, dtype=bool)
                todo = [n for n in names if n not in kept]
                made = _score_maps(shape, todo, parameters, model, samples, seed, fixation,
                                   salient)  # fmt: skip
            except Exception as error:  # one broken shape never stops the others
                failed[shape_data.name] = f"{type(error).__name__}: {error}"
                bar.update(1)
                continue
            for name, (scores, curve) in made.items():
                if journal is not None:
                    journal.add(entry[name], keys[name], scores=scores, lorenz=curve)
                kept[name] = {"scores": scores, "lorenz": curve}
            reused += len(names) - len(made)
            for name in names:
                per_shape[name][shape_data.name] = kept[name]["scores"]
                lorenz[name].append(np.asarray(kept[name]["lorenz"]))
            lorenz["human"].append(_resampled_lorenz(fixation))
            # heights are along the data set's own up axis (y), not the normalising frame's
            height, extremity = where_it_looks(shape.vertices, np.flatnonzero(salient))
            human[shape_data.name] = {"top_height": height, "top_extremity": extremity}
            bar.update(1)
    if not human:
        reasons = "; ".join(f"{k}: {v}" for k, v in failed.items())
        raise InvalidInputError(f"no shape of the data set could be scored ({reasons})")
    result = {"dataset": dataset, "scales": list(BLUR_SCALES), "methods": {}}
    for name in names:
        rows = per_shape[name].values()
        result["methods"][name] = {
            "reference": name in REFERENCES,
            "mean": {
                key: float(np.mean([r[key] for r in rows]))
                for key in ("auc", "lcc", "nss", "gini", "top_height", "top_extremity")
            },
            "auc_curve": [float(v) for v in np.mean([r["auc_curve"] for r in rows], axis=0)],
            "lorenz": [float(v) for v in np.mean(lorenz[name], axis=0)],
            "per_shape": per_shape[name],
        }
    result["human_lorenz"] = [float(v) for v in np.mean(lorenz["human"], axis=0)]
    result["human"] = {
        "mean": {
            key: float(np.mean([h[key] for h in human.values()]))
            for key in ("top_height", "top_extremity")
        },
        "per_shape": human,
    }
    result["failed"] = failed
    result["reused"] = reused
    return result


def _score_maps(shape, names, parameters, model, samples, seed, fixation, salient) -> dict:
    """name -> (scores as a dict, resampled Lorenz curve as a list) of each named map."""
    if not names:
        return {}
    mode = "points" if shape.is_point_cloud else "mesh"
    normalised = normalising_frame(shape).apply(shape.vertices)
    maps = np.stack(
        [
            saliency_map(shape, name, parameters, model=model, points=samples).values
            if name in METHODS
            else _reference_map(name, shape.vertices, seed)
            for name in names
        ],
        axis=1,
    )
    # one blur per scale serves every map of the shape
    curves = auc_blur_curves(normalised, maps, salient, np.asarray(BLUR_SCALES))
    made = {}
    for name, values, curve in zip(names, maps.T, curves, strict=True):
        scores = _scores(values, curve, shape.vertices, fixation, salient, mode)
        made[name] = (scores.__dict__, [float(v) for v in _resampled_lorenz(values)])
    return made


def _resampled_lorenz(values) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    values = values - min(values.min(), 0.0)
    if values.sum() == 0:
        values = np.ones_like(values)
    fraction, share = lorenz_curve(values)
    return np.interp(np.linspace(0, 1, LORENZ_POINTS), fraction, share)


def report_markdown(results: dict) -> str:
    """Mean table, per-shape AUC table and a plain statement of who wins where."""
    methods = results["methods"]
    names = list(methods)
    lines = [
        f"# Saliency on `{results['dataset']}`",
        "",
        f"{len(next(iter(methods.values()))['per_shape'])} shapes. AUC: peak over Gaussian blur "
        f"scales {results['scales'][0]}-{results['scales'][-1]} (normalised units) of the "
        "human salient points against all points; LCC: Pearson correlation with the fixation "
        "time; NSS: mean z-scored map at the salient points. `height` and `uniform-random` are "
        "references, not methods.",
        "",
        "| method | AUC | LCC | NSS |",
        "|---|---:|---:|---:|",
    ]
    for name in names:
        m = methods[name]["mean"]
        label = f"{name} (reference)" if methods[name]["reference"] else name
        lines.append(f"| {label} | {m['auc']:.3f} | {m['lcc']:.3f} | {m['nss']:.3f} |")
    shapes = list(next(iter(methods.values()))["per_shape"])
    lines += ["", "## Per shape (peak AUC / LCC)", ""]
    lines.append("| shape | mode | " + " | ".join(names) + " | best |")
    lines.append("|---|---|" + "---:|" * len(names) + "---|")
    wins = dict.fromkeys(names, 0)
    for shape in shapes:
        rows = {n: methods[n]["per_shape"][shape] for n in names}
        best = max(names, key=lambda n: rows[n]["auc"])
        wins[best] += 1
        cells = [f"{rows[n]['auc']:.3f} / {rows[n]['lcc']:.2f}" for n in names]
        mode = rows[names[0]]["mode"]
        lines.append(f"| {shape} | {mode} | " + " | ".join(cells) + f" | {best} |")
    lines += [
        "",
        "Shapes on which each predictor has the highest AUC: "
        + ", ".join(f"{n} {wins[n]}" for n in names)
        + ".",
        "",
        "## Where each map looks",
        "",
        "Mean over shapes of where the top 5 % of a map's points lie: relative height along "
        "the up axis (0 lowest, 1 highest point) and relative distance from the centroid "
        "(1 the farthest point); `human` is the set of human salient points.",
        "",
        "| map | height | extremity | Gini |",
        "|---|---:|---:|---:|",
        f"| human | {results['human']['mean']['top_height']:.2f} | "
        f"{results['human']['mean']['top_extremity']:.2f} | |",
    ]
    for name in names:
        m = methods[name]["mean"]
        lines.append(
            f"| {name} | {m['top_height']:.2f} | {m['top_extremity']:.2f} | {m['gini']:.2f} |"
        )
    if results.get("failed"):
        lines += ["", "## Shapes that could not be scored", ""]
        lines += [f"- {shape}: {error}" for shape, error in results["failed"].items()]
    return "\n".join(lines) + "\n"


def write_plots(results: dict, out: Path) -> list[Path]:
    """AUC-vs-blur curves and Lorenz curves as PNG files in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, m in results["methods"].items():
        style = "--" if m["reference"] else "-"
        ax.plot(
            results["scales"],
            m["auc_curve"],
            style,
            marker="o",
            ms=3,
            label=f"{name} (peak {max(m['auc_curve']):.3f})",
        )
    ax.set_xlabel("blur scale (normalised units)")
    ax.set_ylabel("mean AUC")
    ax.set_title(f"Mean AUC over shapes at each blur scale, {results['dataset']}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    written.append(_save(fig, out / "auc_vs_blur.png"))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    grid = np.linspace(0, 1, LORENZ_POINTS)
    ax.plot(grid, results["human_lorenz"], "k", lw=2, label="human fixations")
    for name, m in results["methods"].items():
        if not m["reference"]:
            ax.plot(grid, m["lorenz"], label=name)
    ax.plot([0, 1], [0, 1], ":", color="grey", label="uniform")
    ax.set_xlabel("fraction of points (least salient first)")
    ax.set_ylabel("fraction of saliency")
    ax.set_title("Lorenz curves (mean over shapes)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    written.append(_save(fig, out / "lorenz.png"))
    plt.close(fig)
    return written


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as temporary:
        fig.savefig(temporary, dpi=120)
    return path


def write_report(results: dict, out: Path) -> None:
    """OUT/results.json, OUT/report.md and the plots, each written atomically."""
    with atomic_path(out / "results.json") as temporary:
        temporary.write_text(json.dumps(results, indent=1) + "\n")
    plots = write_plots(results, out)
    text = (
        report_markdown(results) + "\n" + "\n".join(f"![{p.stem}]({p.name})" for p in plots) + "\n"
    )
    with atomic_path(out / "report.md") as temporary:
        temporary.write_text(text)
