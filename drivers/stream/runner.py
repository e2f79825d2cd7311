"""Run a trajectory one of three ways, with the Modbus cross-check and one recording per run.

:func:`run_trajectory` is what ``urtraj stream`` and ``urtraj demo`` call:

* ``servoj``: :func:`drivers.stream.servoj_stream.stream_servoj` (ur_rtde RTDEControlInterface);
* ``registers``: :func:`drivers.stream.register_stream.stream_registers` (own RTDE client);
* ``program``: the exported servoj program through
  :func:`drivers.stream.program_upload.run_program`.

Whatever happens, the run's recording is written in a ``finally`` (see
:mod:`drivers.record.run_recording`), so an abort still leaves a complete MCAP file.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivers.errors import DriverError
from drivers.record.run_recording import RunLog, now_ns, write_run_recording
from drivers.stream.cell import CellSetup, check_arm
from drivers.stream.preflight import CheckedTrajectory, JointLimits, check_run
from drivers.stream.register_stream import stream_registers
from drivers.stream.servoj_stream import stream_servoj
from drivers.stream.settings import StreamSettings
from drivers.stream.stream_run import RunResult, StreamAborted, realtime_priority
from drivers.wire.errors import WireError
from drivers.wire.mcap_records import EventLevel
from planner.errors import InfeasibleTrajectoryError
from planner.robot import RobotModel
from planner.trajectory import Trajectory
from urscript.parameters import MOVEJ_ACCEL_RANGE_RAD_S2, MOVEJ_SPEED_RANGE_RAD_S

WAYS = ("servoj", "registers", "program")
PROGRESS_INTERVAL_S = 0.1
"""How often :attr:`RunOptions.progress` hears about a run, seconds."""
COMMAND_NAMES = {"servoj": "servoJ", "registers": "register_setpoint", "program": "servoj"}


@dataclass(frozen=True)
class RunOptions:
    """How to run.

    Attributes:
        way: one of :data:`WAYS`. controller: ``cb3`` or ``e-series``.
        settings: the servo settings of every way (:class:`StreamSettings`).
        force: skip the limit check (the run's recording says so).
        rt_priority: SCHED_FIFO priority (1-99) of this process during the run, 0: unchanged;
            without the privilege the run goes on at normal priority (an event says so).
        record: the run's MCAP path (None: no recording). modbus_port: poll Modbus on this
        port during the run (None: no cross-check). metadata: extra recording metadata.
        progress: called about :data:`PROGRESS_INTERVAL_S` apart from a watcher thread (never
            from the streaming loop) with ``(phase, done, total)``: ``("approach", 0, N)``
            until the stream starts, then ``("stream", samples sent, N)`` (for a program: the
            control periods since it started, its own movej included), ``("done", sent, N)``
            once at the end.
        cell: the TCP and payload to set before moving, and the arm the plan is for, compared
            with the robot's after the limit check unless ``force``
            (:mod:`drivers.stream.cell`); None: nothing is set or compared.
    """

    way: str
    controller: str
    settings: StreamSettings = field(default_factory=StreamSettings)
    force: bool = False
    record: Path | None = None
    modbus_port: int | None = None
    rt_priority: int = 0
    metadata: Mapping[str, Any] = field(default_factory=dict)
    progress: Callable[[str, int, int], None] | None = None
    cell: CellSetup | None = None

    def __post_init__(self) -> None:
        if self.way not in WAYS:
            raise ValueError(f"way must be one of {', '.join(WAYS)}, got {self.way!r}")
        if not 0 <= self.rt_priority <= 99:
            raise ValueError(f"rt_priority must be in 0-99, got {self.rt_priority}")


def run_trajectory(host: str, traj: Trajectory, robot: RobotModel, limits: JointLimits,
                   options: RunOptions) -> RunResult:  # fmt: skip
    """Run ``traj`` on the controller at ``host``; see the module docstring.

    Checks every sample once (:func:`drivers.stream.preflight.check_run`, skipped only with
    ``options.force``), then runs it the chosen way.

    Raises :class:`urscript.errors.ProgramTooLargeError` (``program``: before connecting or
    recording anything) when the program would be larger than a controller accepts,
    :class:`drivers.stream.preflight.PreflightError` before any motion,
    :class:`drivers.stream.stream_run.StreamAborted` after a stop, or another :class:`DriverError`.
    """
    source = program_source(traj, options) if options.way == "program" else ""
    log = RunLog(way=options.way, command_name=COMMAND_NAMES[options.way])
    settings = options.settings
    monitor = None
    meta: dict[str, Any] = {
        "way": options.way, "controller": options.controller, "host": host,
        "robot": robot.name, "n_samples": traj.n_samples,
        "sample_period_s": repr(traj.sample_period_s), "duration_s": repr(traj.duration_s),
        "lookahead_time_s": repr(settings.lookahead_time_s), "gain": repr(settings.gain),
        "force": options.force, "limits_source": limits.source,
        "limits.joint_velocity_rad_s": repr(limits.velocity_rad_s.tolist()),
        "limits.joint_acceleration_rad_s2": repr(limits.acceleration_rad_s2.tolist()),
        **options.metadata,
        **({} if options.cell is None or options.cell.is_bare
           else {"cell": options.cell.text()}),
    }  # fmt: skip
    sent = 0
    try:
        run = check_run(traj, limits, options.controller, force=options.force)
        if run.limit_check_skipped:
            log.event("limit_check_skipped", "force: the limit check was skipped")
            log.event("arm_check_skipped", "force: the robot's model and calibration were not "
                      "compared with the plan's")  # fmt: skip
        elif options.cell is not None:
            plan_name = Path(str(options.metadata.get("trajectory", "the trajectory"))).name
            check_arm(host, options.cell, plan_name)
        if options.modbus_port is not None:
            from drivers.record.modbus_monitor import ModbusMonitor

            monitor = ModbusMonitor(host, options.modbus_port).start()
        with realtime_priority(options.rt_priority, log), _watch(log, traj, options):
            sent = _dispatch(host, run, log, options, source)
        return RunResult(options.way, traj.n_samples, sent, log.stream_start_ns,
                         log.stream_end_ns, options.record, dict(log.stats))  # fmt: skip
    except StreamAborted as exc:
        log.event("run_aborted", str(exc), EventLevel.ERROR)
        raise
    except (DriverError, WireError, InfeasibleTrajectoryError) as exc:
        log.event("run_failed", str(exc), EventLevel.ERROR)
        raise
    finally:
        if monitor is not None:
            log.modbus.extend(monitor.stop())
            log.event("modbus", monitor.summary())
        if options.record is not None:
            write_run_recording(options.record, log, traj, robot, meta)


@contextmanager
def _watch(log: RunLog, traj: Trajectory, options: RunOptions) -> Iterator[None]:
    """Report a run's progress from a thread that only reads the log (the loop is untouched)."""
    report = options.progress
    if report is None:
        yield
        return
    n, period_ns = traj.n_samples, traj.sample_period_s * 1e9
    stop = threading.Event()

    def done() -> int:
        if options.way != "program":
            return len(log.sent)
        if not log.stream_start_ns:
            return 0
        end = log.stream_end_ns or now_ns()
        return min(n, int((end - log.stream_start_ns) / period_ns))

    def loop() -> None:
        while not stop.wait(PROGRESS_INTERVAL_S):
            report("stream" if log.stream_start_ns else "approach", done(), n)

    watcher = threading.Thread(target=loop, name="run-progress", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        stop.set()
        watcher.join()
        report("done", done(), n)


def _dispatch(host: str, run: CheckedTrajectory, log: RunLog, options: RunOptions,
              source: str) -> int:  # fmt: skip
    if options.way == "servoj":
        return stream_servoj(host, run, log, options.settings, cell=options.cell)
    if options.way == "registers":
        return stream_registers(host, run, log, options.settings, cell=options.cell)
    return _program(host, run, log, source)


def program_source(traj: Trajectory, options: RunOptions) -> str:
    """The servoj program of the ``program`` way; raises
    :class:`urscript.errors.ProgramTooLargeError` when a controller would not accept it."""
    from urscript import check_program_size, render_servoj_program_from_trajectory

    settings = options.settings
    header = {str(k): str(v) for k, v in options.metadata.items() if k in ("scenario", "robot")}
    source = render_servoj_program_from_trajectory(
        traj, controller=options.controller,
        name=str(options.metadata.get("scenario", "run")), header=header,
        lookahead_time_s=settings.lookahead_time_s, gain=settings.gain,
        movej_speed_rad_s=min(settings.approach_speed_rad_s, MOVEJ_SPEED_RANGE_RAD_S[1]),
        movej_accel_rad_s2=min(settings.approach_accel_rad_s2, MOVEJ_ACCEL_RANGE_RAD_S2[1]),
        tool=None if options.cell is None else options.cell.tool_setup(),
    )  # fmt: skip
    check_program_size(len(source.encode("utf-8")))
    return source


def _program(host: str, run: CheckedTrajectory, log: RunLog, source: str) -> int:
    from drivers.stream.program_upload import ProgramRunSettings, run_program

    traj, period = run.trajectory, run.control_period_s
    # the program's own movej approach (up to ~2 pi rad at its speed) plus the samples
    timeout = 2 * math.tau / MOVEJ_SPEED_RANGE_RAD_S[1] + traj.duration_s * 1.5 + 5.0
    run_program(host, source, log, n_samples=traj.n_samples, period_s=period,
                settings=ProgramRunSettings(motion_timeout_s=timeout),
                frequency_hz=1.0 / period, first_q_rad=traj.q_rad[0])  # fmt: skip
    return traj.n_samples
