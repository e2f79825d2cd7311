"""Plan many scenarios at once: the library behind ``urtraj plan A B ... --out-dir DIR``.

Every scenario is loaded here first (a scenario that cannot be loaded is a failed row, exit 2,
the others go on), then planned by :func:`plan_job`: in this process (``--jobs 1``), in a pool
of worker processes (``--jobs N``, :mod:`urtraj.batch_pool`) or on a Dask cluster (``--dask
ADDRESS``, see :mod:`urtraj.batch_dask`). A job carries the loaded
:class:`~planner.scenario.Scenario`, and a plan comes back as the text of its files, so a
worker needs neither the scenario files nor the output folder: only this process reads inputs
and writes outputs.

Outputs, for a scenario named ``NAME`` (:func:`batch_names`): ``DIR/NAME.summary.json``
always, ``DIR/NAME.csv`` and its sidecar ``DIR/NAME.meta.json`` when the plan is feasible (or
``allow_infeasible``): the same bytes ``urtraj plan SCENARIO --out NAME.csv --summary
NAME.summary.json`` writes. A plan's files are written together, atomically, with SIGINT held
off until they are in place; files of that name the plan did not produce (from an earlier run)
are removed, so the folder never shows a stale trajectory beside a new summary. When every
scenario is done, ``DIR/batch.csv`` holds the table (:data:`TABLE_COLUMNS`); it is removed at
the start, so its presence means the batch ran to its end. An interrupt (Ctrl-C) cancels what
is queued, stops the running plans and raises :class:`BatchInterrupted` (exit 130): the plans
finished before it keep their complete files, no table is written.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .batch_job import BatchJob, BatchRow, bug_row, plan_job, sigint_deferred
from .errors import EXIT_INTERRUPTED, EXIT_OK, UserError

if TYPE_CHECKING:
    from planner.plan import PlanOptions

#: the batch's table in ``DIR`` (a scenario of that name is renamed, see :func:`batch_names`)
TABLE_NAME = "batch.csv"
TABLE_COLUMNS = ("name", "scenario", "exit_code", "status", "total_time_s", "binding",
                 "evaluations", "plan_wall_s", "message")  # fmt: skip
#: the files of one plan, by suffix after its name
OUTPUT_SUFFIXES = (".csv", ".meta.json", ".summary.json")


class BatchInterrupted(UserError):
    """The batch was interrupted (exit 130); ``rows`` are the plans that were written."""

    def __init__(self, rows: list[BatchRow], total: int) -> None:
        self.rows = rows
        written = ", ".join(r.name for r in rows if r.written) or "none"
        super().__init__(f"interrupted after {len(rows)} of {total} scenarios (plans written: "
                         f"{written}); no {TABLE_NAME} written", EXIT_INTERRUPTED)  # fmt: skip


def batch_names(specs: Sequence[str]) -> list[str]:
    """Output names of the scenarios: each one's file stem (a bundled scenario: its name).

    Names that would collide (equal ignoring case, as on a case-insensitive file system, or
    equal to the table's name ``batch``) get the scenario's position, from 1, appended:
    ``a/cell.toml b/cell.toml`` -> ``cell-1``, ``cell-2``; repeated until every name is unique.
    """
    names = [Path(s).stem or f"scenario-{i + 1}" for i, s in enumerate(specs)]
    reserved = Path(TABLE_NAME).stem
    while True:  # a name clashes again only with another argument's stem: at most len rounds
        seen: dict[str, int] = {}
        for n in names:
            seen[n.casefold()] = seen.get(n.casefold(), 0) + 1
        clash = [seen[n.casefold()] > 1 or n.casefold() == reserved for n in names]
        if not any(clash):
            return names
        names = [f"{n}-{i + 1}" if c else n
                 for i, (n, c) in enumerate(zip(names, clash, strict=True))]  # fmt: skip


def check_batch_inputs(specs: Sequence[str], out_dir: str | Path) -> Path:
    """Refuse a batch that cannot run, before any work: a scenario that is neither a file nor
    a bundled name, an output folder that is a file. Returns the folder (not created yet:
    :func:`make_out_dir`).

    Raises:
        UserError: one line naming the value (exit 2).
    """
    from planner.scenario import bundled_scenarios

    bundled = bundled_scenarios()
    for i, spec in enumerate(specs):
        path = Path(spec)
        by_name = spec in bundled and path.suffix != ".toml" and "/" not in spec
        if not (path.is_file() or (by_name and not path.exists())):
            what = "is a folder" if path.is_dir() else "no such file"
            raise UserError(f"scenario {i + 1} {spec!r}: {what} and no bundled scenario of that "
                            f"name (bundled: {', '.join(bundled)})")  # fmt: skip
    folder = Path(out_dir)
    if folder.exists() and not folder.is_dir():
        raise UserError(f"--out-dir {out_dir!r} is a file, not a folder")
    return folder


def make_out_dir(folder: Path) -> None:
    """Create the output folder (and its parents) if need be.

    Raises:
        UserError: it cannot be created (exit 2), e.g. a parent is a file or read-only.
    """
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out-dir {str(folder)!r}: cannot create it: "
                        f"{exc.strerror or exc}") from None  # fmt: skip


def load_jobs(specs: Sequence[str], options: PlanOptions, *, allow_infeasible: bool = False,
              calibration: str | Path | None = None) -> list[BatchJob]:  # fmt: skip
    """The batch's jobs: every scenario loaded (one that cannot be loaded carries its error)."""
    from .planning import load_plan_scenario

    jobs = []
    for i, (spec, name) in enumerate(zip(specs, batch_names(specs), strict=True)):
        t0 = time.perf_counter()
        try:
            loaded, error = load_plan_scenario(spec, calibration), None
        except UserError as exc:
            loaded, error = None, (exc.code, " ".join(str(exc).split()))
        jobs.append(BatchJob(i, name, spec, loaded, options, allow_infeasible, error,
                             time.perf_counter() - t0))  # fmt: skip
    return jobs


# -- running the jobs ------------------------------------------------------------------------


def _run_local(jobs: Sequence[BatchJob], workers: int,
               done: Callable[[BatchRow, BaseException | None], None]) -> None:  # fmt: skip
    """Plan ``jobs`` here (``workers`` 1) or in a pool of ``workers`` processes
    (:func:`urtraj.batch_pool.run_in_pool`)."""
    if workers == 1 or len(jobs) == 1:
        for job in jobs:
            try:
                row = plan_job(job)
            except Exception as exc:  # a bug: recorded, raised once the batch is done
                done(bug_row(job, exc), exc)
            else:
                done(row, None)
        return
    from .batch_pool import run_in_pool

    run_in_pool(jobs, workers, done)


def write_row_files(folder: Path, row: BatchRow) -> BatchRow:
    """Write a row's files into ``folder`` (together, atomically) and remove the files of its
    name it did not produce; returns the row without the files' text (code 2 when they
    cannot be written), so that a batch holds one plan's text at a time."""
    from .files import atomic_write_files

    paths = {folder / name for name, _ in row.files}
    try:
        atomic_write_files([(folder / name, text) for name, text in row.files])
    except UserError as exc:
        return BatchRow(row.index, row.name, row.spec, exc.code, str(exc), wall_s=row.wall_s)
    for suffix in OUTPUT_SUFFIXES:
        stale = folder / f"{row.name}{suffix}"
        if stale not in paths:
            stale.unlink(missing_ok=True)
    return replace(row, files=(), written=tuple(name for name, _ in row.files))


def table_text(rows: Sequence[BatchRow]) -> str:
    """The batch table as CSV text (:data:`TABLE_COLUMNS`)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=TABLE_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(r.cells() for r in rows)
    return buf.getvalue()


def table_lines(rows: Sequence[BatchRow]) -> list[str]:
    """The batch table as aligned text lines (scenario, T, binding, evaluations, wall, exit)."""
    head = ("scenario", "T s", "binding", "evaluations", "wall s", "exit", "message")
    body = [(r.name, "" if r.total_time_s is None else f"{r.total_time_s:.3f}", r.binding,
             "" if r.evaluations is None else str(r.evaluations), f"{r.wall_s:.2f}",
             f"{r.code} {r.status}", r.message) for r in rows]  # fmt: skip
    widths = [max(len(line[i]) for line in [head, *body]) for i in range(len(head) - 1)]
    return ["  ".join(c.ljust(w) for c, w in zip(line, widths, strict=False)) + "  " + line[-1]
            for line in [head, *body]]  # fmt: skip


def exit_code(rows: Sequence[BatchRow]) -> int:
    """The batch's exit code: the highest of its scenarios' (0 < 2 bad input < 3 refused < 4
    connection)."""
    return max((r.code for r in rows), default=EXIT_OK)


def run_batch(jobs: Sequence[BatchJob], folder: Path, *, workers: int = 1,
              dask_client: Any = None,
              on_row: Callable[[BatchRow], None] | None = None) -> list[BatchRow]:  # fmt: skip
    """Plan ``jobs``, write each plan's files into ``folder`` as it arrives, then the table.

    ``workers``: processes planning at once (1: in this process). ``dask_client``: a
    ``distributed.Client`` (:func:`urtraj.batch_dask.connect`) to plan on its cluster instead.

    Returns the rows in the scenarios' order. Raises :class:`BatchInterrupted` on Ctrl-C, and
    after the table is written, the first bug a plan raised (its traceback kept).
    """
    (folder / TABLE_NAME).unlink(missing_ok=True)
    rows: dict[int, BatchRow] = {}
    bugs: list[BaseException] = []

    def done(row: BatchRow, bug: BaseException | None) -> None:
        with sigint_deferred():  # a plan is in the folder and in the rows, or neither
            row = write_row_files(folder, row)
            rows[row.index] = row
        if bug is not None:
            bugs.append(bug)
        if on_row is not None:
            on_row(row)

    try:
        if dask_client is not None:
            from .batch_dask import run_on_dask

            run_on_dask(jobs, dask_client, done)
        else:
            _run_local(jobs, workers, done)
    except KeyboardInterrupt:
        raise BatchInterrupted([rows[i] for i in sorted(rows)], len(jobs)) from None
    ordered = [rows[i] for i in sorted(rows)]
    from .files import atomic_write_text

    atomic_write_text(folder / TABLE_NAME, table_text(ordered))
    if bugs:
        raise bugs[0]
    return ordered
