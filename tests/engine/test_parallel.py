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
    with pytest.raises(RuntimeError, match="(?s)job 3 failed.*ValueError: bad job"):
        parallel.fork_map(_fails, 8, 2)
    assert not multiprocessing.active_children()


PARENT = os.getpid()


def _dies(i):
    if i == 2 and os.getpid() != PARENT:
        os._exit(7)  # a worker killed (out of memory), not the job's own error
    time.sleep(0.01)
    return i * i


def test_a_dead_worker_s_jobs_run_here():
    out = parallel.fork_map(_dies, 6, 2)
    assert out == [i * i for i in range(6)]
    assert not multiprocessing.active_children()


def test_workers_end_when_the_parent_is_killed():
    """The children close their copies of the parent's pipe ends: killed, the parent takes
    its workers with it when their jobs end (they were left blocked in recv, adopted by
    init, before)."""
    import signal
    import subprocess
    import sys

    code = ("import sys, time; sys.path.insert(0, %r)\n"
            "from freecad_pcs.engine import parallel\n"
            "def job(i):\n"
            "    time.sleep(2)\n"
            "parallel.fork_map(job, 4, 2)\n") % os.path.dirname(os.path.dirname(
                os.path.dirname(os.path.abspath(__file__))))
    proc = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.time() + 20
        kids = []
        while time.time() < deadline and len(kids) < 2:
            time.sleep(0.2)
            kids = _children(proc.pid)
        assert len(kids) == 2
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(5)
        deadline = time.time() + 10
        while time.time() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.2)
        assert not any(_alive(k) for k in kids)
    finally:
        if proc.poll() is None:
            proc.kill()


def _children(pid):
    out = []
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as fh:
                    if int(fh.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(name))
            except (OSError, ValueError, IndexError):
                pass
    return out


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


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


def _ahead():
    return os.getpid(), STATE["base"] + np.arange(5)


def _ahead_fails():
    raise ValueError("bad work")


def _ahead_dies():
    os._exit(3)


def test_work_ahead_runs_in_a_child_and_comes_back():
    STATE["base"] = 2.0
    later = parallel.Later(_ahead)
    pid, arr = later.result()
    assert pid != os.getpid()
    np.testing.assert_array_equal(arr, 2.0 + np.arange(5))
    assert not multiprocessing.active_children()
    assert later.result() is None  # taken once


def test_work_ahead_that_fails_dies_or_is_cancelled_gives_none():
    for fn in (_ahead_fails, _ahead_dies):
        assert parallel.Later(fn).result() is None
        assert not multiprocessing.active_children()
    slow = parallel.Later(lambda: time.sleep(30))
    began = time.perf_counter()
    assert slow.result(cancel=lambda: True) is None
    assert time.perf_counter() - began < 5
    assert not multiprocessing.active_children()
    unread = parallel.Later(lambda: time.sleep(30))
    unread.discard()
    assert not multiprocessing.active_children()
