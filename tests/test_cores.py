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
    if len(os.sched_getaffinity(0)) < 2 or not cores._fork_is_safe():
        pytest.skip("needs two cores and a process that may fork")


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


def test_both_runs_the_first_call_in_a_child_and_gives_the_same_results():
    _two_cores_or_skip()
    rng = np.random.default_rng(3)
    matrix = rng.standard_normal((200, 200))

    def first():
        return os.getpid(), np.linalg.eigvalsh(matrix + matrix.T)

    (child, values), here = cores.both(first, os.getpid)
    assert here == os.getpid() and child != os.getpid()
    assert np.array_equal(values, np.linalg.eigvalsh(matrix + matrix.T))


def test_an_error_in_the_child_is_raised_in_the_parent_as_it_was():
    _two_cores_or_skip()

    def fails():
        raise InvalidInputError("the source mesh has no faces")

    with pytest.raises(InvalidInputError, match="the source mesh has no faces"):
        cores.both(fails, lambda: 1)


def test_a_child_that_dies_is_one_clear_error():
    _two_cores_or_skip()
    with pytest.raises(RuntimeError, match="worker process died"):
        cores.both(lambda: os._exit(3), lambda: 1)


def test_a_result_never_asked_for_stops_its_child_and_counts_no_core():
    _two_cores_or_skip()
    with threadpool_limits(limits=2, user_api="blas"):
        with cores.started(lambda: time.sleep(60)) as later:
            assert later.forked
            assert cores.allowed() == 1  # the child holds the second core
            child = later._child
        assert cores.allowed() == 2
    assert child.exitcode is not None  # killed on leaving the block, not after a minute
    assert cores._children == 0


def test_without_a_fork_a_result_never_asked_for_is_never_computed():
    calls = []
    with threadpool_limits(limits=1, user_api="blas"):
        with cores.started(lambda: calls.append(1)) as later:
            assert not later.forked
    assert calls == []
