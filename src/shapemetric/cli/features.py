"""``shapemetric features``: well-separated salient feature points (thesis §3.4.5)."""

from __future__ import annotations

import json
from pathlib import Path

from shapemetric.cli import _batch as many
from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts
from shapemetric.mesh.formats import SHAPE_SUFFIXES


def configure(verb: str, p) -> None:
    from shapemetric.saliency.parameters import SEPARATION

    p.description = (
        "Local saliency maxima above the mean maximum, kept greedily at least SEPARATION apart "
        "(geodesic, normalised units). Writes JSON with vertex ids, coordinates (input units) "
        "and saliency. Existing output files are overwritten. " + many.BATCH_RULE + " Each "
        "input then gives OUT_DIR/<its path>.json."
    )
    p.add_argument(
        "mesh", help="triangle mesh or point cloud; or a folder, a glob or a .txt list of them"
    )
    p.add_argument(
        "-o", "--output", required=True, help="JSON file of the points; for many inputs, OUT_DIR"
    )
    p.add_argument(
        "--from-values",
        metavar="VALUES.npy",
        help="use this .npy map (one value per vertex, as `saliency --values` writes) instead "
        "of computing one",
    )
    p.add_argument(
        "--separation", type=float, default=SEPARATION, help="geodesic spacing, normalised units"
    )
    p.add_argument("--render", help="PNG picture with the points marked")
    opts.add_method_options(p)
    many.add_batch_options(p)
    opts.add_json(p)
    opts.add_quiet(p)
    p.set_defaults(run=run)


#: what a folder of inputs is searched for


def run(args) -> int:
    from shapemetric.batch import is_many

    if is_many(args.mesh):
        return run_many(args)
    return run_one(args)


def _settings(args) -> dict:
    """The options of a batch run, JSON-ready (and part of its resume key)."""
    import dataclasses

    from shapemetric.errors import InvalidInputError

    if args.from_values is not None:
        raise InvalidInputError(
            "--from-values: with many inputs the maps are computed; leave it out"
        )
    if args.render is not None:
        raise InvalidInputError("--render: with many inputs no pictures are drawn; leave it out")
    if not 0 < args.separation < float("inf"):
        raise InvalidInputError(f"--separation should be a number > 0, is {args.separation}")
    model = None
    opts.check_memory_option(args, args.method == "learned", "--method learned")
    opts.learned_for(args.method, args.model, args.up)  # fails now, before any work
    if args.method == "learned":
        model = str(common.resolve_model(args.model, "learned").resolve())
    return {
        "method": args.method,
        "parameters": dataclasses.asdict(opts.saliency_parameters(args)),
        "model": model,
        "points": args.samples,
        "separation": args.separation,
        "up": args.up,
        "memory_limit": args.memory_limit,
    }


def run_many(args) -> int:
    from shapemetric.batch import Task

    settings = _settings(args)
    out = many.batch_out_folder(args.output, args.force)
    inputs = many.batch_inputs(args.mesh, SHAPE_SUFFIXES, "meshes", out)
    tasks = [
        Task(
            item.relative.as_posix(),
            (str(item.path),),
            {"points": str(out / item.relative.with_suffix(".json"))},
            settings,
        )
        for item in inputs
    ]
    return many.run_many(args, tasks, features_job, "mesh")


def features_job(inputs, outputs, settings) -> dict:
    """One input of a batch: its feature points as JSON; the summary back."""
    from shapemetric.files import atomic_path
    from shapemetric.mesh import load_shape
    from shapemetric.saliency.features import feature_points
    from shapemetric.saliency.methods import saliency_map
    from shapemetric.saliency.sparse_metric import SaliencyParameters

    model = None
    if settings["model"] is not None:  # read once per worker process
        from shapemetric.learned import load_model

        model = load_model(settings["model"], settings.get("up"))
    shape = load_shape(inputs[0])
    result = saliency_map(
        shape,
        settings["method"],
        SaliencyParameters(**settings["parameters"]),
        model=model,
        points=settings["points"],
        memory_limit=settings.get("memory_limit"),
    )
    points = feature_points(shape, result.values, settings["separation"])
    document = {
        "input": str(inputs[0]),
        "method": settings["method"],
        "separation": settings["separation"],
        "warnings": result.details["warnings"],
        **points.to_json(),
    }
    with atomic_path(outputs["points"]) as temporary:
        temporary.write_text(json.dumps(document, indent=1) + "\n")
    return {
        "method": settings["method"],
        "n_vertices": len(shape.vertices),
        "n_points": int(points.vertices.size),
        "warnings": result.details["warnings"],
    }


def run_one(args) -> int:
    from shapemetric.errors import InvalidInputError
    from shapemetric.files import atomic_path
    from shapemetric.mesh import load_shape
    from shapemetric.saliency.features import feature_points
    from shapemetric.saliency.methods import saliency_map

    source = Path(args.mesh)
    inputs = [source] + ([Path(args.from_values)] if args.from_values else [])
    out = common.output(args.output, ".json", "-o", inputs)
    picture = common.output(args.render, ".png", "--render", inputs)
    if not 0 < args.separation < float("inf"):
        raise InvalidInputError(f"--separation should be a number > 0, is {args.separation}")
    common.check_renderer(picture)
    opts.check_memory_option(
        args, args.method == "learned" and not args.from_values, "--method learned"
    )
    shape = load_shape(source)
    if args.from_values:
        values = opts.vertex_values(Path(args.from_values), len(shape.vertices), "--from-values")
        method, warnings = "values file", []
    else:
        model = opts.learned_for(args.method, args.model, args.up)
        parameters = opts.saliency_parameters(args)
        result = saliency_map(
            shape,
            args.method,
            parameters,
            common.progress(args),
            model,
            args.samples,
            memory_limit=args.memory_limit,
        )
        values, warnings = result.values, result.details["warnings"]
        method = args.method
    points = feature_points(shape, values, args.separation)
    document = {
        "input": str(source),
        "method": method,
        "separation": args.separation,
        "warnings": warnings,
        **points.to_json(),
    }
    with atomic_path(out) as temporary:
        temporary.write_text(json.dumps(document, indent=1) + "\n")
    if picture is not None:
        from shapemetric.viz.render import render_saliency

        render_saliency(picture, shape.vertices, shape.faces, values, markers=points.positions)
    if args.json:
        common.emit(json.dumps({**document, "output": str(out)}))
    common.warn(args, warnings)
    common.note(args, f"{source.name}: {points.vertices.size} feature points -> {out}")
    return 0
