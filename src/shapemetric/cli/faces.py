"""``shapemetric face ...`` and ``shapemetric beautify``: landmarks, face priors and
beautification of photos (thesis ch. 5)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from shapemetric.cli import _batch as many
from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts

#: photos build-prior and beautify read, and beautify writes (shapemetric.face.image_io.SUFFIXES)
READABLE_IMAGES = (".jpg", ".jpeg", ".png", ".webp", ".gif", ".bmp", ".tif", ".tiff")
#: inputs beautify takes for videos by their name alone, besides the suffixes it writes
#: (shapemetric.face.video.VIDEO_SUFFIXES); otherwise the output's suffix decides
OTHER_VIDEO_INPUTS = (".mpg", ".mpeg", ".ts", ".m2ts", ".mts", ".flv", ".wmv", ".3gp", ".ogv")


def configure(verb: str, p) -> None:
    if verb == "beautify":
        _configure_beautify(p)
        return
    tasks = p.add_subparsers(dest="task", required=True, parser_class=common.Parser)
    lm = tasks.add_parser(
        "landmarks",
        help="the 68 iBUG landmarks of every face in a photo",
        description="Detect faces (dlib HOG) and their 68 landmarks, in pixels, 0-based. "
        "Prints a table of the faces, or JSON with --json; --render draws them on the photo.",
    )
    lm.add_argument("image", help="a photo (JPEG, PNG, WEBP, ...)")
    lm.add_argument("--render", help="PNG copy of the photo with each face's box and 68 points")
    opts.add_json(lm)
    opts.add_quiet(lm)
    lm.set_defaults(run=run_landmarks)

    bp = tasks.add_parser(
        "build-prior",
        help="build a face prior (PCA of face metrics) from landmarks or photos",
        description="PCA (95 % of the variance) of the projection metrics of a face "
        "collection, with the adaptive mean-shift bandwidths; written as .npz (an existing "
        "file is overwritten).",
    )
    source = bp.add_mutually_exclusive_group(required=True)
    source.add_argument("--landmarks", help="folder of iBUG .pts files, searched recursively")
    source.add_argument("--images", help="folder of photos; landmarks are detected")
    bp.add_argument("-o", "--output", required=True, help="prior file (.npz)")
    opts.add_json(bp)
    opts.add_quiet(bp)
    bp.set_defaults(run=run_build_prior)


def _configure_beautify(p) -> None:
    p.description = (
        "Detect faces, move each face's metric towards nearby face modes of the prior "
        "(multi-scale adaptive mean-shift), reshape its landmarks with the part weights and "
        "warp the photo (moving least squares). A folder in gives a folder out. A video "
        "(-o with a video suffix) is beautified frame by frame, its faces tracked and smoothed, "
        "its audio kept; an animated GIF to a .gif is beautified frame by frame too. "
        + common.OVERWRITE_RULE
    )
    p.add_argument(
        "image",
        help="a photo (JPEG, PNG, WebP, GIF, BMP, TIFF), a video (any FFmpeg reads), or a "
        "folder of photos",
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        help="output photo, its format from its suffix (.jpg, .png, .webp, .gif, .bmp, .tif); "
        "output video (.mp4, .m4v, .mov, .mkv, .webm, .avi); or for a folder of photos an "
        "output folder (new or empty unless --force)",
    )
    p.add_argument(
        "--prior",
        help="face prior from 'shapemetric face build-prior'; the bundled face-prior-300w "
        "(research use only) when not given",
    )
    p.add_argument(
        "--weight",
        action="append",
        metavar="PART=VALUE",
        help="weight in [0, 1] of a part (each part's is 1 unless given): jawline, right_brow, "
        "left_brow, nose_bridge, nostrils, right_eye, left_eye, outer_lip, inner_lip, or brows, "
        "eyes, nose, lips, all; repeat for several",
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
        help="moving-least-squares warp: rigid (as the thesis) or similarity",
    )
    many.add_batch_options(p, force=False)
    p.add_argument(
        "--force",
        action="store_true",
        help="for a folder of photos: write into the output folder even when it is not empty "
        "and no earlier run made it, and redo the photos done before (files are always "
        "overwritten)",
    )
    opts.add_json(p)
    opts.add_quiet(p)
    p.set_defaults(run=run_beautify)


def _parse_weights(items: list[str] | None) -> dict[str, float]:
    from shapemetric.errors import InvalidInputError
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
    try:
        part_weights(weights)  # validates names and ranges
    except ValueError as exc:
        raise InvalidInputError(f"--weight: {exc}") from None
    return weights


def _files(folder: Path, suffixes, option: str) -> list[Path]:
    from shapemetric.errors import InvalidInputError

    if not folder.is_dir():
        raise InvalidInputError(f"{option} {folder}: no such folder")
    return sorted(p for p in folder.rglob("*") if p.suffix.lower() in suffixes and p.is_file())


def run_landmarks(args) -> int:
    from shapemetric.face.image_io import read_image
    from shapemetric.face.landmarks import detect_faces

    picture = common.output(args.render, ".png", "--render", [Path(args.image)])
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
    if picture is not None:
        from shapemetric.viz.faces import draw_landmarks

        draw_landmarks(picture, photo.pixels, [(f.box, f.landmarks) for f in faces])
    if args.json:
        common.emit(json.dumps(document))
    elif not args.quiet:
        common.emit(_landmark_table(document))
    return 0


def _landmark_table(document: dict) -> str:
    """A readable table of the faces: box, size and where the eyes, nose tip and mouth are."""
    import numpy as np

    lines = [
        f"{document['input']}: {document['width']} x {document['height']} px, "
        f"{len(document['faces'])} face(s)"
    ]
    if document["faces"]:
        lines.append(
            f"{'face':>4}  {'box (left, top, right, bottom)':<30}  {'width':>6}  "
            f"{'right eye':>12}  {'left eye':>12}  {'nose tip':>12}  {'mouth':>12}"
        )
    for k, face in enumerate(document["faces"], start=1):
        points = np.asarray(face["landmarks"])
        left, top, right, bottom = face["box"]
        spots = [points[36:42].mean(0), points[42:48].mean(0), points[30], points[48:60].mean(0)]
        box = f"{left:.0f}, {top:.0f}, {right:.0f}, {bottom:.0f}"
        lines.append(
            f"{k:>4}  {box:<30}  {right - left:>6.0f}  "
            + "  ".join(f"{f'{x:.0f}, {y:.0f}':>12}" for x, y in spots)
        )
    return "\n".join(lines)


def run_build_prior(args) -> int:
    from shapemetric.datasets.pts import read_pts
    from shapemetric.errors import InvalidInputError
    from shapemetric.face.prior import build_prior
    from shapemetric.progress import progress_bar

    out = common.output(args.output, ".npz", "-o", [])
    landmark_sets, skipped = [], 0
    if args.landmarks:
        files = _files(Path(args.landmarks), (".pts",), "--landmarks")
        if not files:
            raise InvalidInputError(f"--landmarks {args.landmarks}: no .pts files found")
        landmark_sets = [read_pts(path) for path in files]
        for path, points in zip(files, landmark_sets, strict=True):
            if points.shape != (68, 2):
                raise InvalidInputError(f"{path}: {len(points)} points, a face prior needs 68")
        source = f"{len(files)} .pts files under {args.landmarks}"
    else:
        from shapemetric.face.image_io import read_image
        from shapemetric.face.landmarks import detect_faces

        files = _files(Path(args.images), READABLE_IMAGES, "--images")
        if not files:
            raise InvalidInputError(f"--images {args.images}: no images found")
        with progress_bar(len(files), "photos", common.progress(args), unit="photo") as bar:
            for path in files:
                faces = detect_faces(read_image(path).pixels)
                landmark_sets += [face.landmarks for face in faces]
                skipped += not faces
                bar.update(1)
        if not landmark_sets:
            raise InvalidInputError(f"--images {args.images}: no face found in {len(files)} images")
        source = (
            f"{len(landmark_sets)} faces detected in {len(files) - skipped} of {len(files)} images"
        )
    prior = build_prior(landmark_sets, source=source)
    prior.save(out)
    if args.json:
        common.emit(
            json.dumps(
                {
                    "output": str(out),
                    "faces": len(landmark_sets),
                    "components": int(prior.components.shape[0]),
                    "skipped_images": skipped,
                }
            )
        )
    common.note(
        args,
        f"{out}: {len(landmark_sets)} faces, {prior.components.shape[0]} components"
        + (f", {skipped} images without a face skipped" if skipped else ""),
    )
    return 0


def _beautify_one(path: Path, target: Path, prior, weights, source_landmarks, kind) -> dict:
    """One photo (or an animated GIF to a .gif) to the format of ``target``'s suffix."""
    import numpy as np

    from shapemetric.face.image_io import ANIMATED_FORMATS, SUFFIXES, read_image, write_image
    from shapemetric.face.session import FaceSession

    photo = read_image(path)
    fmt = SUFFIXES[target.suffix.lower()]
    if photo.frames > 1 and photo.format in ANIMATED_FORMATS and fmt in ANIMATED_FORMATS:
        return _beautify_animation(path, target, prior, weights, source_landmarks, kind)
    session = FaceSession(photo, prior, source_landmarks=source_landmarks)
    pixels = session.render(weights, kind=kind)
    write_image(target, pixels, fmt, like=photo)
    return {
        "input": str(path),
        "output": str(target),
        "faces": [
            {
                "box": [float(v) for v in face.box],
                "before": np.asarray(face.landmarks).tolist(),
                "after": np.asarray(face.landmarks_after).tolist(),
                "converged": bool(face.beautified.converged),
                "fraction": float(face.fraction),
            }
            for face in session.faces
        ],
        "timings": dict(session.timings),
    }


