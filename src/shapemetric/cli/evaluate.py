"""``shapemetric evaluate``: saliency against human data, robustness under corruption, and
matching by the Princeton protocol."""

from __future__ import annotations

import sys
from pathlib import Path

from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts

#: the methods measured unless --methods says otherwise
METHODS = ("ours", "mc", "ms", "si")


def configure(verb: str, p) -> None:
    tasks = p.add_subparsers(dest="task", required=True, parser_class=common.Parser)

    s = tasks.add_parser(
        "saliency",
        help="AUC (over blur scales), LCC and NSS of methods on a saliency data set",
        description="Run each method on every shape of a data set and compare with the human "
        "data. Writes OUT/results.json, OUT/report.md and PNG plots. Each shape's scores are "
        "kept as they are made: a rerun into the same folder reuses those made from the same "
        "shape and settings (an interrupted run resumes), --force starts over. A shape that "
        "fails is listed and the others go on (exit status 2).",
    )
    opts.add_dataset(s, ("vr-gaze",))
    _add_methods(s)
    opts.add_out_folder(s, "folder for results.json, report.md and the plots")
    s.add_argument(
        "--limit", type=opts.positive, default=None, help="only the first N shapes (by name)"
    )
    s.add_argument("--seed", type=opts.non_negative, default=0, help="random seed of 'ours'")
    s.add_argument(
        "--model",
        help="model folder of method 'learned'; the bundled learned-metric when not given",
    )
    s.add_argument(
        "--samples",
        type=int,
        default=None,
        help="samples of 'ours' and points of each draw of 'learned' (default: each method's own)",
    )
    s.add_argument(
        "--split",
        choices=("all", "train", "validation"),
        default="all",
        help="for vr-gaze, only the learned metric's training or validation shapes",
    )
    opts.add_memory_limit(s, "method 'learned' on draws of --samples points")
    opts.add_force(s)
    opts.add_json(s)
    opts.add_quiet(s)
    s.set_defaults(run=run_saliency)

    r = tasks.add_parser(
        "robustness",
        help="how much each method's map changes under noise, simplification, holes, ...",
        description="For each mesh, method and corruption, the LCC between the map of the "
        "original and the map of the corrupted mesh carried back by nearest neighbour. "
        "Writes OUT/robustness.json and OUT/robustness.md. " + common.OVERWRITE_RULE,
    )
    r.add_argument("meshes", nargs="+", help="meshes to corrupt")
    _add_methods(r)
    opts.add_out_folder(r, "folder for robustness.json and robustness.md")
    r.add_argument("--seed", type=opts.non_negative, default=0, help="seed of the corruptions")
    r.add_argument(
        "--model",
        help="model folder of method 'learned'; the bundled learned-metric when not given",
    )
    opts.add_force(r)
    opts.add_json(r)
    opts.add_quiet(r)
    r.set_defaults(run=run_robustness)

    e = tasks.add_parser(
        "matching",
        help="the Princeton protocol on FAUST (spectral, and learned with --model)",
        description="Match the pairs of a FAUST folder (BCICP layout) with the spectral "
        "embeddings and, with --model, with the learned ones alone and beside the spectral "
        "ones; write the geodesic errors (Kim et al. 2011): JSON, markdown, curves. "
        + common.OVERWRITE_RULE,
    )
    opts.add_dataset(e, ("faust",))
    e.add_argument(
        "--pairs", help="pairs file, 'source target' a line (default: DIR/test_pairs.txt)"
    )
    e.add_argument("--every", type=opts.positive, default=1, help="take every N-th pair")
    e.add_argument("--limit", type=opts.positive, help="at most N pairs")
    opts.add_matching_options(e)
    opts.add_out_folder(e, "folder for matching.json, matching.md and matching.png")
    opts.add_force(e)
    opts.add_json(e)
    opts.add_quiet(e)
    e.set_defaults(run=run_matching)


def _add_methods(p) -> None:
    from shapemetric.saliency.parameters import METHODS as ALL

    p.add_argument(
        "--methods",
        type=opts.name_list,
        default=",".join(METHODS),
        help=f"saliency methods to measure, comma-separated, from: {', '.join(ALL)}",
    )


def _emit(args, out: Path, names, **result) -> None:
    """The --json line: the output folder, the files written in it, and the results."""
    import json

    files = [str(out / name) for name in names if (out / name).exists()]
    common.emit(json.dumps({"output": str(out), "files": files, **result}))


