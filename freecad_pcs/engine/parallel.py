"""Independent jobs over forked worker processes, handed out one at a time.

:func:`fork_map` runs ``fn(i)`` for ``i`` in ``range(n)`` in ``workers`` processes made by
``fork``: the children inherit everything the parent set up (a mesh, its slicing index, the
module globals ``fn`` reads), so only the job numbers go out and only the results come back
(pickled). Jobs are handed out one at a time as workers get free, so a few long jobs do not
leave a core idle behind a static split. The results come back in job order, the same as
``[fn(i) for i in range(n)]``: a job must depend on its number and the inherited state only.

Used by the compose stage for its jobs (each body's directions and set candidates, the
selected features' loops); the sections stage splits its seeds statically
(:func:`freecad_pcs.engine.sections._sections_forked`), since there every job costs the same.
Without ``fork`` (or with one worker, or one job) the jobs run here, in order. ``fn`` may be a
closure or a ``functools.partial``: the workers inherit it, nothing is pickled but job numbers
and results.
"""

from __future__ import annotations

import logging
import multiprocessing
import traceback
import warnings
from multiprocessing.connection import wait

log = logging.getLogger(__name__)

#: How often (s) the parent looks at ``cancel`` and at its workers while it waits.
POLL = 0.05


def can_fork() -> bool:
    return "fork" in multiprocessing.get_all_start_methods()


def _worker(conn, fn, inherited) -> None:
    """In a forked child: run the jobs the parent sends until it sends None.

    ``inherited``: the parent's ends of the pipes, which the fork copied; closed first, so
    that the parent's death (an OOM kill) reaches ``recv`` as EOF and the child ends too."""
    for other in inherited:
        try:
            other.close()
        except OSError:
            pass
    try:
        while True:
            i = conn.recv()
            if i is None:
                return
            try:
                conn.send(("ok", i, fn(i)))
            except BaseException:  # noqa: BLE001 - reported to the parent, which raises
                conn.send(("error", i, traceback.format_exc(limit=8)))
                return
    except (EOFError, OSError):
        return  # the parent went away
    finally:
        conn.close()


def fork_map(fn, n: int, workers: int, cancel=None, progress=None) -> list:
    """``[fn(i) for i in range(n)]``, over up to ``workers`` forked processes.

    ``cancel()`` (optional) is checked while waiting: when it returns True the workers are
    ended and :class:`~freecad_pcs.engine.types.Cancelled` is raised. ``progress(done, n)``
    (optional) after each job. A job that raises in a worker raises RuntimeError here (naming
    the job, with the worker's traceback; run here, its own exception); the other workers are
    ended. A worker that dies (killed: out of memory) is not an error of the jobs: the workers
    are ended and the jobs not done yet run here, one after the other.
    """
    from freecad_pcs.engine.types import Cancelled

    workers = int(max(1, min(workers, n)))
    if workers == 1 or not can_fork():
        return _here(fn, range(n), {}, n, cancel, progress)
    ctx = multiprocessing.get_context("fork")
    procs, conns = [], []
    results: dict = {}
    try:
        with warnings.catch_warnings():
            # Python 3.12+ warns on fork in a process with threads (BLAS); the children only
            # run numpy on their copies and send their results back
            warnings.simplefilter("ignore", DeprecationWarning)
            for _ in range(workers):
                parent, child = ctx.Pipe(duplex=True)
                proc = ctx.Process(target=_worker, args=(child, fn, conns + [parent]),
                                   daemon=True)
                proc.start()
                child.close()
                procs.append(proc)
                conns.append(parent)
        nxt = 0
        busy: dict = {}  # conn -> (proc, job)
        for proc, conn in zip(procs, conns):
            conn.send(nxt)
            busy[conn] = (proc, nxt)
            nxt += 1
            if nxt >= n:
                break
        died = None
        while busy and died is None:
            if cancel is not None and cancel():
                raise Cancelled("cancelled")
            ready = wait(list(busy), timeout=POLL)
            if not ready:
                for conn, (proc, job) in busy.items():
                    if not proc.is_alive() and not conn.poll(0):
                        died = (job, proc.exitcode)
                continue
            for conn in ready:
                proc, job = busy.pop(conn)
                try:
                    status, i, payload = conn.recv()
                except EOFError:
                    died = (job, proc.exitcode)
                    break
                if status != "ok":
                    raise RuntimeError(f"job {i} failed in a worker: {payload}")
                results[i] = payload
                if progress is not None:
                    progress(len(results), n)
                if nxt < n:
                    conn.send(nxt)
                    busy[conn] = (proc, nxt)
                    nxt += 1
    finally:
        for conn in conns:
            try:
                conn.send(None)
            except (OSError, ValueError):
                pass
            conn.close()
        for proc in procs:
            proc.join(0.5)
            if proc.is_alive():
                proc.terminate()
                proc.join(1.0)
    if died is not None:
        log.warning("a worker died on job %d (exit %s); the remaining jobs run here",
                    died[0], died[1])
        _here(fn, [i for i in range(n) if i not in results], results, n, cancel, progress)
    return [results[i] for i in range(n)]


