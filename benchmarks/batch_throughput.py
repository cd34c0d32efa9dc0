"""Meshes a minute over the shared CGAL meshes: 1 and 2 local workers and a local Dask
cluster (2 worker processes, 1 thread each), plus the per-task overhead of each way.

Run from the repository root (``make batch-bench``)::

    python benchmarks/batch_throughput.py
    python benchmarks/batch_throughput.py --quick --results /tmp/benchout

Every run is ``shapemetric.batch.run_batch`` with the saliency verb's job at the thesis'
settings (N = 5000, grid 256) into a fresh folder, so nothing is skipped. The overhead is
measured with a job that does nothing, over ``--empty`` tasks. The machine's load average is
recorded before and after each run: other work on the machine slows every number here.
Results go to ``docs/results/batch-throughput.json`` and ``.md`` (``_bench.pages``;
``--page-only`` re-renders the page from the JSON).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from _bench import pages
from shapemetric.batch import Task, run_batch
from shapemetric.batch.execute import nothing_job

PAGE = pages.PAGES["batch-throughput"]
REPO = Path(__file__).resolve().parent.parent
CGAL = REPO.parent / "shared" / "data" / "meshes" / "cgal"


def _tasks(meshes, out: Path, parameters: dict) -> list[Task]:
    settings = {
        "method": "ours",
        "parameters": parameters,
        "model": None,
        "points": None,
        "colour_scale": "linear",
    }
    return [
        Task(
            m.name,
            (str(m),),
            {"ply": str(out / m.with_suffix(".ply").name), "values": str(out / (m.stem + ".npy"))},
            settings,
        )
        for m in meshes
    ]


def _timed(label, tasks, job, out, **options) -> dict:
    shutil.rmtree(out, ignore_errors=True)
    load = os.getloadavg()[0]
    report = run_batch(tasks, job, out, **options)
    seconds = report.seconds
    row = {
        "run": label,
        "tasks": len(tasks),
        "done": report.counts["done"],
        "failed": report.counts["failed"],
        "seconds": round(seconds, 2),
        "per_minute": round(60.0 * len(tasks) / seconds, 2),
        "task_seconds": round(sum(r["seconds"] for r in report.rows) / len(tasks), 3),
        "load_before": round(load, 2),
        "load_after": round(os.getloadavg()[0], 2),
    }
    print(row, file=sys.stderr, flush=True)
    return row


def measure(quick: bool, empty: int, folder: Path) -> dict:
    from distributed import LocalCluster

    from shapemetric.cli.saliency import saliency_job

    meshes = sorted(CGAL.glob("*.off"))
    if quick:
        meshes = meshes[:4]
    parameters = {"n_samples": 2000, "grid": 128} if quick else {"n_samples": 5000, "grid": 256}
    out = PAGE.out_for(folder)
    runs, overhead = [], []
    for label, options in (("1 local worker", {"workers": 1}), ("2 local workers", {"workers": 2})):
        target = out / label.replace(" ", "-")
        runs.append(
            _timed(label, _tasks(meshes, target, parameters), saliency_job, target, **options)
        )
        nothing = _tasks([meshes[0]] * 1, out / "nothing", {})
        nothing = [Task(f"{i}", t.inputs, {}, t.settings) for i in range(empty) for t in nothing]
        overhead.append(_timed(label, nothing, nothing_job, out / "nothing", **options))
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address
        target = out / "cluster"
        label = "local Dask cluster (2 workers x 1 thread)"
        runs.append(
            _timed(
                label, _tasks(meshes, target, parameters), saliency_job, target, scheduler=address
            )
        )
        nothing = [Task(f"{i}", (str(meshes[0]),), {}, {}) for i in range(empty)]
        overhead.append(_timed(label, nothing, nothing_job, out / "nothing", scheduler=address))
        sent = [Task(f"{i}", (str(meshes[0]),), {}, {}) for i in range(empty)]
        overhead.append(
            _timed(
                label + ", bytes sent",
                sent,
                nothing_job,
                out / "nothing",
                scheduler=address,
                send_bytes=True,
            )  # fmt: skip
        )
    for row in overhead:
        row["per_task_ms"] = round(1000.0 * row["seconds"] / row["tasks"], 2)
    return {
        "meshes": len(meshes),
        "settings": parameters,
        "cores": os.cpu_count(),
        "runs": runs,
        "overhead": overhead,
    }


def markdown(report: dict) -> str:
    """The page's body from the report (``templates/batch-throughput.md.j2``)."""
    return pages.render_template("batch-throughput", report=report)


def main(argv=None) -> int:
    parser = pages.parser(__doc__)
    parser.add_argument("--quick", action="store_true", help="4 meshes at N = 2000, grid 128")
    parser.add_argument("--empty", type=int, default=200, help="do-nothing tasks per overhead run")
    args = pages.parse(parser, PAGE, markdown, argv)
    if args is None:  # --page-only: the page re-rendered from its JSON
        return 0
    record = pages.provenance(PAGE, argv)
    report = {"provenance": record, **measure(args.quick, args.empty, args.results)}
    print(pages.write(PAGE, report, markdown(report), args.results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
