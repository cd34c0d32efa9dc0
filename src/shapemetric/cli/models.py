"""``shapemetric models``: the trained models bundled with the package, and copying one out."""

from __future__ import annotations

import json

from shapemetric.cli import _common as common
from shapemetric.cli import _options as opts


def configure(verb: str, p) -> None:
    p.description = (
        "List the bundled models (name, job, size, licence, headline scores), or copy one "
        "out as an ordinary model folder. Each job uses its bundled model when none is given."
    )
    tasks = p.add_subparsers(dest="task", parser_class=common.Parser, metavar="TASK")
    listing = tasks.add_parser("list", help="the bundled models (the default task)")
    opts.add_json(listing)
    opts.add_quiet(listing)
    listing.set_defaults(run=run_list)
    export = tasks.add_parser(
        "export",
        help="copy a bundled model into a new folder",
        description="Copy a bundled model (its files and its card) into a new or empty folder.",
    )
    export.add_argument("name", help="bundled model name, from `shapemetric models`")
    export.add_argument("directory", help="new or empty folder to copy it into")
    opts.add_force(export, "the folder")
    opts.add_json(export)
    opts.add_quiet(export)
    export.set_defaults(run=run_export)
    opts.add_json(p)
    opts.add_quiet(p)
    p.set_defaults(run=run_list)


def run_list(args) -> int:
    from shapemetric import models

    cards = models.cards()
    if args.json:
        common.emit(
            json.dumps(
                [
                    {
                        "name": c.name,
                        "job": c.job,
                        "bytes": c.size,
                        "licence": c.licence,
                        "scores": c.fields.get("scores", {}),
                        "default_for": [j for j, n in models.DEFAULTS.items() if n == c.name],
                    }
                    for c in cards
                ]
            )
        )
        return 0
    if not cards:
        common.emit("no models are bundled with this installation")
        return 0
    for c in cards:
        common.emit(f"{c.name}  ({c.job}, {c.size / 1e6:.1f} MB)")
        common.emit(f"    {c.fields.get('summary', '')}")
        common.emit(f"    scores: {c.headline}")
        common.emit(f"    licence: {c.licence}")
    return 0


def run_export(args) -> int:
    from shapemetric import models

    out = common.out_folder(args.directory, "DIRECTORY", force=args.force)
    models.export(args.name, out, replace=args.force)
    if args.json:
        common.emit(json.dumps({"model": args.name, "output": str(out)}))
    common.note(args, f"copied {args.name} to {out}")
    return 0