def _here(fn, jobs, results: dict, n: int, cancel, progress) -> list:
    """Run ``jobs`` in this process into ``results``; return every result in job order."""
    from freecad_pcs.engine.types import Cancelled

    for i in jobs:
        if cancel is not None and cancel():
            raise Cancelled("cancelled")
        results[i] = fn(i)
        if progress is not None:
            progress(len(results), n)
    return [results[i] for i in range(n)]


class Later:
    """``fn()`` computed in a forked child while the caller goes on; :meth:`result` waits.

    For work that a later stage needs and that depends on nothing the stages between compute:
    on two cores the child uses the core a serial stage leaves idle. Without ``fork`` nothing
    is started and :meth:`result` gives None, as it does when the child failed or died (the
    caller then does the work itself); :meth:`discard` ends the child unread.
    """

    def __init__(self, fn):
        self._proc = None
        self._conn = None
        if not can_fork():
            return
        ctx = multiprocessing.get_context("fork")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)  # fork with BLAS threads
                parent, child = ctx.Pipe(duplex=False)
                self._proc = ctx.Process(target=_later_child, args=(child, fn, parent),
                                         daemon=True)
                self._proc.start()
            child.close()
            self._conn = parent
        except OSError as exc:
            log.info("could not fork for work ahead: %s", exc)
            self._proc = None

    def result(self, cancel=None):
        """The child's ``fn()``, or None (no child, it raised or died; cancelled)."""
        if self._proc is None:
            return None
        try:
            while not self._conn.poll(POLL):
                if cancel is not None and cancel():
                    return None
                if not self._proc.is_alive() and not self._conn.poll(0):
                    log.warning("the work ahead died (exit %s)", self._proc.exitcode)
                    return None
            status, payload = self._conn.recv()
        except (EOFError, OSError):
            return None
        finally:
            self.discard()
        if status != "ok":
            log.warning("the work ahead failed: %s", payload)
            return None
        return payload

    def discard(self) -> None:
        if self._proc is None:
            return
        proc, self._proc = self._proc, None
        try:
            self._conn.close()
        except OSError:
            pass
        proc.join(0.2)
        if proc.is_alive():
            proc.terminate()
            proc.join(1.0)


def _later_child(conn, fn, inherited) -> None:
    try:
        inherited.close()
    except OSError:
        pass
    try:
        try:
            out = ("ok", fn())
        except BaseException:  # noqa: BLE001 - reported to the parent, which goes without
            out = ("error", traceback.format_exc(limit=8))
        conn.send(out)
    except (OSError, ValueError):
        pass  # the parent went away
    finally:
        conn.close()
