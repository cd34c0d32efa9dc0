"""Command line: parse arguments, call the library, write results. No logic of its own."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from shapemetric.errors import InvalidInputError
from shapemetric.viz.colormap import COLOUR_SCALES

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line, exit status 2."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _float_list(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one number")
    return values


def _name_list(text: str) -> tuple[str, ...]:
    names = tuple(part.strip() for part in text.split(",") if part.strip())
    if not names:
        raise argparse.ArgumentTypeError("expected at least one name")
    return names


def _output(path: str | None, suffix: str, option: str, inputs: list[Path]) -> Path | None:
    if path is None:
        return None
    out = Path(path)
    if out.suffix.lower() != suffix:
        raise InvalidInputError(f"{option} {out}: the file name should end in {suffix}")
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise InvalidInputError(f"{option} {out}: the folder {out.parent} does not exist")
    if out.exists() and not out.is_file():
        raise InvalidInputError(f"{option} {out}: exists and is not a file")
    if not os.access(out.parent if str(out.parent) else Path("."), os.W_OK):
        raise InvalidInputError(f"{option} {out}: the folder {out.parent} is not writable")
    if any(out.resolve() == p.resolve() for p in inputs):
        raise InvalidInputError(f"{option} {out}: refusing to overwrite the input")
    return out


def _check_renderer(picture: Path | None) -> None:
    if picture is not None:
        from shapemetric.viz.render import _import_pyvista

        _import_pyvista()


def _add_method_options(p) -> None:
    from shapemetric.saliency.methods import METHODS

    p.add_argument(
        "--method",
        choices=tuple(METHODS),
        default="ours",
        help="saliency method: " + "; ".join(f"{k}: {v}" for k, v in METHODS.items()),
    )
    p.add_argument(
        "--model", help="trained model folder of method 'learned' (shapemetric learn train)"
    )
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help="surface samples N (default 5000); for 'learned', the points of each draw its "
        "metric is built on (default: the model's, 20000 for models trained since 2026-12-17)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--sparsity", type=float, default=0.2, help="mu, fraction of salient samples (default 0.2)"
    )
    p.add_argument(
        "--scales",
        type=_float_list,
        default=None,
        help="region radii, normalised units (default 0.02,0.04,0.06,0.08,0.1)",
    )
    p.add_argument(
        "--sigma", type=float, default=0.02, help="vertex interpolation width (default 0.02)"
    )
    p.add_argument("--grid", type=int, default=256, help="distance-field resolution (default 256)")
    p.add_argument(
        "--continuation",
        type=float,
        default=0.0,
        help="support shrink factor in (0, 1) for the truncated power method; 0, the "
        "default, truncates at once as the thesis does",
    )


def _parameters(args):
    from shapemetric.saliency import SaliencyParameters

    overrides = {} if args.scales is None else {"scales": args.scales}
    if args.samples is not None:
        overrides["n_samples"] = args.samples
    return SaliencyParameters(
        seed=args.seed,
        sparsity=args.sparsity,
        sigma=args.sigma,
        grid=args.grid,
        continuation=args.continuation or None,
        **overrides,
    )


def _learned_model(methods, folder):
    """The model that method 'learned' needs (None when no method asks for one)."""
    names = [methods] if isinstance(methods, str) else list(methods)
    if "learned" not in names:
        if folder is not None:
            raise InvalidInputError("--model is used by method 'learned' only")
        return None
    if folder is None:
        raise InvalidInputError(
            "method 'learned' needs --model MODEL_DIR (from shapemetric learn train)"
        )
    try:
        from shapemetric.learned.store import load_model
    except ImportError:
        raise InvalidInputError(
            "method 'learned' needs torch: pip install 'shapemetric[torch]'"
        ) from None
    return load_model(folder)


def _add_saliency(commands) -> None:
    p = commands.add_parser(
        "saliency",
        help="per-vertex saliency of a mesh or point cloud (thesis ch. 3)",
        description="Compute per-vertex saliency (thesis chapter 3, or a baseline) and write "
        "a coloured PLY, the values, a picture and/or a JSON summary.",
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
        "(default) or 'rank', each vertex by its rank, which shows the order of a map "
        "dominated by a few peaks",
    )
    _add_method_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object to stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_run_saliency)


def _run_saliency(args) -> int:
    from shapemetric.files import atomic_path
    from shapemetric.mesh import load_shape
    from shapemetric.saliency.methods import saliency_map

    source = Path(args.mesh)
    ply = _output(args.output, ".ply", "-o", [source])
    values_path = _output(args.values, ".npy", "--values", [source])
    picture = _output(args.render, ".png", "--render", [source])
    if not (ply or values_path or picture or args.json):
        raise InvalidInputError("nothing to write: give -o, --values, --render or --json")
    _check_renderer(picture)
    parameters = _parameters(args)
    model = _learned_model(args.method, args.model)
    shape = load_shape(source)
    result = saliency_map(
        shape,
        args.method,
        parameters,
        progress=not (args.json or args.quiet),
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
        print(json.dumps(summary))
    elif not args.quiet:
        print(
            f"{source.name}: {len(shape.vertices)} vertices, method {args.method}, "
            f"{result.seconds:.2f} s",
            file=sys.stderr,
        )
    return 0


def _add_features(commands) -> None:
    p = commands.add_parser(
        "features",
        help="well-separated salient feature points of a mesh (thesis §3.4.5)",
        description="Local saliency maxima above the mean maximum, kept greedily at least "
        "SEPARATION apart (geodesic, normalised units). Writes JSON with vertex ids, "
        "coordinates (input units) and saliency.",
    )
    p.add_argument("mesh", help="triangle mesh or point cloud")
    p.add_argument("-o", "--output", required=True, help="JSON file of the points")
    p.add_argument("--values", help="use this .npy map (one value per vertex) instead of computing")
    p.add_argument("--separation", type=float, default=0.15, help="geodesic spacing (0.15)")
    p.add_argument("--render", help="PNG picture with the points marked")
    _add_method_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_run_features)


def _run_features(args) -> int:
    from shapemetric.files import atomic_path
    from shapemetric.mesh import load_shape
    from shapemetric.saliency.features import feature_points
    from shapemetric.saliency.methods import saliency_map

    source = Path(args.mesh)
    inputs = [source] + ([Path(args.values)] if args.values else [])
    out = _output(args.output, ".json", "-o", inputs)
    picture = _output(args.render, ".png", "--render", inputs)
    _check_renderer(picture)
    shape = load_shape(source)
    if args.values:
        values = _load_values(Path(args.values), len(shape.vertices))
        method = "values file"
    else:
        model = _learned_model(args.method, args.model)
        values = saliency_map(
            shape, args.method, _parameters(args), not args.quiet, model, args.samples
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
    if not args.quiet:
        print(f"{source.name}: {points.vertices.size} feature points -> {out}", file=sys.stderr)
    return 0


def _load_values(path: Path, n_vertices: int) -> np.ndarray:
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such file")
    try:
        values = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise InvalidInputError(f"{path}: not a readable .npy array ({exc})") from None
    values = np.asarray(values, dtype=np.float64).ravel()
    if values.size != n_vertices:
        raise InvalidInputError(
            f"{path}: {values.size} values but the mesh has {n_vertices} vertices"
        )
    return values


def _add_evaluate(commands) -> None:
    p = commands.add_parser(
        "evaluate", help="measure saliency methods on benchmark data and under corruption"
    )
    tasks = p.add_subparsers(dest="task", required=True, parser_class=_Parser)

    s = tasks.add_parser(
        "saliency",
        help="AUC (over blur scales), LCC and NSS of methods on a saliency data set",
        description="Run each method on every shape of a data set and compare with the human "
        "data. Writes OUT/results.json, OUT/report.md and PNG plots.",
    )
    s.add_argument("--dataset", required=True, help="data set kind: vr-gaze")
    s.add_argument("directory", help="the data set's folder")
    s.add_argument("--methods", type=_name_list, default=("ours", "mc", "ms", "si"))
    s.add_argument("--out", required=True, help="output folder (created if missing)")
    s.add_argument("--limit", type=int, default=None, help="only the first N shapes (by name)")
    s.add_argument("--seed", type=int, default=0, help="random seed of 'ours' (default 0)")
    s.add_argument("--model", help="trained model folder, for method 'learned'")
    s.add_argument(
        "--samples",
        type=int,
        default=None,
        help="samples of 'ours' (default 5000) and points of each draw of 'learned' (default: "
        "the model's)",
    )
    s.add_argument(
        "--split",
        choices=("all", "train", "validation"),
        default="all",
        help="for vr-gaze, only the learned metric's training or validation shapes",
    )
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(run=_run_evaluate_saliency)

    r = tasks.add_parser(
        "robustness",
        help="how much each method's map changes under noise, simplification, holes, ...",
        description="For each mesh, method and corruption, the LCC between the map of the "
        "original and the map of the corrupted mesh carried back by nearest neighbour. "
        "Writes OUT/robustness.json and OUT/robustness.md.",
    )
    r.add_argument("meshes", nargs="+", help="meshes to corrupt")
    r.add_argument("--methods", type=_name_list, default=("ours", "mc", "ms", "si"))
    r.add_argument("--out", required=True, help="output folder (created if missing)")
    r.add_argument("--seed", type=int, default=0, help="seed of the corruptions (default 0)")
    r.add_argument("--model", help="trained model folder, for method 'learned'")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(run=_run_evaluate_robustness)

    from shapemetric.cli_matching import add_evaluate_matching

    add_evaluate_matching(tasks)


def _out_folder(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out {out}: exists and is not a folder")
    if not out.parent.is_dir():
        raise InvalidInputError(f"--out {out}: the folder {out.parent} does not exist")
    return out


def _checked_methods(names) -> list[str]:
    from shapemetric.saliency.methods import check_method

    return [check_method(name) for name in names]


def _run_evaluate_saliency(args) -> int:
    from shapemetric.evaluate.saliency_benchmark import DATASETS, evaluate_dataset, write_report

    methods = _checked_methods(args.methods)
    if args.seed < 0:
        raise InvalidInputError(f"--seed should be >= 0, is {args.seed}")
    if args.dataset not in DATASETS:
        raise InvalidInputError(
            f"unknown dataset {args.dataset!r}; choose from {', '.join(DATASETS)}"
        )
    out = _out_folder(args.out)
    model = _learned_model(methods, args.model)
    shapes = DATASETS[args.dataset](Path(args.directory))
    if args.split != "all":
        from shapemetric.learned.data import gaze_split

        keep = set(gaze_split([s.name for s in shapes])[args.split == "validation"])
        shapes = [s for s in shapes if s.name in keep]
    if args.limit is not None:
        shapes = shapes[: max(args.limit, 0)]
    results = evaluate_dataset(
        shapes,
        methods,
        args.dataset,
        seed=args.seed,
        progress=not args.quiet,
        model=model,
        samples=args.samples,
    )
    results["split"] = args.split
    out.mkdir(exist_ok=True)
    write_report(results, out)
    if not args.quiet:
        print(f"wrote {out / 'results.json'} and {out / 'report.md'}", file=sys.stderr)
    return 0


def _run_evaluate_robustness(args) -> int:
    from shapemetric.evaluate.robustness import evaluate_robustness, write_robustness
    from shapemetric.mesh import load_shape

    methods = _checked_methods(args.methods)
    if args.seed < 0:
        raise InvalidInputError(f"--seed should be >= 0, is {args.seed}")
    out = _out_folder(args.out)
    model = _learned_model(methods, args.model)
    stems = [Path(m).stem for m in args.meshes]
    if len(set(stems)) < len(stems):
        raise InvalidInputError("two meshes share a file name; rename one (results are by name)")
    shapes = {Path(m).stem: load_shape(m) for m in args.meshes}
    if any(shape.is_point_cloud for shape in shapes.values()):
        raise InvalidInputError("robustness needs triangle meshes, not point clouds")
    results = evaluate_robustness(
        shapes, methods, seed=args.seed, progress=not args.quiet, model=model
    )
    out.mkdir(exist_ok=True)
    write_robustness(results, out)
    if not args.quiet:
        print(f"wrote {out / 'robustness.json'} and {out / 'robustness.md'}", file=sys.stderr)
    return 0


#: photos build-prior reads; beautify reads and writes only the formats it can write back
READABLE_IMAGES = (".jpg", ".jpeg", ".png", ".webp", ".bmp", ".tif", ".tiff")
WRITABLE_IMAGES = {".jpg": "JPEG", ".jpeg": "JPEG", ".png": "PNG", ".webp": "WEBP"}


def _parse_weights(items: list[str] | None) -> dict[str, float]:
    from shapemetric.face.parts import part_weights

    weights: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise InvalidInputError(f"--weight {item!r}: expected PART=VALUE, e.g. eyes=0.5")
        try:
            weights[name.strip()] = float(value)
        except ValueError:
            raise InvalidInputError(f"--weight {item!r}: {value!r} is not a number") from None
    part_weights(weights)  # validates names and ranges
    return weights


def _add_face(commands) -> None:
    p = commands.add_parser("face", help="facial landmarks and face priors (thesis ch. 5)")
    tasks = p.add_subparsers(dest="task", required=True, parser_class=_Parser)

    lm = tasks.add_parser(
        "landmarks",
        help="the 68 iBUG landmarks of every face in a photo",
        description="Detect faces (dlib HOG) and their 68 landmarks, in pixels, 0-based.",
    )
    lm.add_argument("image", help="a photo (JPEG, PNG, WEBP, ...)")
    lm.add_argument("--json", action="store_true", help="print one JSON object to stdout")
    lm.set_defaults(run=_run_landmarks)

    bp = tasks.add_parser(
        "build-prior",
        help="build a face prior (PCA of face metrics) from landmarks or photos",
        description="PCA (95 %% of the variance) of the projection metrics of a face "
        "collection, with the adaptive mean-shift bandwidths; written as .npz.",
    )
    source = bp.add_mutually_exclusive_group(required=True)
    source.add_argument("--landmarks", help="folder of iBUG .pts files, searched recursively")
    source.add_argument("--images", help="folder of photos; landmarks are detected")
    bp.add_argument("-o", "--output", required=True, help="prior file (.npz)")
    bp.add_argument("--quiet", action="store_true", help="no progress bar")
    bp.set_defaults(run=_run_build_prior)


def _run_landmarks(args) -> int:
    from shapemetric.face.image_io import read_image
    from shapemetric.face.landmarks import detect_faces

    photo = read_image(Path(args.image))
    faces = detect_faces(photo.pixels)
    document = {
        "input": args.image,
        "width": int(photo.pixels.shape[1]),
        "height": int(photo.pixels.shape[0]),
        "faces": [
            {"box": [float(v) for v in face.box], "landmarks": face.landmarks.tolist()}
            for face in faces
        ],
    }
    if args.json:
        print(json.dumps(document))
    else:
        print(f"{args.image}: {len(faces)} face(s)", file=sys.stderr)
    return 0


def _files(folder: Path, suffixes) -> list[Path]:
    if not folder.is_dir():
        raise InvalidInputError(f"{folder}: no such folder")
    return sorted(p for p in folder.rglob("*") if p.suffix.lower() in suffixes and p.is_file())


def _run_build_prior(args) -> int:
    from shapemetric.face.prior import build_prior
    from shapemetric.face.pts import read_pts
    from shapemetric.progress import progress_bar

    out = _output(args.output, ".npz", "-o", [])
    landmark_sets, skipped = [], 0
    if args.landmarks:
        files = _files(Path(args.landmarks), (".pts",))
        if not files:
            raise InvalidInputError(f"{args.landmarks}: no .pts files found")
        landmark_sets = [read_pts(path) for path in files]
        for path, points in zip(files, landmark_sets, strict=True):
            if points.shape != (68, 2):
                raise InvalidInputError(f"{path}: {len(points)} points, a face prior needs 68")
        source = f"{len(files)} .pts files under {args.landmarks}"
    else:
        from shapemetric.face.image_io import read_image
        from shapemetric.face.landmarks import detect_faces

        files = _files(Path(args.images), READABLE_IMAGES)
        if not files:
            raise InvalidInputError(f"{args.images}: no images found")
        with progress_bar(len(files), "photos", not args.quiet) as bar:
            for path in files:
                faces = detect_faces(read_image(path).pixels)
                landmark_sets += [face.landmarks for face in faces]
                skipped += not faces
                bar.update(1)
        if not landmark_sets:
            raise InvalidInputError(f"{args.images}: no face found in {len(files)} images")
        source = (
            f"{len(landmark_sets)} faces detected in {len(files) - skipped} of {len(files)} "
            f"images under {args.images}"
        )
    prior = build_prior(landmark_sets, source=source)
    prior.save(out)
    if not args.quiet:
        print(
            f"{out}: {len(landmark_sets)} faces, {prior.components.shape[0]} components"
            + (f", {skipped} images without a face skipped" if skipped else ""),
            file=sys.stderr,
        )
    return 0


def _add_beautify(commands) -> None:
    p = commands.add_parser(
        "beautify",
        help="beautify every face in a photo, part by part (thesis ch. 5)",
        description="Detect faces, move each face's metric towards nearby face modes of the "
        "prior (multi-scale adaptive mean-shift), reshape its landmarks with the part weights "
        "and warp the photo (moving least squares). A folder in gives a folder out.",
    )
    p.add_argument("image", help="a photo, or a folder of photos")
    p.add_argument("-o", "--output", required=True, help="output photo (same format), or folder")
    p.add_argument("--prior", required=True, help="face prior from 'shapemetric face build-prior'")
    p.add_argument(
        "--weight",
        action="append",
        metavar="PART=VALUE",
        help="weight in [0, 1] of a part (default 1): jawline, right_brow, left_brow, "
        "nose_bridge, nostrils, right_eye, left_eye, outer_lip, inner_lip, or brows, eyes, "
        "nose, lips, all; repeat for several",
    )
    p.add_argument(
        "--from",
        dest="source",
        action="append",
        metavar="PHOTO",
        help="give the faces the shape of this photo's face instead (Fig. 5.7); repeat to give "
        "them the mean shape of several (Fig. 5.8)",
    )
    p.add_argument(
        "--kind",
        choices=("rigid", "similarity"),
        default="rigid",
        help="moving-least-squares warp: rigid (default, as the thesis) or similarity",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object to stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_run_beautify)


def _beautify_one(path: Path, target: Path, prior, weights, source_landmarks, kind) -> dict:
    from shapemetric.face.image_io import read_image, write_image
    from shapemetric.face.session import FaceSession

    photo = read_image(path)
    wanted = WRITABLE_IMAGES[target.suffix.lower()]
    if photo.format != wanted:
        raise InvalidInputError(f"{path} is {photo.format}: give -o a matching suffix")
    session = FaceSession(photo, prior, source_landmarks=source_landmarks)
    pixels = session.render(weights, kind=kind)
    write_image(target, pixels, photo.format, like=photo)
    return {
        "input": str(path),
        "output": str(target),
        "faces": [
            {
                "box": [float(v) for v in face.box],
                "before": np.asarray(face.landmarks).tolist(),
                "after": np.asarray(face.landmarks_after).tolist(),
                "converged": bool(face.beautified.converged),
            }
            for face in session.faces
        ],
        "timings": dict(session.timings),
    }


def _run_beautify(args) -> int:
    from shapemetric.face.image_io import read_image
    from shapemetric.face.prior import FacePrior
    from shapemetric.progress import progress_bar

    weights = _parse_weights(args.weight)
    source = Path(args.image)
    if source.is_dir():
        inputs = _files(source, tuple(WRITABLE_IMAGES))
        if not inputs:
            raise InvalidInputError(f"{source}: no photos found (.jpg, .png, .webp)")
        out_folder = Path(args.output).resolve()
        if out_folder == source.resolve() or source.resolve() in out_folder.parents:
            raise InvalidInputError("-o: the output folder may not be inside the input folder")
        if out_folder.exists() and not out_folder.is_dir():
            raise InvalidInputError(f"-o {args.output}: exists and is not a folder")
        targets = [Path(args.output) / path.relative_to(source) for path in inputs]
    elif not source.exists():
        raise InvalidInputError(f"{source}: no such file")
    else:
        inputs = [source]
        suffix = Path(args.output).suffix.lower()
        if suffix not in WRITABLE_IMAGES:
            raise InvalidInputError(f"-o {args.output}: use a .jpg, .png or .webp name")
        targets = [_output(args.output, suffix, "-o", [source])]
    prior = FacePrior.load(args.prior)
    source_landmarks = None
    if args.source:
        from shapemetric.face.landmarks import detect_faces

        shapes = []
        for other in args.source:
            faces = detect_faces(read_image(Path(other)).pixels)
            if not faces:
                raise InvalidInputError(f"--from {other}: no face found")
            shapes.append(faces[0].landmarks)  # the largest face
        source_landmarks = np.stack(shapes)
    report, failed = [], []
    with progress_bar(len(inputs), "photos", len(inputs) > 1 and not args.quiet) as bar:
        for path, target in zip(inputs, targets, strict=True):
            try:
                target.parent.mkdir(parents=True, exist_ok=True)
                report.append(
                    _beautify_one(path, target, prior, weights, source_landmarks, args.kind)
                )
            except InvalidInputError as exc:
                if len(inputs) == 1:
                    message = str(exc)
                    raise InvalidInputError(
                        message if str(path) in message else f"{path}: {message}"
                    ) from None
                failed.append(f"{path.relative_to(source)} ({exc})")
            bar.update(1)
    if args.json:
        print(json.dumps(report[0] if len(inputs) == 1 else {"photos": report, "failed": failed}))
    elif not args.quiet:
        total = sum(r["timings"].get("total", 0.0) for r in report)
        faces = sum(len(r["faces"]) for r in report)
        print(f"{len(report)} photo(s), {faces} face(s), {total:.2f} s", file=sys.stderr)
    if failed:
        raise InvalidInputError(
            f"{len(failed)} of {len(inputs)} photos not beautified: " + "; ".join(failed)
        )
    return 0


def _add_serve(commands) -> None:
    p = commands.add_parser("serve", help="the face beautification app in the browser")
    p.add_argument("--prior", required=True, help="face prior (.npz)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.set_defaults(run=_run_serve)


def _run_serve(args) -> int:
    from shapemetric.face.prior import FacePrior
    from shapemetric.web.app import serve

    serve(FacePrior.load(args.prior), host=args.host, port=args.port)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from shapemetric import __version__

    parser = _Parser(prog="shapemetric", description="Metric representations for shape analysis.")
    parser.add_argument("--version", action="version", version=f"shapemetric {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_saliency(commands)
    _add_features(commands)
    _add_evaluate(commands)
    _add_face(commands)
    _add_beautify(commands)
    _add_serve(commands)
    from shapemetric.cli_human import add_human

    add_human(commands, _Parser)
    from shapemetric.cli_learn import add_learn

    add_learn(commands, _Parser)
    from shapemetric.cli_matching import add_match

    add_match(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (InvalidInputError, ImportError) as exc:
        print(f"shapemetric: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # unwritable output, full disk, permission denied
        print(f"shapemetric: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("shapemetric: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into `head`
        sys.stderr.close()
        return 0