def _beautify_animation(path: Path, target: Path, prior, weights, source_landmarks, kind) -> dict:
    """Every frame of an animated GIF, tracked as a video's; an animated GIF out."""
    import time

    from shapemetric.errors import InvalidInputError
    from shapemetric.face.image_io import read_animation, write_animation
    from shapemetric.face.video import beautify_animation

    start = time.perf_counter()
    animation = read_animation(path)
    result, counts = beautify_animation(
        animation, prior, weights, kind=kind, source_landmarks=source_landmarks
    )
    if not counts["faces"]:
        raise InvalidInputError(f"{path}: no face found in {counts['frames']} frames")
    write_animation(target, result)
    return {
        "input": str(path),
        "output": str(target),
        "frames": counts["frames"],
        "frames_with_faces": counts["with_faces"],
        "frames_without_faces": counts["without_faces"],
        "frames_not_reshaped": counts["not_reshaped"],
        "faces_tracked": counts["faces"],
        "timings": {"total": time.perf_counter() - start},
    }


def _beautify_video(args, source: Path, target: Path, prior, weights, source_landmarks) -> int:
    from shapemetric.face.video import beautify_video

    report = beautify_video(
        source,
        target,
        prior,
        weights,
        kind=args.kind,
        source_landmarks=source_landmarks,
        progress=common.progress(args),
    )
    if args.json:
        common.emit(json.dumps(report.to_dict()))
    common.note(
        args,
        f"{target}: {report.frames} frames ({report.frames_with_faces} with a face beautified, "
        f"{report.frames_without_faces} without a face), {report.faces_tracked} face(s) tracked, "
        f"{report.timings['total']:.1f} s ({report.to_dict()['frames_per_second']:.1f} frames/s)",
    )
    return 0


