"""cores: the caller's share of the machine, and the same results with or without a fork."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from shapemetric import cores
from shapemetric.errors import InvalidInputError


def _blas_threads() -> int:
    return min(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")


def _two_cores_or_skip():
    """The fork tests run in a fresh interpreter (``_in_a_fresh_process``): a long test run
    leaves threads behind (a Dask cluster's, a web client's), and then no fork is safe."""
    if len(os.sched_getaffinity(0)) < 2 or not cores._fork_is_safe():
        pytest.skip("needs two cores and a process that may fork")


def _in_a_fresh_process(test) -> None:
    """Run this module's ``test`` in a new interpreter with two BLAS threads; fail with its
    output unless it passes."""
    import subprocess
    import sys

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two cores")
    script = f"import tests.test_cores as t; t.{test.__name__}()"
    environment = {**os.environ, "OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "2"}
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=environment
    )
    assert done.returncode == 0, done.stdout + done.stderr


def test_small_products_hold_one_thread_and_remember_the_callers():
    with threadpool_limits(limits=2, user_api="blas"):
        expected = min(2, len(os.sched_getaffinity(0)))
        assert cores.allowed() == expected
        with cores.small_products():
            assert _blas_threads() == 1
            assert cores.allowed() == expected
            with cores.large_product():
                assert _blas_threads() == expected
            assert _blas_threads() == 1
        assert _blas_threads() == 2


def test_a_caller_with_one_thread_gets_no_second_process():
    with threadpool_limits(limits=1, user_api="blas"):
        parent, other = cores.both(os.getpid, os.getpid)
    assert parent == other == os.getpid()


def _both_runs_the_first_call_in_a_child_and_gives_the_same_results():
    _two_cores_or_skip()
    rng = np.random.default_rng(3)
    matrix = rng.standard_normal((200, 200))

    def first():
        return os.getpid(), np.linalg.eigvalsh(matrix + matrix.T)

    (child, values), here = cores.both(first, os.getpid)
    assert here == os.getpid() and child != os.getpid()
    assert np.array_equal(values, np.linalg.eigvalsh(matrix + matrix.T))


def _a_child_is_allowed_one_core_and_starts_no_grandchild():
    _two_cores_or_skip()
    with threadpool_limits(limits=2, user_api="blas"):

        def in_the_child():
            with cores.started(os.getpid) as later:
                return cores.allowed(), later.forked

        (allowed, forked), here = cores.both(in_the_child, cores.allowed)
    assert allowed == 1 and not forked
    assert here == 1  # the child holds the other core while the second call runs


def _an_error_in_the_child_is_raised_in_the_parent_as_it_was():
    _two_cores_or_skip()

    def fails():
        raise InvalidInputError("the source mesh has no faces")

    with pytest.raises(InvalidInputError, match="the source mesh has no faces"):
        cores.both(fails, lambda: 1)


def _a_child_that_dies_is_one_clear_error():
    _two_cores_or_skip()
    with pytest.raises(RuntimeError, match="worker process died"):
        cores.both(lambda: os._exit(3), lambda: 1)


def _a_result_never_asked_for_stops_its_child_and_counts_no_core():
    _two_cores_or_skip()
    with threadpool_limits(limits=2, user_api="blas"):
        with cores.started(lambda: time.sleep(60)) as later:
            assert later.forked
            assert cores.allowed() == 1  # the child holds the second core
            child = later._child
        assert cores.allowed() == 2
    assert child.exitcode is not None  # killed on leaving the block, not after a minute
    assert cores._children == 0


def _mapped_gives_the_list_in_order_with_the_later_half_in_a_child():
    _two_cores_or_skip()
    with threadpool_limits(limits=2, user_api="blas"):
        found = cores.mapped(lambda x: (x * x, os.getpid()), range(7))
    assert [value for value, _ in found] == [x * x for x in range(7)]
    pids = [pid for _, pid in found]
    assert pids[:4] == [os.getpid()] * 4  # the earlier half (one more when odd) here
    assert len(set(pids[4:])) == 1 and pids[4] != os.getpid()
    assert cores._children == 0


def test_mapped_on_one_core_is_the_plain_list():
    with threadpool_limits(limits=1, user_api="blas"):
        found = cores.mapped(lambda x: (x + 1, os.getpid()), [3, 1, 2])
    assert found == [(4, os.getpid()), (2, os.getpid()), (3, os.getpid())]
    assert cores.mapped(lambda x: x, []) == []


def test_without_a_fork_a_result_never_asked_for_is_never_computed():
    calls = []
    with threadpool_limits(limits=1, user_api="blas"):
        with cores.started(lambda: calls.append(1)) as later:
            assert not later.forked
    assert calls == []


def test_both_runs_the_first_call_in_a_child_and_gives_the_same_results():
    _in_a_fresh_process(_both_runs_the_first_call_in_a_child_and_gives_the_same_results)


def test_an_error_in_the_child_is_raised_in_the_parent_as_it_was():
    _in_a_fresh_process(_an_error_in_the_child_is_raised_in_the_parent_as_it_was)


def test_a_child_that_dies_is_one_clear_error():
    _in_a_fresh_process(_a_child_that_dies_is_one_clear_error)


def test_a_result_never_asked_for_stops_its_child_and_counts_no_core():
    _in_a_fresh_process(_a_result_never_asked_for_stops_its_child_and_counts_no_core)


def test_mapped_gives_the_list_in_order_with_the_later_half_in_a_child():
    _in_a_fresh_process(_mapped_gives_the_list_in_order_with_the_later_half_in_a_child)


def test_a_child_is_allowed_one_core_and_starts_no_grandchild():
    _in_a_fresh_process(_a_child_is_allowed_one_core_and_starts_no_grandchild)