def run_saliency(args) -> int:
    from shapemetric.batch.record import KeyedJournal, is_batch_folder
    from shapemetric.errors import InvalidInputError
    from shapemetric.evaluate.saliency_benchmark import DATASETS, evaluate_dataset, write_report

    if args.samples is not None and args.samples < 4:
        raise InvalidInputError(f"--samples should be >= 4, is {args.samples}")
    methods = opts.checked_methods(args.methods)
    folder = opts.datasets(args.dataset, tuple(DATASETS))
    ((name, directory),) = folder.items()
    earlier = Path(args.out).is_dir() and is_batch_folder(Path(args.out))
    out = common.out_folder(args.out, force=args.force or earlier)
    model = opts.learned_for(methods, args.model)
    opts.check_memory_option(args, model is not None, "method 'learned' in --methods")
    if model is not None:
        from shapemetric.learned import budget

        points = model.draw_points if args.samples is None else args.samples
        budget.check_limit(
            budget.saliency_bytes(points),
            args.memory_limit,
            f"learned saliency on draws of {points:,} points",
            "give fewer --samples",
        )
    unreadable: dict[str, str] = {}
    shapes = DATASETS[name](directory, on_error=unreadable.__setitem__)
    names = sorted([s.name for s in shapes] + list(unreadable))
    if args.split != "all":
        from shapemetric.learned.data import gaze_split

        keep = set(gaze_split(names)[args.split == "validation"])
        names = [n for n in names if n in keep]
    if args.limit is not None:
        names = names[: args.limit]
    shapes = [s for s in shapes if s.name in set(names)]
    unreadable = {n: e for n, e in unreadable.items() if n in set(names)}
    if not shapes:
        reasons = "; ".join(f"{n}: {e}" for n, e in unreadable.items())
        raise InvalidInputError(f"no shape of {directory} could be read ({reasons})")
    out.mkdir(exist_ok=True)
    journal = KeyedJournal(out, fresh=args.force)
    try:
        results = evaluate_dataset(
            shapes,
            methods,
            name,
            seed=args.seed,
            progress=common.progress(args),
            model=model,
            samples=args.samples,
            journal=journal,
        )
    except KeyboardInterrupt:
        print(
            f"shapemetric: interrupted; the shapes scored are kept in {out} (rerun to resume)",
            file=sys.stderr,
        )
        return common.EXIT_INTERRUPTED
    finally:
        journal.close()
    results["failed"] = dict(sorted({**unreadable, **results["failed"]}.items()))
    results["split"] = args.split
    write_report(results, out)
    if args.json:
        names = ["results.json", "report.md"] + sorted(p.name for p in out.glob("*.png"))
        _emit(args, out, names, results=results)
    scored = len(names) - len(results["failed"])
    common.note(
        args,
        f"scored {scored} of {len(names)} shapes ({results['reused']} maps reused); "
        f"wrote {out / 'results.json'} and {out / 'report.md'}",
    )
    for shape, error in results["failed"].items():
        print(f"shapemetric: failed: {shape}: {error}", file=sys.stderr)
    return common.EXIT_BAD_INPUT if results["failed"] else 0


def run_robustness(args) -> int:
    from shapemetric.errors import InvalidInputError
    from shapemetric.evaluate.robustness import evaluate_robustness, write_robustness
    from shapemetric.mesh import load_shape

    methods = opts.checked_methods(args.methods)
    out = common.out_folder(args.out, force=args.force)
    model = opts.learned_for(methods, args.model)
    stems = [Path(m).stem for m in args.meshes]
    if len(set(stems)) < len(stems):
        raise InvalidInputError("two meshes share a file name; rename one (results are by name)")
    shapes = {Path(m).stem: load_shape(m) for m in args.meshes}
    if any(shape.is_point_cloud for shape in shapes.values()):
        raise InvalidInputError("robustness needs triangle meshes, not point clouds")
    results = evaluate_robustness(
        shapes, methods, seed=args.seed, progress=common.progress(args), model=model
    )
    out.mkdir(exist_ok=True)
    write_robustness(results, out)
    if args.json:
        _emit(args, out, ["robustness.json", "robustness.md"], results=results)
    common.note(args, f"wrote {out / 'robustness.json'} and {out / 'robustness.md'}")
    return 0


def run_matching(args) -> int:
    from shapemetric.datasets.faust import read_pairs
    from shapemetric.evaluate.matching import (
        evaluate_faust,
        write_curve_plot,
        write_json,
        write_markdown,
    )
    from shapemetric.matching.embedding import DEFAULT_DIMENSION, ZOOMOUT_DIMENSION

    directory = opts.datasets(args.dataset, ("faust",))["faust"]
    out = common.out_folder(args.out, force=args.force)
    pairs = read_pairs(args.pairs or directory)[:: args.every][: args.limit]
    settings = opts.match_settings(args)
    # as `match` does: --m left at its default, the spectral matcher takes its own size
    m = ZOOMOUT_DIMENSION if args.m == DEFAULT_DIMENSION else args.m
    # label: the learned options of match_meshes
    runs = {
        f"spectral, m = {m}" + (", wave kernel signature" if args.descriptors == "wks" else ""): {}
    }
    if settings["model"] is not None:
        from shapemetric.learned import load_model

        learned = load_model(settings["model"], settings["up"])
        embedder = learned.embedder(args.m, args.theta)
        alone = dict(learned=learned, learned_only=True, learned_m=args.m, theta=args.theta)
        runs[f"learned alone, theta = {embedder.theta_for(True):g}"] = alone
        if not args.learned_only:
            label = (
                f"spectral + learned, theta = {embedder.theta_for(False):g}, "
                f"weight = {args.weight:g}"
            )
            runs[label] = dict(learned=learned, learned_m=args.m, theta=args.theta)
    for options in runs.values():
        options["descriptors"] = settings["descriptors"]
        if "learned" in options:
            options.update(memory_limit=args.memory_limit, second_weight=args.weight)
    results = {}
    for label, options in runs.items():
        results[label] = evaluate_faust(
            directory,
            pairs,
            m=m,
            progress=common.progress(args),
            orientation=not args.intrinsic,
            options=options,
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
    if args.json:
        _emit(args, out, ["matching.json", "matching.md", "matching.png"], summaries=summaries)
    elif not args.quiet:
        for label, summary in summaries.items():
            mirror = ""
            if summary.get("symmetric"):
                mirror = f" (mirror allowed {summary['symmetric']['mean_error']:.4f})"
            print(
                f"{label}: {len(pairs)} pairs, mean geodesic error "
                f"{summary['mean_error']:.4f}{mirror}",
                file=sys.stderr,
            )
        print(f"results in {out}", file=sys.stderr)
    return 0
