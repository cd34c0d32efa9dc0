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

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapemetric.files import atomic_path
from shapemetric.measures.gini import gini_index, lorenz_curve
from shapemetric.measures.maps import auc_blur_curves, lcc, nss
from shapemetric.mesh.normalise import normalising_frame
from shapemetric.mesh.validate import validate_shape
from shapemetric.progress import progress_bar
from shapemetric.saliency.methods import METHODS, saliency_map
from shapemetric.saliency.sparse_metric import SaliencyParameters

#: blur scales of the AUC curve, normalised units
BLUR_SCALES = tuple(np.round(np.linspace(0.0, 0.2, 11), 3))

#: predictors measured beside the methods; not saliency methods
REFERENCES = ("height", "uniform-random")

#: points of each Lorenz curve kept in the results
LORENZ_POINTS = 101


def _read_vr_gaze(directory: Path):
    from shapemetric.datasets.vr_gaze import read_vr_gaze

    return read_vr_gaze(directory)


#: data set kind -> reader(directory) -> list of shapes with points, faces, fixation maps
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


def evaluate_dataset(
    shapes,
    methods: list[str],
    dataset: str,
    seed: int = 0,
    progress: bool = False,
    model=None,
    samples: int | None = None,
) -> dict:
    """Scores of each method (and of the references) on each shape.

    Returns the JSON-ready ``{"dataset", "scales", "methods": {NAME: {"mean": {"auc",
    "lcc", "nss"}, "per_shape": {SHAPE: {...}}, "auc_curve": [...], "lorenz": [...]}}}``,
    with ``auc`` the peak of the blur curve. ``model`` is the trained model that method
    ``learned`` needs; ``samples`` overrides the methods' default sample count (for
    ``learned``, the points of each draw).
    """
    names = list(methods) + list(REFERENCES)
    per_shape = {name: {} for name in names}
    human = {}
    lorenz = {name: [] for name in names + ["human"]}
    parameters = SaliencyParameters(
        seed=seed, **({"n_samples": samples} if samples is not None else {})
    )
    with progress_bar(len(shapes), "shapes", progress, unit="shape") as bar:
        for shape_data in shapes:
            shape = validate_shape(shape_data.points, shape_data.faces)
            mode = "points" if shape.is_point_cloud else "mesh"
            normalised = normalising_frame(shape).apply(shape.vertices)
            fixation = np.asarray(shape_data.fixation_time, dtype=np.float64)
            salient = np.asarray(shape_data.salient, dtype=bool)
            lorenz["human"].append(_resampled_lorenz(fixation))
            # heights are along the data set's own up axis (y), not the normalising frame's
            height, extremity = where_it_looks(shape.vertices, np.flatnonzero(salient))
            human[shape_data.name] = {"top_height": height, "top_extremity": extremity}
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
            for name, values, curve in zip(names, maps.T, curves, strict=True):
                scores = _scores(values, curve, shape.vertices, fixation, salient, mode)
                per_shape[name][shape_data.name] = scores.__dict__
                lorenz[name].append(_resampled_lorenz(values))
            bar.update(1)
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
    return result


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
