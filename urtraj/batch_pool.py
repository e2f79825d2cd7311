"""The process pool of ``urtraj plan ... --out-dir DIR --jobs N`` (:mod:`urtraj.batch`).

Workers start from a forkserver that imported the planner once (POSIX) or are spawned
(elsewhere), never forked from this process (it may run threads). Ctrl-C: a worker takes SIGINT
only while it plans (an idle or starting worker ignores it, so no traceback and no broken pool);
on an interrupt this process sets the batch's cancel event (a queued job is then skipped),
sends SIGINT to every worker (a terminal's Ctrl-C has reached them already, a SIGINT to this
process alone has not) and waits for the pool to wind down.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future
from contextlib import contextmanager, nullcontext
from typing import Any

from .batch_job import BatchJob, BatchRow, bug_row, plan_job, sigint_deferred

#: set while a pool worker plans, so that SIGINT stops a plan and never an idle worker
_PLANNING = False
#: the batch's cancel event in a pool worker (set by the parent on Ctrl-C)
_CANCELLED: Any = None


def _worker_init(pids: Any, cancelled: Any) -> None:
    """Initializer of a pool worker (started with SIGINT ignored, see :func:`_sigint_ignored`):
    report its pid, take SIGINT only while planning, skip every job once cancelled."""
    global _CANCELLED
    _CANCELLED = cancelled
    signal.signal(signal.SIGINT, _worker_sigint)
    pids.put(os.getpid())


def _worker_sigint(signum: int, frame: Any) -> None:
    if _PLANNING:
        raise KeyboardInterrupt


def _pool_plan_job(job: BatchJob) -> BatchRow:
    global _PLANNING
    _PLANNING = True
    try:
        if _CANCELLED is not None and _CANCELLED.is_set():
            raise KeyboardInterrupt  # queued before the interrupt: not started
        return plan_job(job)
    finally:
        _PLANNING = False


def _start_method() -> str:
    """``forkserver`` where there is one (POSIX): a clean process that has imported the
    planner once forks every worker, instead of each worker importing it again (about 1 s of
    CPU each); else ``spawn``. Never ``fork``: this process may run threads. Either way a job
    travels pickled, so the workers depend on nothing this process did after it started."""
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    return "forkserver" if "forkserver" in methods else "spawn"


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while a pool process is started (a fork and an exec: about a
    millisecond): it inherits that, so a Ctrl-C never hits a worker in its start-up (a
    traceback and a broken pool); :func:`_worker_init` then takes SIGINT over. (A blocked
    SIGINT would not be lost, but the mask is not inherited; a Ctrl-C in that millisecond is.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def run_in_pool(jobs: Sequence[BatchJob], workers: int,
                done: Callable[[BatchRow, BaseException | None], None]) -> None:  # fmt: skip
    """Plan ``jobs`` in a pool of ``workers`` processes; ``done(row, bug)`` as each ends.

    Raises:
        KeyboardInterrupt: interrupted, once the pool has stopped.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context(_start_method())
    forkserver = ctx.get_start_method() == "forkserver"
    if forkserver:  # its workers start with these imported
        ctx.set_forkserver_preload(["urtraj.batch_pool", "planner.plan"])
    pids, cancelled = ctx.SimpleQueue(), ctx.Event()
    pool = ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx,
                               initializer=_worker_init, initargs=(pids, cancelled))  # fmt: skip
    futures: dict[Future[BatchRow], BatchJob] = {}
    with pool:
        try:
            # a Ctrl-C never cuts a worker's start in two (the pool would not know a worker
            # the forkserver makes): it is raised once every worker is started
            with sigint_deferred():
                if forkserver:  # it, and every worker it forks, start with SIGINT ignored
                    from multiprocessing import forkserver as server

                    with _sigint_ignored():
                        server.ensure_running()
                for job in jobs:  # a spawned worker is started by one of the first submits
                    with nullcontext() if forkserver else _sigint_ignored():
                        futures[pool.submit(_pool_plan_job, job)] = job
            for fut in as_completed(futures):
                job = futures.pop(fut)  # the plan's text is let go once written
                failure = fut.exception()
                if isinstance(failure, KeyboardInterrupt):
                    raise KeyboardInterrupt
                done(fut.result() if failure is None else bug_row(job, failure), failure)
        except KeyboardInterrupt:
            cancelled.set()  # first: a worker that starts a job from now on skips it
            for fut in futures:
                fut.cancel()
            while not pids.empty():  # stop the running plans (a terminal's Ctrl-C has already)
                try:
                    os.kill(pids.get(), signal.SIGINT)
                except ProcessLookupError:
                    pass
            raise
