"""``shapemetric viewpoint``: the views of a mesh that show the most saliency (Lee et al. 2005)."""

from __future__ import annotations

import json
from pathlib import Path

from shapemetric.cli import _batch as many
from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts
from shapemetric.mesh.formats import SHAPE_SUFFIXES

#: the signed axes --up may name
UP_AXES = ("x", "y", "z", "-x", "-y", "-z")


def configure(verb: str, p) -> None:
    from shapemetric.saliency.parameters import METHODS
    from shapemetric.saliency.parameters import VIEW_CANDIDATES as CANDIDATES
    from shapemetric.saliency.parameters import VIEW_RESOLUTION as RESOLUTION
    from shapemetric.saliency.parameters import VIEW_SEPARATION as SEPARATION
    from shapemetric.viz.colormap import COLOUR_SCALES

    p.description = (
        "The camera directions around a triangle mesh from which the most saliency is seen: "
        "saliency times projected area summed over the image, the surface hidden from the "
        "camera left out (Lee et al. 2005, 'Mesh saliency', §6). Writes a PNG of the views "
        "with a colour bar and their cameras as JSON beside it. Existing output files are "
        "overwritten. " + many.BATCH_RULE + " Each input then gives OUT_DIR/<its path>.png "
        "and .json."
    )
    p.add_argument(
        "mesh", help="triangle mesh (PLY, OFF, OBJ, ...); or a folder, a glob or a .txt list"
    )
    p.add_argument(
        "-o",
        "--output",
        help="PNG picture of the views, best first; the cameras go to the same name with "
        ".json; for many inputs, OUT_DIR",
    )
    p.add_argument(
        "--saliency",
        default="ours",
        metavar="METHOD|VALUES.npy",
        help="the map the views show: a method ("
        + ", ".join(METHODS)
        + "; as `saliency --method`) or a .npy file of one value per vertex (as `saliency "
        "--values` writes)",
    )
    p.add_argument(
        "--model",
        help="model folder of method 'learned'; the bundled learned-metric when not given",
    )
    p.add_argument("--seed", type=opts.non_negative, default=0, help="the saliency's seed")
    p.add_argument("--n", type=opts.positive, default=1, help="distinct views wanted")
    p.add_argument(
        "--separation",
        type=float,
        default=SEPARATION,
        help="least angle between two views, degrees",
    )
    p.add_argument(
        "--candidates",
        type=opts.positive,
        default=CANDIDATES,
        help="directions scored on the sphere before the best are refined",
    )
    p.add_argument(
        "--resolution",
        type=opts.positive,
        default=RESOLUTION,
        help="pixels a side of the depth buffer that decides what each view sees",
    )
    p.add_argument(
        "--up",
        choices=UP_AXES,
        default=None,
        help="the mesh's up axis: the pictures' up (default: y); with --saliency learned, "
        "also the learned metric's (default: the model's)",
    )
    p.add_argument(
        "--colour-scale",
        choices=COLOUR_SCALES,
        default=COLOUR_SCALES[0],
        help="colours of the picture (the views do not depend on it)",
    )
    many.add_batch_options(p)
    opts.add_json(p)
    opts.add_quiet(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from shapemetric.batch import is_many

    _check_settings(args)
    if is_many(args.mesh):
        return run_many(args)
    return run_one(args)


def _check_settings(args) -> None:
    """The view options, checked before any work (the library's own checks)."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.saliency.viewpoint import check_settings

    try:
        check_settings(args.n, args.separation, args.candidates, args.resolution)
    except InvalidInputError as error:
        message = str(error)
        for field in ("n", "separation", "candidates", "resolution"):
            if message.startswith(field + " "):
                message = f"--{field}" + message[len(field) :]
                break
        raise InvalidInputError(message) from None


def _method(args) -> str | None:
    """The --saliency method, or None for a values file (checked: a known name or a .npy)."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.saliency.parameters import METHODS

    if args.saliency not in METHODS and Path(args.saliency).suffix.lower() != ".npy":
        raise InvalidInputError(
            f"--saliency {args.saliency}: neither a method ({', '.join(METHODS)}) nor a .npy "
            "file of values"
        )
    if args.model is not None and args.saliency != "learned":
        raise InvalidInputError("--model is used by --saliency learned only")
    return args.saliency if args.saliency in METHODS else None


def _up(args):
    from shapemetric.learned.up import direction

    return direction(args.up or "y")


def _settings(args) -> dict:
    """The options of a batch run, JSON-ready (and part of its resume key)."""
    from shapemetric.errors import InvalidInputError

    method = _method(args)
    if method is None:
        raise InvalidInputError(
            "--saliency VALUES.npy: with many inputs the maps are computed; name a method"
        )
    opts.learned_for(method, args.model, args.up if method == "learned" else None)
    model = None
    if method == "learned":
        model = str(common.resolve_model(args.model, "learned").resolve())
    return {
        "saliency": method,
        "seed": args.seed,
        "model": model,
        "n": args.n,
        "separation": args.separation,
        "candidates": args.candidates,
        "resolution": args.resolution,
        "up": args.up,
        "colour_scale": args.colour_scale,
    }


def run_many(args) -> int:
    from shapemetric.batch import Task

    settings = _settings(args)
    common.check_renderer(Path("picture.png"))
    out = many.batch_out_folder(args.output, args.force)
    inputs = many.batch_inputs(args.mesh, SHAPE_SUFFIXES, "meshes", out)
    tasks = [
        Task(
            item.relative.as_posix(),
            (str(item.path),),
            {
                "render": str(out / item.relative.with_suffix(".png")),
                "cameras": str(out / item.relative.with_suffix(".json")),
            },
            settings,
        )
        for item in inputs
    ]
    return many.run_many(args, tasks, viewpoint_job, "mesh")


def viewpoint_job(inputs, outputs, settings) -> dict:
    """One input of a batch: its views' picture and cameras; the summary back."""
    from shapemetric.learned.up import direction

    model = None
    if settings["model"] is not None:  # read once per worker process
        from shapemetric.learned import load_model

        model = load_model(settings["model"], settings.get("up"))
    shape = _mesh(inputs[0])
    values, warnings = _saliency(shape, settings["saliency"], settings["seed"], model, False)
    document, best = _views(
        inputs[0], shape, values, settings["saliency"], warnings, settings,
        direction(settings["up"] or "y"),
    )  # fmt: skip
    _write(outputs["render"], outputs["cameras"], shape, values, best, document, settings)
    return {
        "saliency": settings["saliency"],
        "n_views": document["n_views"],
        "best_score": document["views"][0]["score"],
        "warnings": document["warnings"],
    }


def _mesh(path):
    """The mesh at ``path``; a point cloud is refused before any work."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.mesh import load_shape

    shape = load_shape(path)
    if shape.is_point_cloud:
        raise InvalidInputError(
            f"{path}: a point cloud (no faces): viewpoint needs a triangle mesh, whose "
            "surface can hide itself"
        )
    return shape


def _saliency(shape, method, seed, model, progress):
    from shapemetric.saliency.methods import saliency_map
    from shapemetric.saliency.parameters import SaliencyParameters

    result = saliency_map(shape, method, SaliencyParameters(seed=seed), progress, model)
    return result.values, list(result.details["warnings"])


def _views(source, shape, values, label, warnings, settings, up):
    from shapemetric.saliency.viewpoint import best_views

    best = best_views(
        shape,
        None,
        values,
        n=settings["n"],
        separation=settings["separation"],
        candidates=settings["candidates"],
        resolution=settings["resolution"],
        up=up,
    )
    document = {
        "input": str(source),
        "saliency": label,
        "up": settings["up"] or "y",
        "warnings": warnings + best.warnings,
        **best.to_json(),
    }
    return document, best


def _write(picture, cameras, shape, values, best, document, settings) -> None:
    from shapemetric.files import atomic_path
    from shapemetric.viz.render import render_views

    titles = [
        f"view {i + 1}: visible saliency {view.score:.3g}" for i, view in enumerate(best.views)
    ]
    render_views(
        picture,
        shape.vertices,
        shape.faces,
        values,
        best.views,
        scale=settings["colour_scale"],
        titles=titles,
    )
    with atomic_path(cameras) as temporary:
        Path(temporary).write_text(json.dumps(document, indent=1) + "\n")


def run_one(args) -> int:
    from shapemetric.errors import InvalidInputError

    source = Path(args.mesh)
    method = _method(args)
    inputs = [source] + ([Path(args.saliency)] if method is None else [])
    picture = common.output(args.output, ".png", "-o", inputs)
    cameras = None
    if picture is not None:
        cameras = common.output(str(picture.with_suffix(".json")), ".json", "-o", inputs)
    if not (picture or args.json):
        raise InvalidInputError("nothing to write: give -o VIEW.png or --json")
    common.check_renderer(picture)
    model = None
    if method is not None:
        model = opts.learned_for(method, args.model, args.up if method == "learned" else None)
    shape = _mesh(source)
    if method is None:
        values, warnings = (
            opts.vertex_values(Path(args.saliency), len(shape.vertices), "--saliency"),
            [],
        )
    else:
        values, warnings = _saliency(shape, method, args.seed, model, common.progress(args))
    settings = {
        "n": args.n,
        "separation": args.separation,
        "candidates": args.candidates,
        "resolution": args.resolution,
        "up": args.up,
        "colour_scale": args.colour_scale,
    }
    document, best = _views(
        source, shape, values, method or str(args.saliency), warnings, settings, _up(args)
    )
    if picture is not None:
        _write(picture, cameras, shape, values, best, document, settings)
    if args.json:
        outputs = {} if picture is None else {"render": str(picture), "cameras": str(cameras)}
        common.emit(json.dumps({**document, "outputs": outputs}))
    common.warn(args, document["warnings"])
    top = best.views[0]
    common.note(
        args,
        f"{source.name}: {len(best.views)} view(s), best from direction "
        f"({', '.join(f'{x:.2f}' for x in top.direction)}), visible saliency {top.score:.3g}"
        + (f" -> {picture}" if picture is not None else ""),
    )
    return 0
