"""``shapemetric match`` and ``evaluate matching``: dense correspondences (thesis ch. 4).

Embeddings are the spectral baseline (theta = 0: Laplacian eigenvectors) and, with
``--model``, the saliency-induced embeddings of a learned metric (eq. 4.2). As in the thesis'
§4.4.5 the learned embeddings are used beside the spectral ones: the spectral map (sign
search, WKS hypothesis, orientation test against mirror images, ZoomOut) is refined in both
(``matching.joint``); ``--learned-only`` puts the learned embeddings alone through the matcher.
"""

from __future__ import annotations

from pathlib import Path

from shapemetric.learned.embedding import ALONE_THETA, LEARNED_THETA
from shapemetric.matching.joint import DEFAULT_WEIGHT


def add_match(commands) -> None:
    p = commands.add_parser(
        "match",
        help="vertex correspondence between two shapes (spectral or learned)",
        description="For each TARGET vertex, the SOURCE vertex it corresponds to: spectral "
        "embeddings (m Laplacian eigenvectors), sign-searched, told from mirror images by the "
        "surfaces' orientation and refined by ZoomOut; with --model, then refined in the "
        "spectral and the learned metric's saliency-induced embeddings together.",
    )
    p.add_argument("source", help="source mesh")
    p.add_argument("target", help="target mesh")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        help="text file: one 0-based source vertex id per target vertex, in order",
    )
    p.add_argument("--m", type=int, default=30, help="embedding size (30, as §4.4.5)")
    _add_model_options(p)
    p.add_argument("--render", help="PNG: the map as colour transfer, source beside target")
    p.set_defaults(run=_run_match)


def _add_model_options(p) -> None:
    p.add_argument("--model", help="learned-metric model folder (shapemetric learn train)")
    p.add_argument(
        "--theta",
        type=float,
        default=None,
        help="weight of the learned affinity in A = (1-theta) C + theta S (default "
        f"{LEARNED_THETA:g} beside the spectral embeddings, {ALONE_THETA:g} alone: each the "
        "best on FAUST training people; the thesis uses 0.1)",
    )
    p.add_argument(
        "--weight",
        type=float,
        default=DEFAULT_WEIGHT,
        help="weight of the learned embeddings beside the spectral ones (default "
        f"{DEFAULT_WEIGHT:g}, chosen on FAUST training people)",
    )
    p.add_argument(
        "--learned-only",
        action="store_true",
        help="match with the learned embeddings alone, without the spectral ones "
        "(evaluate matching: no spectral + learned row)",
    )
    p.add_argument(
        "--intrinsic",
        action="store_true",
        help="ignore the surfaces' orientation: a bilaterally symmetric shape may "
        "then be matched to its mirror image",
    )


def _spectral(args):
    from shapemetric.matching.embedding import mesh_embedding

    return lambda shape: mesh_embedding(shape.vertices, shape.faces, m=args.m)


def _learned(args):
    """(shape, alone) -> the learned metric's Embedding at --theta or, by default, the theta
    for embeddings used alone or beside the spectral ones (computed once per shape and
    theta), after checking the options; None without --model."""
    from shapemetric.errors import InvalidInputError

    if args.theta is not None and not 0.0 <= args.theta <= 1.0:
        raise InvalidInputError(f"--theta should lie in [0, 1], is {args.theta}")
    if not 0.0 <= args.weight < float("inf"):
        raise InvalidInputError(f"--weight should be a number >= 0, is {args.weight}")
    if args.model is None:
        if args.learned_only:
            raise InvalidInputError("--learned-only needs --model")
        return None
    from shapemetric.cli import _learned_model
    from shapemetric.learned.embedding import learned_embedding

    model = _learned_model("learned", args.model)
    computed = {}

    def embed(shape, alone: bool):
        theta = _theta(args, alone)
        key = (shape.vertices.tobytes(), shape.faces.tobytes(), theta)
        if key not in computed:
            computed[key] = learned_embedding(shape, model, theta=theta, m=args.m)
        return computed[key]

    return embed


def _theta(args, alone: bool) -> float:
    if args.theta is not None:
        return args.theta
    return ALONE_THETA if alone else LEARNED_THETA


