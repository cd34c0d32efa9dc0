"""``shapemetric saliency``: per-vertex saliency of one mesh or point cloud (thesis ch. 3)."""

from __future__ import annotations

import json
from pathlib import Path

from shapemetric.cli import _batch as many
from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts
from shapemetric.mesh.formats import SHAPE_SUFFIXES


def configure(verb: str, p) -> None:
    from shapemetric.viz.colormap import COLOUR_SCALES

    p.description = (
        "Compute per-vertex saliency (thesis chapter 3, the learned metric of chapter 4, or a "
        "baseline) and write a coloured PLY, the values, a picture and/or a JSON summary. "
        "Existing output files are overwritten. " + many.BATCH_RULE + " Each input then "
        "gives OUT_DIR/<its path>.ply (coloured) and .npy (values)."
    )
    p.add_argument(
        "mesh",
        help="triangle mesh or point cloud (PLY, OFF, OBJ, STL, GLB, .npy, ...); or a folder, "
        "a glob or a .txt list of them",
    )
    p.add_argument(
        "-o",
        "--output",
        help="coloured PLY with a per-vertex 'quality' property; for many inputs, OUT_DIR",
    )
    p.add_argument("--values", help="float32 .npy, one value per input vertex, input order")
    p.add_argument("--render", help="PNG picture of the coloured shape from four sides")
    p.add_argument(
        "--colour-scale",
        choices=COLOUR_SCALES,
        default=COLOUR_SCALES[0],
        help="colours of -o and --render (the values are unchanged): 'robust' spans the 2nd to "
        "98th percentile, so that a few peaks do not leave the rest dark; 'linear' [min, max]; "
        "'rank', each vertex by its rank",
    )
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


def method_settings(args) -> dict:
    """The method options of a batch run, JSON-ready (and part of its resume key)."""
    import dataclasses

    parameters = opts.saliency_parameters(args)
    opts.check_memory_option(args, args.method == "learned", "--method learned")
    model = None
    if args.method == "learned":
        opts.learned_for(args.method, args.model)  # fails now, before any work
        model = str(common.resolve_model(args.model, "learned").resolve())
    elif args.model is not None or args.up is not None:
        opts.learned_for(args.method, args.model, args.up)  # the one-line refusal
    return {
        "method": args.method,
        "parameters": dataclasses.asdict(parameters),
        "model": model,
        "points": args.samples,
        "up": args.up,
        "memory_limit": args.memory_limit,
    }


def run_many(args) -> int:
    from shapemetric.batch import Task
    from shapemetric.errors import InvalidInputError

    for given, option in ((args.values, "--values"), (args.render, "--render")):
        if given is not None:
            raise InvalidInputError(
                f"{option}: with many inputs each one gives OUT_DIR/<its path>.ply and .npy; "
                f"leave {option} out"
            )
    out = many.batch_out_folder(args.output, args.force)
    inputs = many.batch_inputs(args.mesh, SHAPE_SUFFIXES, "meshes", out)
    settings = {**method_settings(args), "colour_scale": args.colour_scale}
    tasks = [
        Task(
            item.relative.as_posix(),
            (str(item.path),),
            {
                "ply": str(out / item.relative.with_suffix(".ply")),
                "values": str(out / item.relative.with_suffix(".npy")),
            },
            settings,
        )
        for item in inputs
    ]
    return many.run_many(args, tasks, saliency_job, "mesh")


def saliency_job(inputs, outputs, settings) -> dict:
    """One input of a batch: the map, its coloured PLY and values; the JSON summary back."""
    import numpy as np

    from shapemetric.files import atomic_path
    from shapemetric.mesh import load_shape
    from shapemetric.saliency.methods import saliency_map
    from shapemetric.saliency.sparse_metric import SaliencyParameters
    from shapemetric.viz.ply import write_saliency_ply

    shape = load_shape(inputs[0])
    result = saliency_map(
        shape,
        settings["method"],
        SaliencyParameters(**settings["parameters"]),
        model=_model(settings["model"], settings.get("up")),
        points=settings["points"],
        memory_limit=settings.get("memory_limit"),
    )
    write_saliency_ply(
        outputs["ply"], shape.vertices, shape.faces, result.values, scale=settings["colour_scale"]
    )
    with atomic_path(outputs["values"]) as temporary:
        np.save(temporary, result.values.astype(np.float32))
    return {"method": settings["method"], **result.details}


def _model(folder: str | None, up: str | None = None):
    """The learned model of a batch (read once per worker process), reading shapes as
    ``up``-up."""
    if folder is None:
        return None
    from shapemetric.learned import load_model

    return load_model(folder, up)


def run_one(args) -> int:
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
    parameters = opts.saliency_parameters(args)
    opts.check_memory_option(args, args.method == "learned", "--method learned")
    model = opts.learned_for(args.method, args.model, args.up)
    shape = load_shape(source)
    result = saliency_map(
        shape,
        args.method,
        parameters,
        progress=common.progress(args),
        model=model,
        points=args.samples,
        memory_limit=args.memory_limit,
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
    common.warn(args, result.details.get("warnings", ()))
    common.note(
        args,
        f"{source.name}: {len(shape.vertices)} vertices, method {args.method}, "
        f"{result.seconds:.2f} s",
    )
    return 0
