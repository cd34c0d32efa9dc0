"""Many inputs from one verb: the batch options, the output folder, running the tasks."""

from __future__ import annotations

import sys
from pathlib import Path

from shapemetric.cli._common import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    emit,
    note,
    out_folder,
    progress,
)

#: the batch contract, said in the help of every verb that takes many inputs
BATCH_RULE = (
    "Many inputs: give a folder (searched recursively), a glob or a .txt list of files, and "
    "-o OUT_DIR; outputs mirror the inputs' relative paths, OUT_DIR/results.csv has a row per "
    "input, a rerun skips inputs done with the same content and settings (--force redoes "
    "them), and the exit status is 2 when any failed."
)


def add_batch_options(p, force: bool = True) -> None:
    """--workers, --scheduler, --send-bytes (and --force) of a verb that takes many inputs."""
    g = p.add_argument_group("many inputs")
    from shapemetric.cli._options import positive

    g.add_argument(
        "--workers",
        type=positive,
        default=None,
        help="local worker processes, each running one input at a time on one thread "
        "(default: the number of cores; 1 runs in this process)",
    )
    g.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the inputs on a Dask cluster, e.g. tcp://HOST:8786 (pip install "
        "'shapemetric[cluster]' on every machine); workers read and write the paths",
    )
    g.add_argument(
        "--send-bytes",
        action="store_true",
        help="send each input's bytes with its task and the outputs' bytes back, for cluster "
        "workers that cannot see these paths",
    )
    if force:
        g.add_argument(
            "--force",
            action="store_true",
            help="redo inputs an earlier run into OUT_DIR finished, and write into a non-empty "
            "folder that no batch run made",
        )


def batch_out_folder(path: str | None, force: bool) -> Path:
    """The checked output folder of a batch run: new, empty, one an earlier batch run wrote
    (it is resumed), or any folder with ``force``."""
    from shapemetric.batch.record import is_batch_folder
    from shapemetric.errors import InvalidInputError

    if path is None:
        raise InvalidInputError("many inputs need -o OUT_DIR, the output folder")
    out = Path(path)
    resumable = out.is_dir() and is_batch_folder(out)
    return out_folder(path, "-o", force=force or resumable)


def batch_inputs(spec: str, suffixes: tuple[str, ...], what: str, out: Path):
    """The inputs of ``spec`` (a folder, glob or list), checked against the output folder."""
    from shapemetric.batch.inputs import check_out_folder, collect_inputs

    inputs = collect_inputs(spec, suffixes, what)
    check_out_folder(out, inputs, spec)
    return inputs


def check_unique_outputs(tasks) -> None:
    """Two inputs that would write the same output file are refused before any work."""
    from shapemetric.errors import InvalidInputError

    seen: dict[str, str] = {}
    for task in tasks:
        for path in task.outputs.values():
            if path in seen:
                raise InvalidInputError(f"{seen[path]} and {task.key} would both write {path}")
            seen[path] = task.key


def run_many(args, tasks, job, unit: str) -> int:
    """Run a verb's tasks as a batch; summary on stderr, failures listed, exit 2 if any."""
    from shapemetric.batch.execute import default_workers
    from shapemetric.batch.run import plural, run_batch

    check_unique_outputs(tasks)
    if getattr(args, "send_bytes", False) and not getattr(args, "scheduler", None):
        note(args, "--send-bytes without --scheduler: local workers read the paths anyway")
    report = run_batch(
        tasks,
        job,
        args.output,
        workers=getattr(args, "workers", None) or default_workers(),
        scheduler=getattr(args, "scheduler", None),
        send_bytes=bool(getattr(args, "send_bytes", False) and getattr(args, "scheduler", None)),
        force=getattr(args, "force", False),
        progress=progress(args),
        unit=unit,
    )
    counts = report.counts
    done = counts["done"]
    rate = 60.0 * done / report.seconds if report.seconds > 0 else 0.0
    if args.json:
        import json

        emit(
            json.dumps(
                {
                    "results": str(report.results),
                    "inputs": len(tasks),
                    **counts,
                    "interrupted": report.interrupted,
                    "seconds": round(report.seconds, 3),
                    "failures": [{"input": r["input"], "error": r["error"]} for r in report.failed],
                }
            )
        )
    note(
        args,
        f"{done} done, {counts['skipped']} skipped, {counts['failed']} failed of {len(tasks)} "
        f"{plural(unit)} in {report.seconds:.1f} s ({rate:.1f} {plural(unit)}/min); "
        f"{report.results}",
    )
    for row in report.failed:
        print(f"shapemetric: failed: {row['input']}: {row['error']}", file=sys.stderr)
    if report.interrupted:
        print("shapemetric: interrupted; finished work kept (rerun to resume)", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_BAD_INPUT if report.failed else 0