def _run_match(args) -> int:
    import numpy as np

    from shapemetric.cli import _output
    from shapemetric.errors import InvalidInputError
    from shapemetric.files import atomic_path
    from shapemetric.matching.correspond import match
    from shapemetric.mesh import load_shape

    inputs = [Path(args.source), Path(args.target)]
    out = _output(args.output, ".txt", "-o", inputs)
    picture = _output(args.render, ".png", "--render", inputs)
    if picture is not None:
        from shapemetric.cli import _check_renderer

        _check_renderer(picture)
    learned = _learned(args)
    shapes = [load_shape(path) for path in inputs]
    for path, shape in zip(inputs, shapes, strict=True):
        if shape.faces is None:
            raise InvalidInputError(f"{path}: matching needs a triangle mesh, not a point cloud")
    if args.learned_only:
        source, target = (learned(s, alone=True) for s in shapes)
    else:
        source, target = (_spectral(args)(s) for s in shapes)
    options = {}
    if learned is not None and not args.learned_only:
        options.update(
            source_extra=learned(shapes[0], alone=False),
            target_extra=learned(shapes[1], alone=False),
            extra_weight=args.weight,
        )
    if not args.intrinsic:
        from shapemetric.matching.orientation import surface

        for key, path, shape in zip(
            ("source_surface", "target_surface"), inputs, shapes, strict=True
        ):
            try:
                options[key] = surface(shape.vertices, shape.faces)
            except InvalidInputError as error:
                raise InvalidInputError(f"{path}: {error} (match with --intrinsic)") from None
    correspondence = match(source, target, **options)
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
    print(f"wrote {len(correspondence)} correspondences to {out}")
    return 0


def add_evaluate_matching(tasks) -> None:
    e = tasks.add_parser(
        "matching",
        help="the Princeton protocol on FAUST (spectral, and learned with --model)",
        description="Match the pairs of a FAUST folder (BCICP layout) with the spectral "
        "embeddings and, with --model, with the learned ones alone and beside the spectral "
        "ones; write the geodesic errors (Kim et al. 2011): JSON, markdown, curves.",
    )
    e.add_argument(
        "--dataset",
        nargs=2,
        metavar=("NAME", "DIR"),
        required=True,
        help="faust and the folder holding vtx_5k/",
    )
    e.add_argument(
        "--pairs", help="pairs file, 'source target' a line (default: DIR/test_pairs.txt)"
    )
    e.add_argument("--every", type=int, default=1, help="take every N-th pair (default 1)")
    e.add_argument("--limit", type=int, help="at most N pairs")
    e.add_argument("--m", type=int, default=30, help="embedding size (30)")
    _add_model_options(e)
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
    learned = _learned(args)
    # label: (embedding, second embedding refined beside it)
    runs = {f"spectral, m = {args.m}": (None, None)}
    if learned is not None:
        runs[f"learned alone, theta = {_theta(args, True):g}"] = (
            lambda shape: learned(shape, alone=True),
            None,
        )
        if not args.learned_only:
            label = f"spectral + learned, theta = {_theta(args, False):g}, weight = {args.weight:g}"
            runs[label] = (None, lambda shape: learned(shape, alone=False))
    results = {}
    for label, (embed, extra) in runs.items():
        results[label] = evaluate_faust(
            directory,
            pairs,
            m=args.m,
            progress=not args.quiet,
            embed=embed,
            orientation=not args.intrinsic,
            extra=extra,
            extra_weight=args.weight,
        )
    out.mkdir(exist_ok=True)
    write_json({"methods": results}, out / "matching.json")
    summaries = {label: r["summary"] for label, r in results.items()}
    write_markdown(summaries, out / "matching.md", title=f"FAUST, {len(pairs)} pairs")
    curves = {}
    for label, summary in summaries.items():
        curves[label] = summary
        if summary.get("symmetric"):
            curves[f"{label}, symmetric"] = summary["symmetric"]
    write_curve_plot(curves, out / "matching.png")
    for label, summary in summaries.items():
        mirror = ""
        if summary.get("symmetric"):
            mirror = f" (mirror allowed {summary['symmetric']['mean_error']:.4f})"
        print(
            f"{label}: {len(pairs)} pairs, mean geodesic error {summary['mean_error']:.4f}{mirror}"
        )
    print(f"results in {out}")
    return 0
