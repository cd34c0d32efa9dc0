"""``shapemetric saliency``: per-vertex saliency of one mesh or point cloud (thesis ch. 3)."""

from __future__ import annotations

import json
from pathlib import Path

from shapemetric.cli import _common as common


def configure(verb: str, p) -> None:
    from shapemetric.viz.colormap import COLOUR_SCALES

    p.description = (
        "Compute per-vertex saliency (thesis chapter 3, the learned metric of chapter 4, or a "
        "baseline) and write a coloured PLY, the values, a picture and/or a JSON summary. "
        "Existing output files are overwritten."
    )
    p.add_argument("mesh", help="triangle mesh or point cloud (PLY, OFF, OBJ, STL, GLB, .npy, ...)")
    p.add_argument("-o", "--output", help="coloured PLY with a per-vertex 'quality' property")
    p.add_argument("--values", help="float32 .npy, one value per input vertex, input order")
    p.add_argument("--render", help="PNG picture of the coloured shape from four sides")
    p.add_argument(
        "--colour-scale",
        choices=COLOUR_SCALES,
        default="linear",
        help="colours of -o and --render (the values are unchanged): 'linear' over [min, max] "
        "or 'rank', each vertex by its rank, which shows the order of a map dominated by a "
        "few peaks",
    )
    common.add_method_options(p)
    common.add_json(p)
    common.add_quiet(p)
    p.set_defaults(run=run)


def run(args) -> int:
    import numpy as np

    from shapemetric.errors import InvalidInputError
    from shapemetric.files import atomic_path
    from shapemetric.mesh import load_shape
    from shapemetric.saliency.methods import saliency_map

    source = Path(args.mesh)
    ply = common.output(args.output, ".ply", "-o", [source])
    values_path = common.output(args.values, ".npy", "--values", [source])
    picture = common.output(args.render, ".png", "--render", [source])
    if not (ply or values_path or picture or args.json):
        raise InvalidInputError("nothing to write: give -o, --values, --render or --json")
    common.check_renderer(picture)
    parameters = common.saliency_parameters(args)
    model = common.learned_model(args.method, args.model)
    shape = load_shape(source)
    result = saliency_map(
        shape,
        args.method,
        parameters,
        progress=common.progress(args),
        model=model,
        points=args.samples,
    )
    values = result.values

    if ply is not None:
        from shapemetric.viz.ply import write_saliency_ply

        write_saliency_ply(ply, shape.vertices, shape.faces, values, scale=args.colour_scale)
    if values_path is not None:
        with atomic_path(values_path) as temporary:
            np.save(temporary, values.astype(np.float32))
    if picture is not None:
        from shapemetric.viz.render import render_saliency

        render_saliency(picture, shape.vertices, shape.faces, values, scale=args.colour_scale)
    if args.json:
        summary = {"input": str(source), "method": args.method, **result.details}
        summary["outputs"] = {
            name: str(path)
            for name, path in (("ply", ply), ("values", values_path), ("render", picture))
            if path is not None
        }
        common.emit(json.dumps(summary))
    common.note(
        args,
        f"{source.name}: {len(shape.vertices)} vertices, method {args.method}, "
        f"{result.seconds:.2f} s",
    )
    return 0
