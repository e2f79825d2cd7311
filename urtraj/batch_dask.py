"""A batch of plans on an existing Dask cluster (``urtraj plan ... --dask ADDRESS``).

Needs the ``distributed`` package (``pip install 'urtraj[dask]'``), imported only here, and
urtraj of the same version on every worker: a task is :func:`urtraj.batch_job.plan_job` of one
:class:`~urtraj.batch_job.BatchJob` (the loaded scenario travels with it) and returns the text of
the plan's files, so the workers need no access to the scenario files or the output folder.

A scheduler that does not answer within the timeout is exit 4 (the controller / connection
class of :mod:`urtraj.errors`), one line naming the address; an address that is no address is
exit 2. A worker lost during a plan (``KilledWorker``) or a connection lost to the scheduler
fails that scenario with exit 4; the others go on. Ctrl-C cancels the cluster's tasks.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from .errors import EXIT_BAD_INPUT, EXIT_CONTROLLER, UserError

if TYPE_CHECKING:
    from .batch_job import BatchJob, BatchRow


def connect(address: str, timeout_s: float) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``.

    Raises:
        UserError: ``distributed`` missing or a malformed address (exit 2), no answer within
        ``timeout_s`` s (exit 4).
    """
    try:
        from distributed import Client
        from distributed.comm.addressing import get_address_host_port
    except ImportError:
        raise UserError(
            "--dask needs the distributed package: pip install 'urtraj[dask]'"
        ) from None
    try:  # checked first: a Client refusing its address leaves a half-made object behind
        get_address_host_port(address)
    except ValueError as exc:
        raise UserError(f"--dask {address!r} is no scheduler address (tcp://HOST:PORT): {exc}",
                        EXIT_BAD_INPUT) from None  # fmt: skip
    try:
        return Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        raise UserError(f"cannot reach the Dask scheduler at {address} within {timeout_s:g} s: "
                        f"{message}", EXIT_CONTROLLER) from None  # fmt: skip


def run_on_dask(jobs: Sequence[BatchJob], client: Any,
                done: Callable[[BatchRow, BaseException | None], None]) -> None:  # fmt: skip
    """Plan ``jobs`` on the cluster of ``client`` (:func:`connect`); ``done(row, bug)`` as each
    one ends."""
    from distributed import as_completed
    from distributed.client import FutureCancelledError
    from distributed.comm.core import CommClosedError
    from distributed.scheduler import KilledWorker

    from .batch_job import BatchRow, bug_row, plan_job

    batch = uuid.uuid4().hex  # keys unique on the cluster, whoever else plans there
    futures: dict[Any, BatchJob] = {}
    try:
        futures = {
            client.submit(plan_job, job, pure=False,
                          key=f"urtraj-plan-{job.index}-{job.name}-{batch}"): job
            for job in jobs
        }  # fmt: skip
        try:
            for fut in as_completed(futures, loop=client.loop):
                job = futures.pop(fut)
                try:
                    row = fut.result()
                except (KilledWorker, CommClosedError, FutureCancelledError, OSError) as exc:
                    message = f"the cluster lost the plan: {type(exc).__name__}: {exc}"
                    done(BatchRow(job.index, job.name, job.spec, EXIT_CONTROLLER,
                                  " ".join(message.split())), None)  # fmt: skip
                except Exception as exc:  # a bug in the plan: recorded, raised at the end
                    done(bug_row(job, exc), exc)
                else:
                    done(row, None)
                finally:
                    fut.release()  # the cluster lets the plan's text go
        except KeyboardInterrupt:
            client.cancel(list(futures), force=True)
            raise
    finally:
        for fut in futures:
            fut.release()
