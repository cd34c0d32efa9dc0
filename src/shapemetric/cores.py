"""How many cores a call may use, and two ways to use them: BLAS threads and a second process.

The caller decides: the number of BLAS threads in force when a job starts (``allowed``) is
its share of the machine. A batch worker runs with one thread, so nothing here adds cores to
it; a command on its own has them all (OpenBLAS' default, or ``OMP_NUM_THREADS``).

* ``small_products()``: one BLAS thread inside (small products only spin with more), while
  remembering the caller's count, which ``large_product()`` restores for a big product.
* ``started(function)``: a call begun at once in a forked process, when the caller allows two
  cores and a fork is safe (Linux, on the main thread, no other Python thread but tqdm's idle
  monitor, not inside a daemon process); otherwise run here only if its result is asked for.
  Either way the result is the same.
* ``both(first, second)``: two independent calls, the first through ``started``.
* ``mapped(function, items)``: ``[function(x) for x in items]``, the later half through
  ``started``.
"""

from __future__ import annotations

import contextvars
import multiprocessing
import os
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from threadpoolctl import ThreadpoolController

_controller: ThreadpoolController | None = None
#: the caller's BLAS threads while ``small_products`` holds them at one
_outer: contextvars.ContextVar[int | None] = contextvars.ContextVar("outer_threads", default=None)
#: children of ``started`` still running (each holds one of the allowed cores)
_children = 0
#: whether this process is such a child (which has one core)
_in_child = False


def _blas() -> ThreadpoolController:
    global _controller
    if _controller is None:  # scanning the loaded libraries takes a millisecond or two
        _controller = ThreadpoolController()
    return _controller


def allowed() -> int:
    """Cores the current call may use: its BLAS threads (the caller's, inside
    ``small_products``), at most the cores this process may run on, less one for each child
    of ``started`` still running; at least 1. In such a child, 1."""
    if _in_child:
        return 1
    outer = _outer.get()
    if outer is None:
        counts = [info["num_threads"] for info in _blas().select(user_api="blas").info()]
        outer = min(counts) if counts else 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(outer, cores or 1) - _children)


@contextmanager
def small_products() -> Iterator[None]:
    """One BLAS thread inside; ``allowed()`` and ``large_product()`` still see the caller's."""
    token = _outer.set(allowed())
    try:
        with _blas().limit(limits=1, user_api="blas"):
            yield
    finally:
        _outer.reset(token)


@contextmanager
def large_product() -> Iterator[None]:
    """The caller's BLAS threads inside (for one big product under ``small_products``)."""
    with _blas().limit(limits=allowed(), user_api="blas"):
        yield


#: threads that may run while a process forks: tqdm's monitor (a daemon that sleeps and, every
#: 10 s, reads the open bars under tqdm's lock; a forked child here never touches tqdm)
_IDLE_THREADS = ("tqdm_monitor",)


def _fork_is_safe() -> bool:
    others = [
        thread
        for thread in threading.enumerate()
        if thread is not threading.main_thread() and thread.name not in _IDLE_THREADS
    ]
    return (
        sys.platform.startswith("linux")
        and threading.current_thread() is threading.main_thread()
        and not others
        and not multiprocessing.current_process().daemon
    )


class Later:
    """A call's result, computed in a forked child started at once, or here when first asked
    (``started``)."""

    def __init__(self, function: Callable[[], object], fork: bool):
        self._function = function
        self._child = self._receive = None
        self._done = False  # the result (or the child's error) is in
        self._value: object = None
        self._error: BaseException | None = None
        self.forked = fork  # whether the call runs in a child process
        if not fork:
            return
        context = multiprocessing.get_context("fork")
        self._receive, send = context.Pipe(duplex=False)

        def run() -> None:
            global _in_child
            _in_child = True
            try:
                outcome = (True, function())
            except BaseException as error:  # noqa: BLE001 - carried to the parent as it was
                outcome = (False, error)
            send.send(outcome)

        global _children
        self._child = context.Process(target=run, daemon=True)
        self._child.start()
        _children += 1
        send.close()

    def result(self) -> object:
        """The call's return value (its exception, raised here)."""
        if not self._done:
            if self._child is None:
                self._value = self._function()
                self._done = True
            else:
                self._collect()
        if self._error is not None:
            raise self._error
        return self._value

    def _collect(self) -> None:
        """Wait for the child's outcome (value or error), then stop it."""
        try:
            succeeded, outcome = self._receive.recv()
        except EOFError:
            self._child.join()
            status = self._child.exitcode
            self.close()
            raise RuntimeError(f"a worker process died (exit status {status})") from None
        self._value, self._error = (outcome, None) if succeeded else (None, outcome)
        self._done = True
        self.close()

    def close(self) -> None:
        """Stop the child if it still runs (its result was not asked for)."""
        global _children
        if self._child is None:
            return
        _children -= 1
        self._receive.close()
        if self._child.is_alive() and not self._done:
            self._child.kill()
        self._child.join()
        self._child = None


@contextmanager
def started(function: Callable[[], object]) -> Iterator[Later]:
    """``function`` started now in a forked process when two cores are allowed and a fork is
    safe (module notes), else run only if and when its result is asked for; the child is
    stopped on leaving the block."""
    later = Later(function, fork=allowed() >= 2 and _fork_is_safe())
    try:
        yield later
    finally:
        later.close()


def both(first: Callable[[], object], second: Callable[[], object]) -> tuple[object, object]:
    """``(first(), second())``, the first in a forked process when two cores are allowed
    (module notes). The child inherits ``first`` (nothing is pickled but its result); an
    exception of either call is raised here as it was raised there."""
    with started(first) as later:
        if not later.forked:  # one after the other, in order
            later.result()
        second_result = second()
        return later.result(), second_result


def mapped(function: Callable[[object], object], items) -> list:
    """``[function(x) for x in items]``, the later half in a forked process when two cores
    are allowed (``started``; the earlier half, one more when odd, here). Each item's result
    does not depend on where it was computed, so the list is the same either way."""
    items = list(items)
    half = (len(items) + 1) // 2
    if len(items) < 2:
        return [function(x) for x in items]
    with started(lambda: [function(x) for x in items[half:]]) as later:
        here = [function(x) for x in items[:half]]
        return here + later.result()
