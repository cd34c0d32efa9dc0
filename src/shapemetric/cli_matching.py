"""``shapemetric match``: a dense correspondence between two shapes (thesis ch. 4, §4.2.3).

Today the embeddings are the spectral baseline (theta = 0: Laplacian eigenvectors); the learned
metric of chapter 4 (``--model``) is not built yet.
"""

from __future__ import annotations

from pathlib import Path


def add_match(commands) -> None:
    p = commands.add_parser(
        "match", help="vertex correspondence between two shapes (spectral embeddings)",
        description="For each TARGET vertex, the SOURCE vertex it corresponds to: spectral "
        "embeddings (m Laplacian eigenvectors), sign-searched and refined by ZoomOut.",
    )
    p.add_argument("source", help="source mesh")
    p.add_argument("target", help="target mesh")
    p.add_argument("-o", "--output", required=True,
                   help="text file: one 0-based source vertex id per target vertex, in order")
    p.add_argument("--m", type=int, default=30, help="embedding size (30, as §4.4.5)")
    p.set_defaults(run=_run_match)


def _run_match(args) -> int:
    import numpy as np

    from shapemetric.cli import _output
    from shapemetric.errors import InvalidInputError
    from shapemetric.files import atomic_path
    from shapemetric.matching.correspond import match
    from shapemetric.matching.embedding import mesh_embedding
    from shapemetric.mesh import load_shape

    inputs = [Path(args.source), Path(args.target)]
    out = _output(args.output, ".txt", "-o", inputs)
    shapes = [load_shape(path) for path in inputs]
    for path, shape in zip(inputs, shapes, strict=True):
        if shape.faces is None:
            raise InvalidInputError(f"{path}: matching needs a triangle mesh, not a point cloud")
    source, target = (mesh_embedding(s.vertices, s.faces, m=args.m) for s in shapes)
    correspondence = match(source, target)
    with atomic_path(out) as tmp:
        np.savetxt(tmp, correspondence, fmt="%d")
    print(f"wrote {len(correspondence)} correspondences to {out}")
    return 0


def add_evaluate_matching(tasks) -> None:
    e = tasks.add_parser(
        "matching", help="the Princeton protocol on FAUST (spectral baseline)",
        description="Match the pairs of a FAUST folder (BCICP layout) with the spectral "
        "embeddings and write the geodesic errors (Kim et al. 2011): JSON, markdown, curves.",
    )
    e.add_argument("--dataset", nargs=2, metavar=("NAME", "DIR"), required=True,
                   help="faust and the folder holding vtx_5k/")
    e.add_argument("--pairs", help="pairs file, 'source target' a line (default: "
                   "DIR/test_pairs.txt)")
    e.add_argument("--every", type=int, default=1, help="take every N-th pair (default 1)")
    e.add_argument("--limit", type=int, help="at most N pairs")
    e.add_argument("--m", type=int, default=30, help="embedding size (30)")
    e.add_argument("--out", required=True, help="folder for matching.json, .md and .png")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(run=_run_evaluate_matching)


def _run_evaluate_matching(args) -> int:
    from shapemetric.cli import _out_folder
    from shapemetric.errors import InvalidInputError
    from shapemetric.evaluate.matching import (
        evaluate_faust,
        write_curve_plot,
        write_json,
        write_markdown,
    )
    from shapemetric.evaluate.readers.faust import read_pairs

    name, directory = args.dataset
    if name != "faust":
        raise InvalidInputError(f"--dataset {name}: unknown; the matching data set is faust")
    if args.every < 1 or (args.limit is not None and args.limit < 1):
        raise InvalidInputError("--every and --limit must be positive")
    out = _out_folder(args.out)
    pairs = read_pairs(args.pairs or directory)[:: args.every][: args.limit]
    results = evaluate_faust(directory, pairs, m=args.m, progress=not args.quiet)
    out.mkdir(exist_ok=True)
    label = f"spectral, m = {args.m}"
    write_json(results, out / "matching.json")
    write_markdown({label: results["summary"]}, out / "matching.md",
                   title=f"FAUST, {len(pairs)} pairs")
    summary = results["summary"]
    curves = {label: summary}
    mirror = ""
    if summary.get("symmetric"):
        curves[f"{label}, symmetric"] = summary["symmetric"]
        mirror = f" (mirror allowed {summary['symmetric']['mean_error']:.4f})"
    write_curve_plot(curves, out / "matching.png")
    print(f"{len(pairs)} pairs: mean geodesic error {summary['mean_error']:.4f}{mirror}; "
          f"results in {out}")
    return 0
