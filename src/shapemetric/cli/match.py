"""``shapemetric match``: dense correspondence between two meshes (thesis ch. 4).

Embeddings are the spectral baseline (Laplacian eigenvectors) and, with ``--model``, the
saliency-induced embeddings of a learned metric (eq. 4.2), used beside the spectral ones as in
the thesis' §4.4.5 (``--learned-only``: alone).
"""

from __future__ import annotations

import json
from pathlib import Path

from shapemetric.cli import _batch as many
from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts


def configure(verb: str, p) -> None:
    p.description = (
        "For each TARGET vertex, the SOURCE vertex it corresponds to: spectral embeddings (m "
        "Laplacian eigenvectors), sign-searched and fitted to point descriptors (the wave "
        "kernel signature beside the bundled descriptor network's), told from mirror images by "
        "the surfaces' orientation and refined by ZoomOut; with --model, then refined in the "
        "spectral and the "
        "learned metric's saliency-induced embeddings together. Existing output files are "
        "overwritten. With --pairs PAIRS.txt, every pair it lists is matched into -o OUT_DIR "
        "(OUT_DIR/<target's folder>/<source>--<target>.txt, OUT_DIR/results.csv with a row per "
        "pair; a rerun skips pairs done with the same content and settings)."
    )
    p.add_argument("source", nargs="?", help="source mesh")
    p.add_argument("target", nargs="?", help="target mesh")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        help="text file: one 0-based source vertex id per target vertex, in order; with "
        "--pairs, OUT_DIR",
    )
    p.add_argument(
        "--pairs",
        metavar="PAIRS.txt",
        help="text file of pairs to match, one 'SOURCE TARGET' a line (paths relative to the "
        "file's folder; # starts a comment)",
    )
    opts.add_matching_options(p)
    p.add_argument("--render", help="PNG: the map as colour transfer, source beside target")
    many.add_batch_options(p)
    opts.add_json(p)
    opts.add_quiet(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from shapemetric.errors import InvalidInputError

    if args.pairs is not None:
        return run_pairs(args)
    if args.source is None or args.target is None:
        raise InvalidInputError("give SOURCE and TARGET, or --pairs PAIRS.txt")
    return run_one(args)


def _read_pairs(path: Path) -> list[tuple[Path, Path]]:
    import shlex

    from shapemetric.errors import InvalidInputError

    if not path.is_file():
        raise InvalidInputError(f"--pairs {path}: no such file")
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as error:
        raise InvalidInputError(f"--pairs {path}: not a readable text file ({error})") from None
    pairs, missing = [], []
    for number, line in enumerate(lines, 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            names = shlex.split(line)
        except ValueError:
            names = []
        if len(names) != 2:
            raise InvalidInputError(f"--pairs {path}:{number}: expected 'SOURCE TARGET'")
        files = tuple(Path(n) if Path(n).is_absolute() else path.parent / n for n in names)
        missing += [str(f) for f in files if not f.is_file()]
        pairs.append(files)
    if missing:
        raise InvalidInputError(
            f"--pairs {path}: {len(missing)} listed file(s) not found: " + ", ".join(missing[:5])
        )
    if not pairs:
        raise InvalidInputError(f"--pairs {path}: no pairs listed")
    return pairs


def run_pairs(args) -> int:
    import os

    from shapemetric.batch import Task
    from shapemetric.errors import InvalidInputError

    if args.source is not None or args.render is not None:
        raise InvalidInputError("--pairs takes no SOURCE TARGET and no --render")
    settings = opts.match_settings(args)  # checks the options now, before any work
    pairs = _read_pairs(Path(args.pairs))
    out = many.batch_out_folder(args.output, args.force)
    files = [f.resolve() for pair in pairs for f in pair]
    if any(out.resolve() in f.parents for f in files):
        raise InvalidInputError(f"-o {out}: holds an input; choose another folder")
    root = Path(os.path.commonpath([str(f.parent) for f in files]))
    tasks = []
    for source, target in pairs:
        a, b = (Path(os.path.relpath(f.resolve(), root)) for f in (source, target))
        name = b.parent / f"{a.stem}--{b.stem}.txt"
        tasks.append(
            Task(
                f"{a.as_posix()} -> {b.as_posix()}",
                (str(source), str(target)),
                {"map": str(out / name)},
                settings,
            )
        )
    return many.run_many(args, tasks, match_job, "pair")


def match_job(inputs, outputs, settings) -> dict:
    """One pair of a batch: the map file; the summary back."""
    import numpy as np

    from shapemetric.files import atomic_path

    shapes, found = _match(inputs, settings)
    with atomic_path(outputs["map"]) as tmp:
        np.savetxt(tmp, found.map, fmt="%d")
    return {
        "n_source_vertices": len(shapes[0].vertices),
        "n_target_vertices": len(shapes[1].vertices),
        "embedding": "learned" if settings["learned_only"] else "spectral",
        "learned_beside": settings["model"] is not None and not settings["learned_only"],
        "m": settings["m"],
        **_trust(found),
    }


def _trust(found) -> dict:
    """The map's trust and its measures, for --json and the batch table."""
    parts = found.trust.to_json()
    parts.pop("orientation_agreement")  # reported as the matcher's own
    return parts


def _distrust(found) -> list[str]:
    """A warning when the map has probably failed (``matching.trust.WARN_BELOW``)."""
    from shapemetric.matching.trust import WARN_BELOW

    score = found.trust.score
    if score >= WARN_BELOW:
        return []
    return [
        f"this map is probably wrong (trust {score:.2f} < {WARN_BELOW}: its area distortion, "
        "commutativity or orientation is far from a good map's); check it before use"
    ]


def _match(inputs, settings: dict, progress: bool = False):
    """The shapes of two files and the ``matching.MeshMatch`` between them."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.matching import match_meshes
    from shapemetric.matching.embedding import DEFAULT_DIMENSION, ZOOMOUT_DIMENSION
    from shapemetric.mesh import load_shape

    shapes = [load_shape(path) for path in inputs]
    for path, shape in zip(inputs, shapes, strict=True):
        if shape.faces is None:
            raise InvalidInputError(f"{path}: matching needs a triangle mesh, not a point cloud")
        common.check_dimension(settings["m"], path, len(shape.vertices))
    learned = None
    if settings["model"] is not None:
        from shapemetric.learned import load_model

        learned = load_model(settings["model"], settings["up"])
    m = settings["m"]
    found = match_meshes(
        shapes[0].vertices,
        shapes[0].faces,
        shapes[1].vertices,
        shapes[1].faces,
        m=ZOOMOUT_DIMENSION if m == DEFAULT_DIMENSION else m,  # --m as given
        oriented=not settings["intrinsic"],
        progress=progress,
        learned=learned,
        learned_only=settings["learned_only"],
        learned_m=m,
        theta=settings["theta"],
        memory_limit=settings["memory_limit"],
        second_weight=settings["weight"],
        descriptors=settings.get("descriptors", "learned"),
    )
    return shapes, found


def run_one(args) -> int:
    import time

    import numpy as np

    from shapemetric.files import atomic_path

    started = time.perf_counter()
    inputs = [Path(args.source), Path(args.target)]
    out = common.output(args.output, ".txt", "-o", inputs)
    picture = common.output(args.render, ".png", "--render", inputs)
    common.check_renderer(picture)
    settings = opts.match_settings(args)
    shapes, found = _match(inputs, settings, common.progress(args))
    correspondence = found.map
    with atomic_path(out) as tmp:
        np.savetxt(tmp, correspondence, fmt="%d")
    if picture is not None:
        from shapemetric.viz.render import render_correspondence

        render_correspondence(
            picture,
            (shapes[0].vertices, shapes[0].faces),
            (shapes[1].vertices, shapes[1].faces),
            correspondence,
        )
    seconds = time.perf_counter() - started
    if args.json:
        summary = {
            "source": str(inputs[0]),
            "target": str(inputs[1]),
            "n_source_vertices": len(shapes[0].vertices),
            "n_target_vertices": len(shapes[1].vertices),
            "embedding": "learned" if args.learned_only else "spectral",
            "learned_beside": settings["model"] is not None and not args.learned_only,
            "m": args.m,
            "seconds": round(seconds, 3),
            "outputs": {k: str(v) for k, v in (("map", out), ("render", picture)) if v},
        }
        summary.update(
            m=found.m,
            orientation=found.orientation,
            orientation_agreement=found.agreement,
            reduced_basis=found.reduced,
            notes=list(found.notes),
            timings={k: round(v, 3) for k, v in found.seconds.items()},
            **_trust(found),
        )
        common.emit(json.dumps(summary))
    for line in found.notes:
        common.note(args, line)
    common.warn(args, _distrust(found))
    common.note(args, f"wrote {len(correspondence)} correspondences to {out} ({seconds:.1f} s)")
    return 0
