"""One batch run: decide what is done, run the rest with a bounded number in flight, keep a
row for every input, and leave a whole results table even when interrupted."""

from __future__ import annotations

import concurrent.futures as cf
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from shapemetric.batch import record
from shapemetric.batch.digest import combined_digest, file_digest, settings_digest, stat_key
from shapemetric.batch.execute import Cluster, Outcome, Task, execute, local_pool
from shapemetric.files import atomic_path
from shapemetric.progress import progress_bar

__all__ = ["BatchReport", "Task", "run_batch"]

#: tasks in flight per worker: enough to keep each busy, few enough to bound memory
IN_FLIGHT_PER_WORKER = 2


@dataclass(frozen=True)
class BatchReport:
    """The end of a batch run.

    Attributes
    ----------
    rows : list of dict
        One per input, in input order: ``input``, ``status`` ('done', 'skipped', 'failed'),
        ``error``, ``seconds`` (of the run that made the outputs), ``fields``, ``digest``,
        ``settings``; inputs never reached (an interrupt) have no row.
    results : Path
        The ``results.csv`` written.
    seconds : float
        Wall time of this run, s.
    interrupted : bool
    """

    rows: list
    results: Path
    seconds: float
    interrupted: bool = False
    counts: dict = field(default_factory=dict)

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.rows if r["status"] == "failed"]


def plural(unit: str) -> str:
    """``mesh`` -> ``meshes``, ``photo`` -> ``photos``."""
    return unit + ("es" if unit.endswith(("sh", "ch", "s", "x")) else "s")


def _up_to_date(task: Task, previous: dict | None, settings: str) -> bool:
    """Whether an earlier record covers ``task``: done, same settings, outputs there, inputs
    of the same content (same size and time, or else the same digest)."""
    if previous is None or previous.get("status") != "done":
        return False
    if previous.get("settings") != settings:
        return False
    if not all(Path(p).is_file() for p in task.outputs.values()):
        return False
    paths = [Path(p) for p in task.inputs]
    if previous.get("stat") == stat_key(paths):
        return True
    return previous.get("digest") == combined_digest([file_digest(p) for p in paths])


def _with_payload(task: Task) -> Task:
    data = tuple(Path(p).read_bytes() for p in task.inputs)
    return Task(task.key, task.inputs, task.outputs, task.settings, data)


def _store(outcome: Outcome, task: Task) -> None:
    """Write the output bytes a worker sent back (bytes mode) onto their places."""
    for name, data in (outcome.files or {}).items():
        target = Path(task.outputs[name])
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(target) as tmp:
            tmp.write_bytes(data)


def run_batch(
    tasks: list[Task],
    job: Callable,
    out: str | Path,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    send_bytes: bool = False,
    force: bool = False,
    progress: bool = False,
    unit: str = "input",
) -> BatchReport:
    """Run ``job`` over ``tasks`` into the folder ``out``; resumable and isolated.

    Parameters
    ----------
    tasks : one per input (``Task``); outputs lie below ``out``.
    job : ``job(inputs: list[Path], outputs: dict[str, Path], settings: dict) -> dict``, a
        module-level function (it is pickled by name for worker processes and clusters).
    out : the output folder (created); it receives the journal and ``results.csv``.
    workers : local processes (1: in this process); ignored with ``scheduler``.
    scheduler : address of a Dask scheduler (``tcp://HOST:PORT``) to run the tasks there.
    send_bytes : send each input's bytes with its task and its outputs' bytes back, for
        workers that cannot read or write the paths; by default workers use the paths.
    force : redo inputs that an earlier run finished.
    progress : a progress bar over inputs, with throughput.
    unit : the name of one input in the bar (``mesh``, ``photo``, ``pair``).

    Returns
    -------
    BatchReport; a KeyboardInterrupt finishes the tasks running (a second one stops at
    once), writes the table and returns with ``interrupted`` True.
    """
    started = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    previous = record.read_journal(out)
    settings = {t.key: settings_digest({"job": f"{job.__module__}.{job.__name__}", **t.settings})
                for t in tasks}  # fmt: skip
    rows: dict[str, dict] = {}
    todo: list[Task] = []
    for task in tasks:
        earlier = previous.get(task.key)
        if not force and _up_to_date(task, earlier, settings[task.key]):
            rows[task.key] = {**earlier, "status": "skipped"}
        else:
            todo.append(task)
    journal = record.Journal(out)
    interrupted = False
    pool = None
    try:
        if todo:
            pool = Cluster(scheduler) if scheduler else local_pool(workers)
            pools = [pool]

            def renew():
                pools[-1].shutdown(wait=False)
                pools.append(local_pool(workers))
                return pools[-1]

            slots = pool.workers if scheduler else workers
            interrupted = _run(
                todo, job, pool, renew, slots * IN_FLIGHT_PER_WORKER, send_bytes, settings, rows,
                journal, progress, unit, len(tasks) - len(todo),
            )  # fmt: skip
    finally:
        journal.close()
        if pool is not None:
            pools[-1].shutdown(wait=not interrupted, cancel_futures=True)
        ordered = [rows[t.key] for t in tasks if t.key in rows]
        merged = {**previous, **{r["input"]: r for r in ordered if r["status"] != "skipped"}}
        record.compact_journal(out, merged)
        results = record.write_results(out, ordered)
    counts = {s: sum(r["status"] == s for r in ordered) for s in ("done", "skipped", "failed")}
    return BatchReport(ordered, results, time.perf_counter() - started, interrupted, counts)


