"""``shapemetric simplify``: fewer faces, detail kept where saliency is high (Lee et al. 2005)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from shapemetric.cli import _batch as many
from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts
from shapemetric.mesh.formats import SHAPE_SUFFIXES

#: --saliency's name for plain quadric-error decimation
NONE = "none"


def face_count(text: str):
    """--faces: a whole number of faces (>= 4) or a share in (0, 1) of the input's."""
    from shapemetric.saliency.parameters import MIN_FACES

    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if 0 < value < 1:
        return value
    if value >= MIN_FACES and value == int(value):
        return int(value)
    raise argparse.ArgumentTypeError(
        f"expected a number of faces (a whole number >= {MIN_FACES}) or a share in (0, 1), "
        f"got {text!r}"
    )


def configure(verb: str, p) -> None:
    from shapemetric.saliency.parameters import ALPHA_PERCENTILE, AMPLIFICATION, METHODS
    from shapemetric.viz.colormap import COLOUR_SCALES

    p.description = (
        "Simplify a triangle mesh by quadric-error edge collapse (Garland and Heckbert 1997), "
        f"the cost of each vertex multiplied by 1 + A(S) for its saliency S scaled to [0, 1]: "
        f"A(S) = {AMPLIFICATION:g} S at or above the {ALPHA_PERCENTILE:g}th percentile, S below "
        "(Lee et al. 2005, 'Mesh saliency', §5), so that salient regions keep their detail. "
        "The mesh stays manifold and no face flips. Writes a PLY whose vertices carry the "
        "saliency as 'quality' (as `saliency -o` does) and as colours. Existing output files "
        "are overwritten. " + many.BATCH_RULE + " Each input then gives OUT_DIR/<its path>.ply."
    )
    p.add_argument(
        "mesh", help="triangle mesh (PLY, OFF, OBJ, ...); or a folder, a glob or a .txt list"
    )
    p.add_argument(
        "-o", "--output", required=True, help="the simplified mesh, .ply; for many inputs, OUT_DIR"
    )
    p.add_argument(
        "--faces",
        type=face_count,
        required=True,
        metavar="N",
        help="faces to keep: a count (at least 4, below the mesh's), or a share in (0, 1) of "
        "the mesh's faces, e.g. 0.1",
    )
    p.add_argument(
        "--saliency",
        default="ours",
        metavar="METHOD|none|VALUES.npy",
        help="the map that keeps detail: a method ("
        + ", ".join(METHODS)
        + "; as `saliency --method`), 'none' for plain quadric-error decimation, or a .npy "
        "file of one value >= 0 per vertex (as `saliency --values` writes)",
    )
    p.add_argument(
        "--model",
        help="model folder of --saliency learned; the bundled learned-metric when not given",
    )
    p.add_argument("--seed", type=opts.non_negative, default=0, help="the saliency's seed")
    opts.add_up(p)
    p.add_argument(
        "--colour-scale",
        choices=COLOUR_SCALES,
        default=COLOUR_SCALES[0],
        help="colours of the output's vertices (the 'quality' values are unchanged)",
    )
    many.add_batch_options(p)
    opts.add_json(p)
    opts.add_quiet(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from shapemetric.batch import is_many

    if is_many(args.mesh):
        return run_many(args)
    return run_one(args)


def _method(args) -> str | None:
    """The --saliency method or 'none', or None for a values file; the learned-only options
    checked against it."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.saliency.parameters import METHODS

    if args.saliency in METHODS or args.saliency == NONE:
        method = args.saliency
    elif Path(args.saliency).suffix.lower() == ".npy":
        method = None
    else:
        raise InvalidInputError(
            f"--saliency {args.saliency}: neither a method ({', '.join(METHODS)}), nor "
            f"{NONE}, nor a .npy file of values"
        )
    if method != "learned":
        for given, option in ((args.model, "--model"), (args.up, "--up")):
            if given is not None:
                raise InvalidInputError(f"{option} is used by --saliency learned only")
    return method


def _mesh(path):
    """The mesh at ``path``; a point cloud is refused before any work."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.mesh import load_shape

    shape = load_shape(path)
    if shape.is_point_cloud:
        raise InvalidInputError(f"{path}: a point cloud (no faces): simplify needs a triangle mesh")
    return shape


def _target(shape, faces) -> int:
    """The faces asked for, checked against the mesh (the library's check, named --faces)."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.saliency.simplify import face_target

    try:
        return face_target(shape, faces)
    except InvalidInputError as error:
        raise InvalidInputError(f"--faces {faces}: {error}") from None


def _saliency(shape, method, seed, model, progress):
    """The per-vertex map of ``method`` (None for 'none') and its warnings."""
    if method == NONE:
        return None, []
    from shapemetric.saliency.methods import saliency_map
    from shapemetric.saliency.parameters import SaliencyParameters

    result = saliency_map(shape, method, SaliencyParameters(seed=seed), progress, model)
    return result.values, list(result.details["warnings"])


def _simplify(shape, target, values, out: Path, colour_scale: str):
    """The simplified mesh, written to ``out``."""
    from shapemetric.saliency.simplify import simplify_shape

    result = simplify_shape(shape, target, values)
    if result.values is None:
        from shapemetric.viz.ply import write_mesh_ply

        write_mesh_ply(out, result.vertices, result.faces)
    else:
        from shapemetric.viz.ply import write_saliency_ply

        write_saliency_ply(out, result.vertices, result.faces, result.values, scale=colour_scale)
    return result


def _summary(shape, result, saliency: str, warnings) -> dict:
    summary = {
        "saliency": saliency,
        "input_vertices": int(len(shape.vertices)),
        "input_faces": int(len(shape.faces)),
        **result.summary(),
        "warnings": list(warnings),
    }
    if not result.reached:
        summary["warnings"].append(
            f"stopped at {len(result.faces)} faces: every further collapse would break the "
            "manifold or flip a face"
        )
    return summary


def _settings(args) -> dict:
    """The options of a batch run, JSON-ready (and part of its resume key)."""
    from shapemetric.errors import InvalidInputError

    method = _method(args)
    if method is None:
        raise InvalidInputError(
            "--saliency VALUES.npy: with many inputs the maps are computed; name a method "
            f"or {NONE}"
        )
    model = None
    if method == "learned":
        opts.learned_for(method, args.model, args.up)  # fails now, before any work
        model = str(common.resolve_model(args.model, "learned").resolve())
    return {
        "saliency": method,
        "faces": args.faces,
        "seed": args.seed,
        "model": model,
        "up": args.up,
        "colour_scale": args.colour_scale,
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
            {"ply": str(out / item.relative.with_suffix(".ply"))},
            settings,
        )
        for item in inputs
    ]
    return many.run_many(args, tasks, simplify_job, "mesh")


def simplify_job(inputs, outputs, settings) -> dict:
    """One input of a batch: its simplified PLY; the summary back."""
    model = None
    if settings["model"] is not None:  # read once per worker process
        from shapemetric.learned import load_model

        model = load_model(settings["model"], settings.get("up"))
    shape = _mesh(inputs[0])
    target = _target(shape, settings["faces"])
    values, warnings = _saliency(shape, settings["saliency"], settings["seed"], model, False)
    result = _simplify(shape, target, values, Path(outputs["ply"]), settings["colour_scale"])
    return _summary(shape, result, settings["saliency"], warnings)


def run_one(args) -> int:
    source = Path(args.mesh)
    method = _method(args)
    inputs = [source] + ([Path(args.saliency)] if method is None else [])
    out = common.output(args.output, ".ply", "-o", inputs)
    model = None
    if method == "learned":
        model = opts.learned_for(method, args.model, args.up)
    shape = _mesh(source)
    target = _target(shape, args.faces)
    if method is None:
        values, warnings = (
            opts.vertex_values(
                Path(args.saliency), len(shape.vertices), "--saliency", non_negative=True
            ),
            [],
        )
    else:
        values, warnings = _saliency(shape, method, args.seed, model, common.progress(args))
    result = _simplify(shape, target, values, out, args.colour_scale)
    summary = _summary(shape, result, method or str(args.saliency), warnings)
    if args.json:
        common.emit(json.dumps({"input": str(source), "output": str(out), **summary}))
    common.warn(args, summary["warnings"])
    common.note(
        args,
        f"{source.name}: {summary['input_faces']} -> {summary['faces']} faces "
        f"({summary['vertices']} vertices), saliency {summary['saliency']}, "
        f"{result.seconds:.2f} s -> {out}",
    )
    return 0