def _source_landmarks(sources):
    """The largest face of each --from photo, stacked (k, 68, 2); None without --from."""
    import numpy as np

    from shapemetric.errors import InvalidInputError
    from shapemetric.face.image_io import read_image
    from shapemetric.face.landmarks import detect_faces

    if not sources:
        return None
    shapes = []
    for other in sources:
        faces = detect_faces(read_image(Path(other)).pixels)
        if not faces:
            raise InvalidInputError(f"--from {other}: no face found")
        shapes.append(faces[0].landmarks)  # the largest face
    return np.stack(shapes)


def _beautify_folder(args, source: Path, weights) -> int:
    """A folder of photos into a folder, through the batch machinery (resume, isolation,
    results.csv, --workers, --scheduler)."""
    from shapemetric.batch import Task
    from shapemetric.batch.execute import default_workers
    from shapemetric.batch.run import run_batch
    from shapemetric.errors import InvalidInputError

    inputs = _files(source, READABLE_IMAGES, "beautify")
    if not inputs:
        raise InvalidInputError(f"{source}: no photos found ({_suffixes(READABLE_IMAGES)})")
    out = Path(args.output)
    if out.resolve() == source.resolve() or source.resolve() in out.resolve().parents:
        raise InvalidInputError("-o: the output folder may not be inside the input folder")
    many.batch_out_folder(args.output, args.force)
    prior = common.resolve_model(args.prior, "face", "--prior")
    _prior(args.prior)  # a wrong prior fails now, before any photo
    landmarks = _source_landmarks(args.source)
    settings = {
        "prior": str(prior.resolve()),
        "weights": weights,
        "kind": args.kind,
        "source_landmarks": None if landmarks is None else landmarks.tolist(),
    }
    tasks = [
        Task(
            path.relative_to(source).as_posix(),
            (str(path),),
            {"photo": str(out / path.relative_to(source))},
            settings,
        )
        for path in inputs
    ]
    report = run_batch(
        tasks,
        beautify_job,
        out,
        workers=args.workers or (1 if len(inputs) == 1 else min(default_workers(), len(inputs))),
        scheduler=args.scheduler,
        send_bytes=args.send_bytes,
        force=args.force,
        progress=common.progress(args),
        unit="photo",
    )
    done = [r for r in report.rows if r["status"] != "failed"]
    failed = [f"{r['input']} ({r['error']})" for r in report.failed]
    if args.json:
        photos = [r["fields"].get("_report", {}) for r in done]
        summary = {"photos": photos, "failed": failed, "results": str(report.results)}
        common.emit(json.dumps(summary))
    elif not args.quiet:
        total = sum(float(r.get("seconds") or 0.0) for r in done)
        faces = sum(int(r["fields"].get("faces") or 0) for r in done)
        skipped = report.counts["skipped"]
        print(
            f"{len(done)} photo(s) ({skipped} skipped, done before), {faces} face(s), "
            f"{total:.2f} s; {report.results}",
            file=sys.stderr,
        )
    if report.interrupted:
        print("shapemetric: interrupted; finished work kept (rerun to resume)", file=sys.stderr)
        return common.EXIT_INTERRUPTED
    if failed:
        raise InvalidInputError(
            f"{len(failed)} of {len(inputs)} photos not beautified: " + "; ".join(failed)
        )
    return 0