def _run(
    todo, job, pool, renew, limit, send_bytes, settings, rows, journal, progress, unit, skipped
):
    """Submit with at most ``limit`` in flight; record each outcome as it comes. Returns
    whether the run was interrupted.

    When a local worker process dies, every input in flight on that pool is a suspect: the
    suspects run again one at a time on a new pool, and only an input that kills a pool on
    its own is recorded as failed."""
    pending = iter(todo)
    inflight: dict[cf.Future, Task] = {}
    suspects: deque[Task] = deque()
    alone: set[str] = set()
    count = 0
    begun = time.perf_counter()
    with progress_bar(len(todo) + skipped, plural(unit), progress, unit=unit) as bar:
        bar.update(skipped)

        def finish(future, task):
            nonlocal count
            try:
                outcome = future.result()
            except cf.CancelledError:
                return
            except cf.BrokenExecutor as error:  # a local worker process died
                if task.key not in alone:
                    suspects.append(task)
                    return
                outcome = Outcome(task.key, "failed", f"the worker running it died ({error})")
            except Exception as error:  # the cluster lost it
                outcome = Outcome(task.key, "failed", f"the worker running it died ({error})")
            if outcome.status == "done" and outcome.files is not None:
                try:
                    _store(outcome, task)
                except OSError as error:
                    outcome = Outcome(task.key, "failed", f"{error.filename}: {error.strerror}")
            paths = [Path(p) for p in task.inputs]
            fields = dict(outcome.fields)
            if outcome.status == "done":
                fields["outputs"] = dict(task.outputs)
            row = {
                "input": task.key,
                "status": outcome.status,
                "error": outcome.error,
                "seconds": round(outcome.seconds, 3),
                "fields": fields,
                "digest": outcome.digest,
                "stat": stat_key(paths) if outcome.status == "done" else None,
                "settings": settings[task.key],
            }
            rows[task.key] = row
            journal.add(row)
            count += 1
            bar.update(1)
            rate = 60.0 * count / max(time.perf_counter() - begun, 1e-9)
            bar.desc = f"{plural(unit)} ({rate:.1f}/min)"

        def send(task):
            return pool.submit(execute, job, _with_payload(task) if send_bytes else task)

        def recover():
            """After a pool broke: collect what was in flight, then run the suspects one
            at a time, each on a live pool."""
            nonlocal pool
            for future in cf.as_completed(list(inflight)):
                finish(future, inflight.pop(future))
            pool = renew()
            while suspects:
                task = suspects.popleft()
                alone.add(task.key)
                try:
                    future = send(task)
                except cf.BrokenExecutor:
                    pool = renew()
                    future = send(task)
                cf.wait([future])
                broke = isinstance(future.exception(), cf.BrokenExecutor)
                finish(future, task)
                if broke:
                    pool = renew()

        try:
            for task in pending:
                while len(inflight) >= limit:
                    done, _ = cf.wait(inflight, return_when=cf.FIRST_COMPLETED)
                    for future in done:
                        finish(future, inflight.pop(future))
                    if suspects:
                        recover()
                try:
                    future = send(task)
                except cf.BrokenExecutor:  # the pool broke since the last look
                    recover()
                    future = send(task)
                inflight[future] = task
                for future in [f for f in inflight if f.done()]:
                    finish(future, inflight.pop(future))
                if suspects:
                    recover()
            while inflight:
                for future in cf.as_completed(list(inflight)):
                    finish(future, inflight.pop(future))
                if suspects:
                    recover()
        except KeyboardInterrupt:
            for future in inflight:
                future.cancel()
            running = [f for f in inflight if not f.cancelled()]
            if running:
                print(
                    f"shapemetric: interrupted: finishing the {len(running)} running "
                    f"{plural(unit)} (Ctrl-C again stops at once)",
                    file=sys.stderr,
                )
                try:
                    for future in cf.as_completed(running):
                        finish(future, inflight[future])
                except KeyboardInterrupt:
                    pass
            return True
    return False
