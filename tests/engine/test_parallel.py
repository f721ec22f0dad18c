"""parallel.fork_map: the same results as a loop, in order; errors, dead workers and Cancel."""

import multiprocessing
import os
import time

import numpy as np
import pytest

from freecad_pcs.engine import parallel
from freecad_pcs.engine.types import Cancelled

#: Inherited by the forked workers (set before fork_map, as compose does).
STATE = {}


def _job(i):
    # uneven work so the jobs finish out of order; the result depends on i and STATE only
    time.sleep(0.002 * ((7 * i) % 5))
    return i, os.getpid(), STATE["base"] + np.arange(i)


def test_results_come_back_in_order_from_two_processes():
    STATE["base"] = 10.0
    seen = []
    out = parallel.fork_map(_job, 23, 2, progress=lambda d, n: seen.append((d, n)))
    assert [o[0] for o in out] == list(range(23))
    for i, _, arr in out:
        np.testing.assert_array_equal(arr, 10.0 + np.arange(i))
    pids = {o[1] for o in out}
    assert len(pids) == 2 and os.getpid() not in pids  # both workers worked, not the parent
    assert seen[-1] == (23, 23) and [d for d, _ in seen] == list(range(1, 24))
    assert not multiprocessing.active_children()


def test_one_worker_runs_here():
    STATE["base"] = 0.0
    out = parallel.fork_map(_job, 4, 1)
    assert {o[1] for o in out} == {os.getpid()}


def _fails(i):
    if i == 3:
        raise ValueError("bad job")
    return i


def test_a_failing_job_raises_with_its_number():
    with pytest.raises(RuntimeError, match="job 3 failed.*ValueError: bad job"):
        parallel.fork_map(_fails, 8, 2)
    assert not multiprocessing.active_children()


def _dies(i):
    if i == 2:
        os._exit(7)
    time.sleep(0.01)
    return i


def test_a_dead_worker_raises_instead_of_hanging():
    with pytest.raises(RuntimeError, match="died on job 2"):
        parallel.fork_map(_dies, 6, 2)
    assert not multiprocessing.active_children()


def _slow(i):
    time.sleep(5.0)
    return i


def test_cancel_ends_the_workers():
    t = time.perf_counter()
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(Cancelled):
        parallel.fork_map(_slow, 4, 2, cancel=cancel)
    assert time.perf_counter() - t < 4.0
    assert not multiprocessing.active_children()