def _prior(given: str | None):
    """The face prior of --prior (a file or model folder), or the bundled one; read once a
    process."""
    from shapemetric.face.prior import load_prior

    return load_prior(common.resolve_model(given, "face", "--prior"))


def beautify_job(inputs, outputs, settings) -> dict:
    """One photo of a folder: the beautified photo; its summary back (the full report, kept
    for --json, under ``_report``)."""
    import numpy as np

    landmarks = settings["source_landmarks"]
    report = _beautify_one(
        inputs[0],
        outputs["photo"],
        _prior(settings["prior"]),
        settings["weights"],
        None if landmarks is None else np.asarray(landmarks),
        settings["kind"],
    )
    faces = report.get("faces", ())
    return {
        "faces": len(faces) + report.get("faces_tracked", 0),
        "fractions": [round(face["fraction"], 4) for face in faces],
        "timings": report.get("timings", {}),
        "_report": report,
    }


def _suffixes(names) -> str:
    return ", ".join(names)


def run_beautify(args) -> int:
    from shapemetric.errors import InvalidInputError
    from shapemetric.face.video import VIDEO_SUFFIXES
    from shapemetric.progress import progress_bar

    weights = _parse_weights(args.weight)
    videos = tuple(VIDEO_SUFFIXES)
    source = Path(args.image)
    suffix = Path(args.output).suffix.lower()
    if source.is_dir():
        return _beautify_folder(args, source, weights)
    if not source.exists():
        raise InvalidInputError(f"{source}: no such file")
    elif suffix in videos:
        target = common.output(args.output, suffix, "-o", [source])
        prior = _prior(args.prior)
        return _beautify_video(args, source, target, prior, weights, _source_landmarks(args.source))
    elif source.suffix.lower() in (*videos, *OTHER_VIDEO_INPUTS):
        raise InvalidInputError(
            f"-o {args.output}: {source} is a video; give -o a video name ({_suffixes(videos)})"
        )
    else:
        inputs = [source]
        if suffix not in READABLE_IMAGES:
            raise InvalidInputError(
                f"-o {args.output}: use a photo name ({_suffixes(READABLE_IMAGES)}) or a video "
                f"name ({_suffixes(videos)})"
            )
        targets = [common.output(args.output, suffix, "-o", [source])]
    prior = _prior(args.prior)
    source_landmarks = _source_landmarks(args.source)
    report, failed = [], []
    show = len(inputs) > 1 and common.progress(args)
    with progress_bar(len(inputs), "photos", show, unit="photo") as bar:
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
        common.emit(
            json.dumps(report[0] if len(inputs) == 1 else {"photos": report, "failed": failed})
        )
    elif not args.quiet:
        total = sum(r["timings"].get("total", 0.0) for r in report)
        faces = sum(len(r.get("faces", ())) + r.get("faces_tracked", 0) for r in report)
        print(f"{len(report)} photo(s), {faces} face(s), {total:.2f} s", file=sys.stderr)
    if failed:
        raise InvalidInputError(
            f"{len(failed)} of {len(inputs)} photos not beautified: " + "; ".join(failed)
        )
    return 0
