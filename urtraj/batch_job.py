"""One scenario of a batch (:mod:`urtraj.batch`): the job that travels to a worker, how it is
planned, and the row that comes back; shared by the local, pool and Dask runners.

A :class:`BatchJob` carries the loaded :class:`~planner.scenario.Scenario` and a
:class:`BatchRow` carries the text of the plan's files, so a worker (a pool process, a Dask
worker) needs neither the scenario files nor the output folder.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from .errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK, EXIT_REFUSED, UserError

if TYPE_CHECKING:
    from planner.plan import PlanOptions
    from planner.scenario import Scenario

#: the table's status word of an exit code
STATUS = {EXIT_OK: "ok", EXIT_BAD_INPUT: "bad input", EXIT_REFUSED: "refused", 4: "connection",
          EXIT_INTERRUPTED: "interrupted"}  # fmt: skip


@dataclass(frozen=True)
class BatchJob:
    """One scenario of a batch, ready to plan anywhere (picklable, no file access needed).

    Attributes:
        index: position among the scenarios, from 0. name: its output name. spec: the
        argument (file or bundled name). scenario: the loaded scenario, or None when it could
        not be loaded (then ``error`` is the code and message). load_wall_s: loading time, s.
    """

    index: int
    name: str
    spec: str
    scenario: Scenario | None
    options: PlanOptions
    allow_infeasible: bool = False
    error: tuple[int, str] | None = None
    load_wall_s: float = 0.0


@dataclass(frozen=True)
class BatchRow:
    """The outcome of one scenario: a row of the table, and the files of its plan.

    Attributes:
        total_time_s: the plan's duration T, s (None when nothing was planned). binding: the
        binding constraint and axis. evaluations: trajectory evaluations of the optimizer.
        wall_s: load and plan wall time, s. files: (file name, text) to write into the folder
        (dropped once written). written: the names of the files written.
    """

    index: int
    name: str
    spec: str
    code: int
    message: str = ""
    total_time_s: float | None = None
    binding: str = ""
    evaluations: int | None = None
    wall_s: float = math.nan
    files: tuple[tuple[str, str], ...] = field(default=(), repr=False)
    written: tuple[str, ...] = ()
    status: str = ""

    def __post_init__(self) -> None:
        if not self.status:
            object.__setattr__(self, "status", STATUS.get(self.code, f"exit {self.code}"))

    def cells(self) -> dict[str, str]:
        """The row as the table's text cells (:data:`TABLE_COLUMNS`)."""
        t = "" if self.total_time_s is None else repr(self.total_time_s)
        evals = "" if self.evaluations is None else str(self.evaluations)
        return {"name": self.name, "scenario": self.spec, "exit_code": str(self.code),
                "status": self.status, "total_time_s": t, "binding": self.binding,
                "evaluations": evals, "plan_wall_s": f"{self.wall_s:.3f}",
                "message": self.message}  # fmt: skip


def plan_job(job: BatchJob) -> BatchRow:
    """Plan one job; returns its row with the text of its files (never writes a file).

    Errors a user can cause become the row's code and message; anything else is a bug and
    propagates."""
    from .planning import PlanOutcome, plan_loaded, plan_outputs

    if job.scenario is None or job.error is not None:
        code, message = job.error or (EXIT_BAD_INPUT, "not loaded")
        return BatchRow(job.index, job.name, job.spec, code, message, wall_s=job.load_wall_s)
    t0 = time.perf_counter()
    try:
        result = plan_loaded(job.scenario, job.options)
    except UserError as exc:
        wall = job.load_wall_s + time.perf_counter() - t0
        return BatchRow(job.index, job.name, job.spec, exc.code, " ".join(str(exc).split()),
                        wall_s=wall)  # fmt: skip
    outputs = plan_outputs(result, out=f"{job.name}.csv", summary=f"{job.name}.summary.json",
                           allow_infeasible=job.allow_infeasible)  # fmt: skip
    files = tuple((str(p), t if isinstance(t, str) else "".join(t)) for p, t in outputs)
    b = result.binding
    feasible = result.feasible
    return BatchRow(
        job.index, job.name, job.spec, EXIT_OK if feasible else EXIT_REFUSED,
        "" if feasible else PlanOutcome(result, False).infeasible_line(),
        total_time_s=float(result.total_time_s), binding=f"{b.constraint} axis {b.axis + 1}",
        evaluations=int(result.evaluations), wall_s=job.load_wall_s + time.perf_counter() - t0,
        files=files, status="ok" if feasible else "infeasible",
    )  # fmt: skip


def bug_row(job: BatchJob, exc: BaseException) -> BatchRow:
    """The row of a job whose plan raised a bug (status ``error``; raised after the table)."""
    return BatchRow(job.index, job.name, job.spec, 1, f"internal error: {type(exc).__name__}: "
                    f"{exc}", status="error")  # fmt: skip


@contextmanager
def sigint_deferred() -> Iterator[None]:
    """Hold a SIGINT back (while a plan's files are put in place, while the pool's workers
    start): it raises :class:`KeyboardInterrupt` on exit instead (only the main thread can
    take signals)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if caught:
            raise KeyboardInterrupt
