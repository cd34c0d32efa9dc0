"""``shapemetric features``: well-separated salient feature points (thesis §3.4.5)."""

from __future__ import annotations

import json
from pathlib import Path

from shapemetric.cli import _common as common


def configure(verb: str, p) -> None:
    from shapemetric.saliency.features import SEPARATION

    p.description = (
        "Local saliency maxima above the mean maximum, kept greedily at least SEPARATION apart "
        "(geodesic, normalised units). Writes JSON with vertex ids, coordinates (input units) "
        "and saliency. Existing output files are overwritten."
    )
    p.add_argument("mesh", help="triangle mesh or point cloud")
    p.add_argument("-o", "--output", required=True, help="JSON file of the points")
    p.add_argument("--values", help="use this .npy map (one value per vertex) instead of computing")
    p.add_argument(
        "--separation", type=float, default=SEPARATION, help="geodesic spacing, normalised units"
    )
    p.add_argument("--render", help="PNG picture with the points marked")
    common.add_method_options(p)
    common.add_json(p)
    common.add_quiet(p)
    p.set_defaults(run=run)


def _load_values(path: Path, n_vertices: int):
    import numpy as np

    from shapemetric.errors import InvalidInputError

    if not path.is_file():
        raise InvalidInputError(f"--values {path}: no such file")
    try:
        values = np.asarray(np.load(path, allow_pickle=False), dtype=np.float64).ravel()
    except Exception:
        raise InvalidInputError(f"--values {path}: not a .npy array of numbers") from None
    if values.size != n_vertices:
        raise InvalidInputError(
            f"--values {path}: {values.size} values but the mesh has {n_vertices} vertices"
        )
    return values


def run(args) -> int:
    from shapemetric.errors import InvalidInputError
    from shapemetric.files import atomic_path
    from shapemetric.mesh import load_shape
    from shapemetric.saliency.features import feature_points
    from shapemetric.saliency.methods import saliency_map

    source = Path(args.mesh)
    inputs = [source] + ([Path(args.values)] if args.values else [])
    out = common.output(args.output, ".json", "-o", inputs)
    picture = common.output(args.render, ".png", "--render", inputs)
    if not 0 < args.separation < float("inf"):
        raise InvalidInputError(f"--separation should be a number > 0, is {args.separation}")
    common.check_renderer(picture)
    shape = load_shape(source)
    if args.values:
        values = _load_values(Path(args.values), len(shape.vertices))
        method = "values file"
    else:
        model = common.learned_model(args.method, args.model)
        parameters = common.saliency_parameters(args)
        values = saliency_map(
            shape, args.method, parameters, common.progress(args), model, args.samples
        ).values
        method = args.method
    points = feature_points(shape, values, args.separation)
    document = {
        "input": str(source),
        "method": method,
        "separation": args.separation,
        **points.to_json(),
    }
    with atomic_path(out) as temporary:
        temporary.write_text(json.dumps(document, indent=1) + "\n")
    if picture is not None:
        from shapemetric.viz.render import render_saliency

        render_saliency(picture, shape.vertices, shape.faces, values, markers=points.positions)
    if args.json:
        common.emit(json.dumps({**document, "output": str(out)}))
    common.note(args, f"{source.name}: {points.vertices.size} feature points -> {out}")
    return 0
