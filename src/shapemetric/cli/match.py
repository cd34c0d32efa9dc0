"""``shapemetric match``: dense correspondence between two meshes (thesis ch. 4).

Embeddings are the spectral baseline (Laplacian eigenvectors) and, with ``--model``, the
saliency-induced embeddings of a learned metric (eq. 4.2), used beside the spectral ones as in
the thesis' §4.4.5 (``--learned-only``: alone).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from shapemetric.cli import _common as common


def configure(verb: str, p) -> None:
    p.description = (
        "For each TARGET vertex, the SOURCE vertex it corresponds to: spectral embeddings (m "
        "Laplacian eigenvectors), sign-searched, told from mirror images by the surfaces' "
        "orientation and refined by ZoomOut; with --model, then refined in the spectral and the "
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
    common.add_matching_options(p)
    p.add_argument("--render", help="PNG: the map as colour transfer, source beside target")
    common.add_batch_options(p)
    common.add_json(p)
    common.add_quiet(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from shapemetric.errors import InvalidInputError

    if args.pairs is not None:
        return run_pairs(args)
    if args.source is None or args.target is None:
        raise InvalidInputError("give SOURCE and TARGET, or --pairs PAIRS.txt")
    return run_one(args)


#: the options of a pair that travel to the workers
_SETTINGS = ("m", "model", "theta", "weight", "learned_only", "intrinsic", "up", "memory_limit")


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
    common.learned_embedder(args)  # checks the learned options now, before any work
    pairs = _read_pairs(Path(args.pairs))
    out = common.batch_out_folder(args.output, args.force)
    files = [f.resolve() for pair in pairs for f in pair]
    if any(out.resolve() in f.parents for f in files):
        raise InvalidInputError(f"-o {out}: holds an input; choose another folder")
    root = Path(os.path.commonpath([str(f.parent) for f in files]))
    settings = {name: getattr(args, name) for name in _SETTINGS}
    if settings["model"] is not None:
        settings["model"] = str(common.model_folder(args.model, "learned", "--model").resolve())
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
    return common.run_many(args, tasks, match_job, "pair")


def match_job(inputs, outputs, settings) -> dict:
    """One pair of a batch: the map file; the summary back."""
    import argparse

    import numpy as np

    from shapemetric.files import atomic_path

    options = argparse.Namespace(**settings)
    learned = common.learned_embedder(options)
    shapes, correspondence, _ = _correspond(options, inputs, learned)
    with atomic_path(outputs["map"]) as tmp:
        np.savetxt(tmp, correspondence, fmt="%d")
    return {
        "n_source_vertices": len(shapes[0].vertices),
        "n_target_vertices": len(shapes[1].vertices),
        "embedding": "learned" if options.learned_only else "spectral",
        "learned_beside": learned is not None and not options.learned_only,
        "m": options.m,
    }


def _reduced_learned(shapes) -> tuple[str, ...]:
    """A note for each shape whose learned metric is built on a reduced basis."""
    from shapemetric.learned.embedding import MAX_VERTICES
    from shapemetric.matching.embedding import REDUCED_SAMPLES

    return tuple(
        f"{name}: {len(shape.vertices):,} vertices; the learned metric was built on "
        f"{REDUCED_SAMPLES:,} of them and blended to the others"
        for name, shape in zip(("source", "target"), shapes, strict=True)
        if len(shape.vertices) > MAX_VERTICES
    )


def _correspond(args, inputs, learned):
    """The shapes of two files, the map between them, and how it was found (a
    ``matching.meshes.MeshMatch``: orientation verdict, timings, notes)."""
    from shapemetric.errors import InvalidInputError
    from shapemetric.mesh import load_shape

    shapes = [load_shape(path) for path in inputs]
    for path, shape in zip(inputs, shapes, strict=True):
        if shape.faces is None:
            raise InvalidInputError(f"{path}: matching needs a triangle mesh, not a point cloud")
        common.check_dimension(args.m, path, len(shape.vertices))
    if not args.learned_only:
        from shapemetric.matching.embedding import DEFAULT_DIMENSION, ZOOMOUT_DIMENSION
        from shapemetric.matching.meshes import match_meshes

        second = None
        if learned is not None:  # beside the spectral embeddings, on the pieces matched
            from shapemetric.mesh.validate import validate_shape

            def second(vertices, faces):
                return learned(validate_shape(vertices, faces), alone=False)

        found = match_meshes(
            shapes[0].vertices,
            shapes[0].faces,
            shapes[1].vertices,
            shapes[1].faces,
            m=ZOOMOUT_DIMENSION if args.m == DEFAULT_DIMENSION else args.m,  # --m as given
            oriented=not args.intrinsic,
            progress=common.progress(args),
            second=second,
            second_weight=args.weight,
        )
        if learned is None:
            return shapes, found.map, found
        notes = found.notes + _reduced_learned(shapes)
        return shapes, found.map, dataclasses.replace(found, notes=notes, reduced=bool(notes))
    import time

    from shapemetric.matching.correspond import match_details
    from shapemetric.matching.meshes import MeshMatch
    from shapemetric.progress import progress_bar

    started = time.perf_counter()
    # the learned metric's embeddings are the long part (a minute for two 5k-vertex meshes)
    embedded = []
    with progress_bar(2, "learned embeddings", common.progress(args), "shape") as bar:
        for shape in shapes:
            embedded.append(learned(shape, alone=True))
            bar.update(1)
    options = {}
    source, target = embedded
    embedding_seconds = time.perf_counter() - started
    if not args.intrinsic:
        from shapemetric.matching.orientation import surface

        for key, path, shape in zip(
            ("source_surface", "target_surface"), inputs, shapes, strict=True
        ):
            try:
                options[key] = surface(shape.vertices, shape.faces)
            except InvalidInputError as error:
                raise InvalidInputError(f"{path}: {error} (match with --intrinsic)") from None
    found = match_details(source, target, **options)
    notes = _reduced_learned(shapes)
    seconds = {"embedding": embedding_seconds, **found.seconds}
    seconds["total"] = time.perf_counter() - started
    return (
        shapes,
        found.map,
        MeshMatch(
            found.map, found.orientation, found.agreement, args.m, bool(notes), notes, seconds
        ),
    )


def run_one(args) -> int:
    import time

    import numpy as np

    from shapemetric.files import atomic_path

    started = time.perf_counter()
    inputs = [Path(args.source), Path(args.target)]
    out = common.output(args.output, ".txt", "-o", inputs)
    picture = common.output(args.render, ".png", "--render", inputs)
    common.check_renderer(picture)
    learned = common.learned_embedder(args)
    shapes, correspondence, found = _correspond(args, inputs, learned)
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
            "learned_beside": learned is not None and not args.learned_only,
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
        )
        common.emit(json.dumps(summary))
    for line in found.notes:
        common.note(args, line)
    common.note(args, f"wrote {len(correspondence)} correspondences to {out} ({seconds:.1f} s)")
    return 0
