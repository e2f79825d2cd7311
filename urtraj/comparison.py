"""Compare a trajectory file with a recording file: the library behind ``urtraj compare``.

:func:`compare_files` reads a trajectory CSV (with its sidecar) and an MCAP recording and
returns :func:`drivers.analysis.compare.compare`'s result plus what the recording is;
:func:`compare_recording` also applies :class:`drivers.analysis.compare.Thresholds` and writes
the JSON. The demo uses both. Every problem with a file is a :class:`UserError` (exit 2).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import UserError

if TYPE_CHECKING:
    from drivers.analysis.compare import Thresholds

LOOSENED_BY = {
    "incomplete": "--allow-incomplete compares what it holds",
    "missing": "--max-missing N allows N",
    "extra": "--max-extra N allows N",
    "extra_distance": "--max-extra-distance-rad sets the limit",
    "joint_error": "--max-joint-error-rad sets the limit",
    "period": "--max-period-p99-error-s sets the limit",
}
"""The flag that loosens each check of :meth:`drivers.analysis.compare.Thresholds.failed_checks`."""


def compare_files(trajectory: str, recording: str, *, window_ns: tuple[int, int] | None = None,
                  report: str | None = None, title: str = "") -> dict[str, Any]:  # fmt: skip
    """The comparison of a trajectory CSV and a recording (optionally a time window of it).

    Adds ``recording_complete``, ``recording_damage`` (in words, "" when complete),
    ``recording_bytes`` and ``recording_readable_bytes`` to
    :func:`drivers.analysis.compare.compare`'s result. Raises :class:`UserError` (exit 2) when the
    recording cannot be read.
    """
    from drivers.analysis.compare import compare, load_run
    from drivers.errors import DriverError
    from drivers.wire.errors import WireError
    from planner.errors import PlannerError
    from planner.robot import get_robot

    from .trajectory_files import load_trajectory

    loaded = load_trajectory(trajectory, None)
    traj, robot, sidecar = loaded.trajectory, loaded.robot, loaded.metadata
    try:
        run = load_run(recording, window_ns)
    except (OSError, DriverError, WireError) as exc:
        reason = str(exc)
        if reason.startswith(f"{recording}: "):
            reason = reason[len(recording) + 2 :]
        raise UserError(f"cannot read recording {recording}: {reason}") from None
    meta_robot = run["metadata"].get("urtraj.recording", {}).get("robot")
    if meta_robot:
        try:
            recorded = get_robot(str(meta_robot))
        except PlannerError:
            raise UserError(
                f"{recording}: unknown robot model {meta_robot!r} in its metadata"
            ) from None
        if sidecar and recorded.name != robot.name:
            raise UserError(f"{recording}: recorded on a {recorded.name}, but {trajectory} was "
                            f"planned for a {robot.name}")  # fmt: skip
        robot = recorded
    result = compare(traj.q_rad, run["commands"], robot, traj.sample_period_s,
                     actual=run["actual"], modbus=run["modbus"],
                     holds_ns=run["holds"], overwritten=run["overwritten"])  # fmt: skip
    result.update(recording_complete=run["complete"], recording_damage=run["damage"],
                  recording_bytes=run["file_bytes"],
                  recording_readable_bytes=run["readable_bytes"])  # fmt: skip
    if report:
        from drivers.analysis.compare_report import write_report

        paths = write_report(report, traj.t_s, traj.q_rad, run, title or Path(recording).stem)
        result["figures"] = [str(p) for p in paths]
    return result


@dataclass(frozen=True)
class ComparisonOutcome:
    """A comparison and the checks it failed.

    Attributes:
        result: the comparison (JSON-ready), ``threshold_failures`` included.
        failed: (check, line) per failed check; the check names a :data:`LOOSENED_BY` key.
    """

    result: dict[str, Any]
    failed: list[tuple[str, str]]

    @property
    def passed(self) -> bool:
        return not self.failed

    def failure_lines(self) -> list[str]:
        """One line per failed check, naming the flag that loosens it."""
        return [
            line + (f" ({LOOSENED_BY[check]})" if check in LOOSENED_BY else "")
            for check, line in self.failed
        ]


def compare_recording(trajectory: str, recording: str, thresholds: Thresholds, *,
                      json_path: str | None = None,
                      report: str | None = None) -> ComparisonOutcome:  # fmt: skip
    """Compare, check ``thresholds``, write the JSON to ``json_path`` (atomically) if given."""
    path = Path(recording)
    if not path.exists():
        raise UserError(f"no such recording: {recording}")
    if not path.is_file():
        raise UserError(f"recording {recording} is not a file")
    result = compare_files(trajectory, recording, report=report)
    checks = thresholds.failed_checks(result)
    result["threshold_failures"] = [line for _, line in checks]
    if json_path:
        from .files import atomic_write_text

        atomic_write_text(json_path, json.dumps(result, indent=2) + "\n")
    return ComparisonOutcome(result, checks)
