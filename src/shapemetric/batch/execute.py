"""Running tasks: the worker side (one task, one thread, every failure caught) and the
places to run them (this process, local processes, a Dask cluster)."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

#: environment that keeps BLAS and OpenMP pools at one thread in a worker process
ONE_THREAD = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}


@dataclass(frozen=True)
class Task:
    """One unit of a batch: the inputs of one row and where its outputs go.

    Attributes
    ----------
    key : str
        The row's name, the input's relative path (``a/b.ply``; ``s.ply -> t.ply`` for a pair).
    inputs : tuple of str
        Input files, as the worker opens them (paths mode).
    outputs : dict of str -> str
        Output name -> file, as the worker writes it (paths mode).
    settings : dict
        The job's options, JSON-ready (part of the resume key).
    payload : tuple of bytes or None
        The inputs' bytes when they travel with the task (bytes mode); the worker then writes
        its outputs to a temporary folder and sends their bytes back.
    """

    key: str
    inputs: tuple[str, ...]
    outputs: dict
    settings: dict
    payload: tuple[bytes, ...] | None = None


@dataclass
class Outcome:
    """What a worker sends back for one task.

    Attributes
    ----------
    key, status ('done' or 'failed'), error (one line, empty when done), seconds (wall time
    of the job, s), digest (SHA-256 of the inputs' bytes), fields (the job's JSON-ready
    summary), files (output name -> bytes, bytes mode only).
    """

    key: str
    status: str
    error: str = ""
    seconds: float = 0.0
    digest: str = ""
    fields: dict = field(default_factory=dict)
    files: dict | None = None


def _one_line(error: BaseException) -> str:
    from shapemetric.errors import InvalidInputError

    text = str(error).strip().splitlines()[0] if str(error).strip() else ""
    if isinstance(error, InvalidInputError):
        return text
    if isinstance(error, MemoryError):
        return "out of memory"
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


@contextlib.contextmanager
def one_thread():
    """BLAS and numba at one thread for the duration (a worker runs one task per core)."""
    import numba
    from threadpoolctl import threadpool_limits

    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            yield
    finally:
        numba.set_num_threads(before)


def execute(job, task: Task) -> Outcome:
    """Run ``job(inputs, outputs, settings) -> fields`` on one task, on one thread; any
    exception becomes a failed Outcome with a one-line error (KeyboardInterrupt passes)."""
    from shapemetric.batch.digest import bytes_digest, combined_digest, file_digest

    start = time.perf_counter()
    try:
        with one_thread(), contextlib.ExitStack() as stack:
            if task.payload is None:
                inputs = [Path(p) for p in task.inputs]
                outputs = {k: Path(v) for k, v in task.outputs.items()}
                for path in outputs.values():
                    path.parent.mkdir(parents=True, exist_ok=True)
                digest = combined_digest([file_digest(p) for p in inputs])
            else:
                scratch = Path(stack.enter_context(tempfile.TemporaryDirectory()))
                inputs = []
                for i, (name, data) in enumerate(zip(task.inputs, task.payload, strict=True)):
                    inputs.append(scratch / f"in{i}" / Path(name).name)
                    inputs[-1].parent.mkdir()
                    inputs[-1].write_bytes(data)
                outputs = {k: scratch / "out" / k / Path(v).name for k, v in task.outputs.items()}
                for path in outputs.values():
                    path.parent.mkdir(parents=True)
                digest = combined_digest([bytes_digest(d) for d in task.payload])
            fields = job(inputs, outputs, task.settings)
            files = None
            if task.payload is not None:
                files = {k: p.read_bytes() for k, p in outputs.items() if p.is_file()}
    except KeyboardInterrupt:
        raise
    except BaseException as error:  # noqa: BLE001  (isolation: one row, never the batch)
        return Outcome(task.key, "failed", _one_line(error), time.perf_counter() - start)
    return Outcome(task.key, "done", "", time.perf_counter() - start, digest, fields, files)


class InProcess(cf.Executor):
    """Runs each task at submission, in this process (``--workers 1``)."""

    def submit(self, fn, /, *args, **kwargs):
        future = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except KeyboardInterrupt:
            raise
        except BaseException as error:  # noqa: BLE001
            future.set_exception(error)
        return future


def _worker_start() -> None:
    """Start of a local worker process: one thread, Ctrl-C left to the parent."""
    import signal

    os.environ.update(ONE_THREAD)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def local_pool(workers: int) -> cf.Executor:
    """``workers`` local processes (spawned: no threads inherited from this process)."""
    import multiprocessing

    if workers == 1:
        return InProcess()
    return cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_start,
    )


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


class Cluster:
    """A Dask distributed client as an Executor (``--scheduler tcp://HOST:PORT``)."""

    def __init__(self, address: str):
        from shapemetric.errors import InvalidInputError

        try:
            from distributed import Client
        except ImportError:
            raise InvalidInputError(
                "--scheduler needs Dask distributed: pip install 'shapemetric[cluster]'"
            ) from None
        try:
            self.client = Client(address, timeout="20s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as error:
            raise InvalidInputError(
                f"--scheduler {address}: no scheduler there ({error})"
            ) from None
        self.executor = self.client.get_executor(pure=False)

    @property
    def workers(self) -> int:
        """Task slots of the cluster now (threads of all workers), at least 1."""
        return max(1, sum(self.client.nthreads().values()))

    def submit(self, fn, *args):
        return self.executor.submit(fn, *args)

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        with contextlib.suppress(Exception):
            self.executor.shutdown(wait=wait)
        with contextlib.suppress(Exception):
            self.client.close()


def nothing_job(inputs, outputs, settings) -> dict:
    """A job that does nothing: what a task costs beyond its work (scheduling, transfer)."""
    return {}
