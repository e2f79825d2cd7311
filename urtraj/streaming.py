"""Run a trajectory file on a controller: the library behind ``urtraj stream``.

:func:`stream_file` loads the CSV with its sidecar (:mod:`urtraj.trajectory_files`), runs it
with :func:`drivers.stream.runner.run_trajectory` and turns every failure into a
:class:`UserError` with the command line's exit code: 2 bad input (also a ``program`` too large
for a controller), 3 refused by the limit
check or a period mismatch, 4 controller not ready / connection lost / protective stop /
deviation, 130 interrupted (after the robot was commanded to stop).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import EXIT_CONTROLLER, EXIT_INTERRUPTED, EXIT_REFUSED, UserError

if TYPE_CHECKING:
    from collections.abc import Callable

    from drivers.stream.settings import StreamSettings
    from drivers.stream.stream_run import RunResult


def stream_file(trajectory: str, host: str, *, way: str, controller: str | None,
                settings: StreamSettings, force: bool = False, record: Path | None = None,
                modbus_port: int | None = None, rt_priority: int = 0,
                progress: Callable[[str, int, int], None] | None = None,
                calibration: str | Path | None = None) -> RunResult:  # fmt: skip
    """Run ``trajectory`` (CSV path) on ``host`` one ``way``; see the module docstring.

    ``controller`` None: the sidecar's robot's generation (cb3 for a bare CSV).
    ``progress(phase, done, total)`` is called from a watcher thread, if given.
    ``calibration``: the arm's calibration file; a trajectory planned for another table is
    refused (exit 3) unless ``force``, and so is one for another model or calibrated table
    than the robot at ``host`` reports (:func:`drivers.stream.cell.check_arm`, after the limit
    re-check and before anything moves; exit 4 when that cannot be read). The TCP and payload
    the sidecar records are set on the controller before the run moves.
    """
    from drivers.errors import DriverError
    from drivers.stream.preflight import ControllerNotReady, PreflightError
    from drivers.stream.primary_client import PrimaryClientError
    from drivers.stream.runner import RunOptions, run_trajectory
    from drivers.stream.stream_run import StreamAborted
    from drivers.wire.errors import WireError
    from planner.errors import InfeasibleTrajectoryError
    from urscript.errors import ProgramTooLargeError

    from .trajectory_files import (
        FORCE_WARNING,
        cell_of,
        check_calibration_matches,
        identity_unreadable,
        load_trajectory,
    )

    loaded = load_trajectory(trajectory, controller)
    if force:
        print(f"urtraj: warning: {FORCE_WARNING}", file=sys.stderr)
    elif calibration is not None:
        check_calibration_matches(loaded, calibration)
    try:
        options = RunOptions(
            way=way, controller=controller or loaded.controller, settings=settings,
            force=force, record=record, modbus_port=modbus_port, rt_priority=rt_priority,
            progress=progress,
            metadata={"scenario": loaded.metadata.get("scenario", ""), "trajectory": trajectory},
            cell=cell_of(loaded),
        )  # fmt: skip
    except ValueError as exc:
        raise UserError(str(exc)) from None
    suffix = f" (recording: {record})" if record else ""
    try:
        return run_trajectory(host, loaded.trajectory, loaded.robot, loaded.limits, options)
    except ProgramTooLargeError as exc:  # refused before connecting: nothing was sent
        raise UserError(str(exc)) from None
    except StreamAborted as exc:
        code = EXIT_INTERRUPTED if exc.reason == "interrupted" else EXIT_CONTROLLER
        raise UserError(str(exc) + suffix, code) from None
    except ControllerNotReady as exc:
        raise UserError(str(exc), EXIT_CONTROLLER) from None
    except (PreflightError, InfeasibleTrajectoryError) as exc:
        raise UserError(str(exc), EXIT_REFUSED) from None
    except PrimaryClientError as exc:
        raise identity_unreadable(host, exc) from None
    except (DriverError, WireError) as exc:
        raise UserError(str(exc) + suffix, EXIT_CONTROLLER) from None
