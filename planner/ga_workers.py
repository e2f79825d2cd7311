"""Forked worker processes sharing the GA's joint stage (issue 13, the GA part's last lever).

A GA generation's distinct individuals that pass the Cartesian stage go through the IK and
the joint rates (:func:`planner.optimize.ga_verdicts`), ~3/4 of the GA's time. On a machine
where this process may use two cores, :class:`ForkedShares` hands a contiguous share of them
to a worker forked once per GA run and evaluates the other share itself, in parallel.

Deterministic: the joint stage is elementwise over samples (and each path's maxima over its own
samples), so an individual's least duration is the same floats whichever share and whatever
batch it is evaluated in: the verdicts, the history and the result are bit-identical for any
worker count (tested). The parent keeps everything else (the spline, the Cartesian stage, the
selection), so only sample arrays and the shares' durations cross the pipe.

The number of processes: ``GeneticSettings.workers`` or :data:`ENV_WORKERS`
(``URTRAJ_GA_WORKERS=2``), at most 2 and never more than the cores this process may run on
(the affinity mask and ``os.cpu_count()``): one core means no fork. By default the GA runs in
one process: on this 2-core machine a worker made a whole paper run slower, under load (wall
1.54 s against 0.94 s) and nearly idle (1.05 s against 0.83 s): a share of ~16 individuals
costs ~70 % of the whole generation in numpy's per-call overhead, and the parent waits for
the worker each generation (README, "Planning at scale"). Only ``fork`` is used (a fresh
interpreter would cost more than a GA run); where it is not available the GA runs in one
process.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import PlannerError

FloatArray = NDArray[np.float64]

#: Environment variable with the number of processes of a GA run's joint stage (1, the
#: default: none forked).
ENV_WORKERS = "URTRAJ_GA_WORKERS"
#: Most processes used (the parent included): the share of a generation (~32 individuals) a
#: third process would get costs more in per-call overhead than it saves.
MAX_PROCESSES = 2
#: Shares of fewer individuals are evaluated in the parent alone.
MIN_SHARE = 4
#: Seconds to wait for a worker to finish after it was told to stop.
JOIN_TIMEOUT_S = 2.0


def available_cores() -> int:
    """Cores this process may run on: the affinity mask's, at most ``os.cpu_count()``."""
    count = os.cpu_count() or 1
    if hasattr(os, "sched_getaffinity"):
        count = min(count, len(os.sched_getaffinity(0)))
    return max(1, count)


def process_count(requested: int | None = None) -> int:
    """Processes for a GA run's joint stage: ``requested`` (>= 1), else :data:`ENV_WORKERS`,
    else 1; at most :data:`MAX_PROCESSES` and :func:`available_cores`, and 1 without
    ``fork``. Raises :class:`PlannerError` for an
    environment value that is not an integer >= 1."""
    if requested is None:
        text = os.environ.get(ENV_WORKERS, "").strip()
        if text:
            try:
                requested = int(text)
            except ValueError:
                requested = 0
            if requested < 1:
                raise PlannerError(
                    f"{ENV_WORKERS}={text!r}: expected a number of processes >= 1 (1 turns the "
                    "GA's worker processes off)"
                )
        else:
            requested = 1
    if requested <= 1 or not _can_fork():
        return 1
    return min(requested, MAX_PROCESSES, available_cores())


def _can_fork() -> bool:
    if not sys.platform.startswith("linux"):  # (fork after numpy's threads: Linux only)
        return False
    import multiprocessing

    return "fork" in multiprocessing.get_all_start_methods()


class ForkedShares:
    """``fn(*arrays)`` of a batch (the arrays' first axis) in contiguous shares, the first in
    this process and one in each of ``processes - 1`` workers forked now (they inherit
    ``fn``); ``fn`` returns one value per batch entry, (share,) arrays.

    Use as a context manager (the workers stop at its end) or call :meth:`close`."""

    def __init__(self, fn: Callable[..., FloatArray], processes: int) -> None:
        import multiprocessing

        self._fn = fn
        self._conns: list[Any] = []
        self._procs: list[Any] = []
        context = multiprocessing.get_context("fork")
        sys.stdout.flush()  # (a forked child must not write the parent's buffers again)
        sys.stderr.flush()
        try:
            for _ in range(processes - 1):
                mine, theirs = context.Pipe()
                proc = context.Process(target=_serve, args=(fn, theirs, mine), daemon=True)
                proc.start()
                theirs.close()
                self._conns.append(mine)
                self._procs.append(proc)
        except BaseException:
            self.close()
            raise

    @property
    def processes(self) -> int:
        """Processes sharing a batch, this one included."""
        return len(self._conns) + 1

    def __call__(self, *arrays: FloatArray) -> FloatArray:
        n = arrays[0].shape[0]
        k = self.processes
        if k == 1 or n < k * MIN_SHARE:
            return self._fn(*arrays)
        bounds = [n * i // k for i in range(k + 1)]
        for conn, lo, hi in zip(self._conns, bounds[1:-1], bounds[2:], strict=True):
            conn.send(tuple(a[lo:hi] for a in arrays))
        parts = [self._fn(*(a[: bounds[1]] for a in arrays))]
        for conn in self._conns:
            status, value = conn.recv()
            if status != "ok":
                raise value
            parts.append(value)
        return np.concatenate(parts)

    def close(self) -> None:
        """Stop the workers (idempotent)."""
        for conn in self._conns:
            try:
                conn.send(None)
                conn.close()
            except OSError:  # (a worker that died: nothing to tell it)
                pass
        for proc in self._procs:
            proc.join(JOIN_TIMEOUT_S)
            if proc.is_alive():
                proc.terminate()
                proc.join(JOIN_TIMEOUT_S)
        self._conns, self._procs = [], []

    def __enter__(self) -> ForkedShares:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _serve(fn: Callable[..., FloatArray], conn: Any, parents_end: Any) -> None:
    """A worker's loop: ``fn`` of every share received until ``None`` or the parent's end."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # (the parent handles Ctrl-C and stops us)
    parents_end.close()
    while True:
        try:
            message: Sequence[FloatArray] | None = conn.recv()
        except EOFError:
            return
        if message is None:
            return
        try:
            conn.send(("ok", fn(*message)))
        except Exception as exc:  # handed to the parent, which raises it
            try:
                conn.send(("error", exc))
            except Exception:  # (an exception that does not pickle)
                conn.send(("error", PlannerError(f"GA worker: {exc!r}")))
