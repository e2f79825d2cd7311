"""The servoJ way's worker process: ur_rtde's ``servoJ``, one setpoint per control period.

Run by :func:`drivers.stream.servoj_stream.stream_servoj` as
``python -m drivers.stream.servoj_worker JOB.json FD``; it reports on file descriptor ``FD``
in the line protocol of :mod:`drivers.stream.worker_link`. It runs in its own process because
ur_rtde holds the GIL in its constructors and blocking calls: only a process can be abandoned
when a controller accepts a connection and never answers.

Sequence (:func:`stream_here`):

1. RTDEReceiveInterface: robot mode, safety mode and protective stop
   (:func:`drivers.stream.preflight.check_controller_ready`), distance to the first sample;
2. RTDEControlInterface (uploads ur_rtde's control script; it must be running); the cell's
   TCP and payload (``setTcp``, ``setPayload``) when the plan has a tool or a payload;
3. ``moveJ`` to the first sample at ``approach_speed_rad_s``; the joints must then be within
   ``start_tolerance_rad`` of it;
4. everything the loop needs is prepared, then ``setWatchdog`` (the control script stops if
   packets stop), then for every sample ``initPeriod()`` / ``servoJ(q_k, 0, 0, period,
   lookahead, gain)`` / ``waitPeriod()`` on an absolute schedule phase-locked to the
   controller's ticks (:func:`phase_locked_start`), each send also paced by the controller's
   timestamps: never two setpoints within one controller tick
   (:mod:`drivers.stream.servo_timing`); every period the deviation monitor compares
   ``actual_q`` with the last commanded samples and the connection and protective-stop state
   are checked;
5. ``servoStop`` and ``stopScript``.

Any stop before the last sample ends in an ``abort`` outcome naming the sample reached, after
stopping the robot: ``servoStop`` while ur_rtde is connected (never after a drop: ur_rtde's
non-real-time commands block forever without a connection), else ``stopj`` and a dashboard
``stop`` through fresh sockets. A lost supervisor (the pipe breaks) aborts the same way.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from drivers.errors import DriverError
from drivers.record.run_recording import now_ns
from drivers.stream import worker_link as wl
from drivers.stream.cell import CellSetup
from drivers.stream.preflight import (
    ControllerNotReady,
    ControllerStatus,
    PreflightError,
    check_controller_ready,
    check_start_distance,
)
from drivers.stream.program_upload import stop_robot
from drivers.stream.servo_timing import ServoTiming, next_trigger_s
from drivers.stream.settings import StreamSettings
from drivers.wire.mcap_records import EventLevel

FloatArray = NDArray[np.float64]

APPROACH_MARGIN_S = 10.0
"""Deadline of the approach moveJ on top of twice its planned duration, s."""
STOP_DEADLINE_S = 10.0
"""Deadline of servoStop / stopScript / disconnect at the end of a run, s."""
WATCHDOG_KICK_FRACTION = 0.25
"""While a send waits for the controller's next tick, ur_rtde's watchdog is kicked every this
fraction of its period (25 ms at 10 Hz)."""


class WorkerAbort(DriverError):
    """The stream stopped before its last sample (the robot was commanded to stop)."""

    def __init__(self, reason: str, detail: str, sample: int, stop_sent: str) -> None:
        self.reason, self.detail, self.sample, self.stop_sent = reason, detail, sample, stop_sent
        super().__init__(f"{reason}: {detail}; {stop_sent}")


class WorkerConnectionError(DriverError):
    """ur_rtde could not connect to (or set up) the controller."""


@dataclass
class Link:
    """The worker's end of the line protocol (writes and flushes one line per message)."""

    out: IO[str]
    sent_count: int = 0
    timing: dict[str, Any] | None = None
    """The stream's :class:`drivers.stream.servo_timing.ServoTiming` stats, once it ended."""
    lost: bool = False
    """The supervisor went away (the pipe broke): the stream must stop."""

    def _write(self, line: str) -> None:
        if self.lost:
            return
        try:
            self.out.write(line)
            self.out.flush()
        except (BrokenPipeError, OSError):
            self.lost = True

    def sent(self, ns: int, sample: int) -> None:
        self.sent_count += 1
        self._write(wl.sent_line(ns, sample))

    def actual(self, ns: int, actual_q: Any, target_q: Any, target_qd: Any) -> None:
        self._write(wl.actual_line(ns, actual_q, target_q, target_qd))

    def event(self, kind: str, text: str, level: EventLevel = EventLevel.INFO) -> None:
        self._write(wl.event_line(now_ns(), kind, text, int(level)))

    def mark(self, began: bool) -> None:
        self._write(wl.mark_line(now_ns(), began))

    def phase(self, name: str, deadline_s: float) -> None:
        self._write(wl.phase_line(name, deadline_s))

    def outcome(self, data: dict[str, Any]) -> None:
        self._write(wl.outcome_line(data))


def receive_status(receive: Any) -> ControllerStatus:
    """A :class:`ControllerStatus` read from an ``rtde_receive.RTDEReceiveInterface``."""
    bits = int(receive.getSafetyStatusBits())
    if receive.isProtectiveStopped():
        bits |= 1 << 2
    return ControllerStatus(
        robot_mode=int(receive.getRobotMode()), safety_mode=int(receive.getSafetyMode()),
        safety_status_bits=bits, runtime_state=int(receive.getRuntimeState()),
        actual_q_rad=tuple(receive.getActualQ()),
    )  # fmt: skip


def _scheduling() -> str:
    """This process's scheduling policy, e.g. ``SCHED_FIFO 10`` (inherited from the command's
    ``--rt-priority``) or ``SCHED_OTHER``."""
    if not hasattr(os, "sched_getscheduler"):
        return "unknown (no sched_getscheduler on this platform)"
    policy = os.sched_getscheduler(0)
    if policy in (os.SCHED_FIFO, os.SCHED_RR):
        name = "SCHED_FIFO" if policy == os.SCHED_FIFO else "SCHED_RR"
        return f"{name} {os.sched_getparam(0).sched_priority}"
    return "SCHED_OTHER"


def _connect(factory: Any, host: str, what: str) -> Any:
    try:
        return factory(host)
    except RuntimeError as exc:
        raise WorkerConnectionError(f"cannot connect ur_rtde {what} to {host}: {exc}") from None


def stream_here(host: str, q_plan: FloatArray, period_s: float, link: Link,
                settings: StreamSettings, cell: CellSetup | None = None) -> int:  # fmt: skip
    """Stream ``q_plan`` (N, 6), rad, every ``period_s`` s; returns N.

    Raises :class:`PreflightError` (nothing moved), :class:`WorkerConnectionError`, or
    :class:`WorkerAbort` (the robot was stopped).
    """
    import rtde_control
    import rtde_receive

    n = q_plan.shape[0]
    link.event("rt_priority", f"servoJ worker scheduling: {_scheduling()}")
    connect_s = settings.connect_timeout_s
    link.phase("connect_receive", connect_s)
    receive = _connect(rtde_receive.RTDEReceiveInterface, host, "receive")
    control = None

    def abort(reason: str, detail: str, connected: bool) -> WorkerAbort:
        link.phase("stop", STOP_DEADLINE_S)
        if connected and control is not None and control.isConnected():
            try:
                ok = control.servoStop(settings.servo_stop_decel_rad_s2)
                stop = "servoStop sent"
                if not ok:
                    stop = "servoStop refused by the controller; " + stop_robot(host)
            except RuntimeError as exc:
                stop = f"servoStop failed ({exc}); " + stop_robot(host)
        else:
            stop = stop_robot(host)
        link.event("abort", f"{reason}: {detail}; {stop}")
        link.mark(False)
        return WorkerAbort(reason, detail, link.sent_count, stop)

    try:
        check_controller_ready(receive_status(receive))
        distance = check_start_distance(receive.getActualQ(), q_plan[0])
        link.phase("connect_control", connect_s)
        control = _connect(rtde_control.RTDEControlInterface, host, "control")
        check_controller_ready(receive_status(receive))
        if not control.isProgramRunning():
            raise ControllerNotReady("ur_rtde's control script is not running on the controller")
        if cell is not None and not cell.is_bare:
            set_cell(control, cell)
            link.event("cell", f"setTcp and setPayload before moving: {cell.text()}")
        eta = distance.approach_time_s(settings.approach_speed_rad_s,
                                       settings.approach_accel_rad_s2)  # fmt: skip
        link.event("approach", f"moveJ to sample 0: joint {distance.joint + 1} moves "
                               f"{distance.max_abs_rad:.4f} rad, about {eta:.2f} s")  # fmt: skip
        link.phase("approach", 2.0 * eta + APPROACH_MARGIN_S)
        try:
            moved = control.moveJ(q_plan[0].tolist(), settings.approach_speed_rad_s,
                                  settings.approach_accel_rad_s2)  # fmt: skip
        except KeyboardInterrupt:
            raise abort("interrupted", "interrupted (Ctrl-C) during the approach", True) from None
        if not moved or receive.isProtectiveStopped():
            raise abort("protective_stop" if receive.isProtectiveStopped() else "approach",
                        "the approach moveJ to sample 0 failed", True)  # fmt: skip
        off = check_start_distance(receive.getActualQ(), q_plan[0])
        if off.max_abs_rad > settings.start_tolerance_rad:
            raise abort("approach", f"after the moveJ joint {off.joint + 1} is "
                        f"{off.max_abs_rad:.3g} rad from sample 0", True)  # fmt: skip
        rows = q_plan.tolist()  # prepared before the watchdog starts: it may take a while
        link.phase("stream", settings.stall_timeout_s)
        if settings.watchdog_hz > 0:
            control.setWatchdog(settings.watchdog_hz)
        sent = _servo_loop(control, receive, q_plan, rows, period_s, link, settings, abort)
        link.phase("stop", STOP_DEADLINE_S)
        ok = control.servoStop(settings.servo_stop_decel_rad_s2)
        link.event("servo_stop", f"servoStop after sample {sent} of {n}: {ok}")
        return sent
    finally:
        link.phase("disconnect", STOP_DEADLINE_S)
        if control is not None:
            if control.isConnected():
                control.stopScript()
            control.disconnect()
        receive.disconnect()


def set_cell(control: Any, cell: CellSetup) -> None:
    """``setTcp`` and ``setPayload`` through ur_rtde; raises :class:`ControllerNotReady` when
    the controller refuses either (nothing has moved)."""
    if not control.setTcp(list(cell.tcp_m_rad)):
        raise ControllerNotReady(f"the controller refused setTcp({list(cell.tcp_m_rad)})")
    if not control.setPayload(cell.payload_kg, list(cell.payload_cog_m)):
        raise ControllerNotReady(f"the controller refused setPayload({cell.payload_kg:g}, "
                                 f"{list(cell.payload_cog_m)})")  # fmt: skip


def phase_locked_start(control: Any, receive: Any, period_s: float, phase: float) -> timedelta:
    """ur_rtde's clock time for the first servoJ: ``phase`` of a period after a controller tick.

    Waits (at most 3 periods) for the RTDE timestamp to change, i.e. for a fresh state package,
    which the controller sends right after a tick. The loop then sends on the absolute schedule
    ``start + k * period``: ur_rtde's ``waitPeriod`` measures each period from the ``initPeriod``
    value it is given, so passing the scheduled time (not the wake-up time) keeps every send at
    the same distance from the controller's register reads instead of drifting through them.
    """
    first = control.initPeriod()
    stamp = receive.getTimestamp()
    deadline = time.monotonic() + 3 * period_s
    while receive.getTimestamp() == stamp and time.monotonic() < deadline:
        time.sleep(period_s / 50)
    seen = control.initPeriod()
    if time.monotonic() >= deadline:
        seen = first
    return seen + timedelta(seconds=phase * period_s)


def _stopped_detail(settings: StreamSettings, gap_s: float) -> str:
    """Why ur_rtde's control script stopped, from the gap since the previous servoJ (s)."""
    if settings.watchdog_hz > 0 and gap_s > 1.0 / settings.watchdog_hz:
        return (
            f"ur_rtde's control script stopped on the controller: its {settings.watchdog_hz:g} Hz "
            f"watchdog allows {1e3 / settings.watchdog_hz:.0f} ms between servoJ packets and "
            f"this PC sent none for {gap_s * 1e3:.0f} ms (the PC stalled)"
        )
    return (
        "ur_rtde's control script stopped on the controller although servoJ packets arrived "
        f"in time (last {gap_s * 1e3:.0f} ms ago): stopped from the pendant, the dashboard, "
        "another program, or a script error; see the controller's log"
    )


def _servo_loop(control: Any, receive: Any, q_plan: FloatArray, rows: list[list[float]],
                period: float, link: Link, settings: StreamSettings,
                abort: Any) -> int:  # fmt: skip
    """The real-time loop; returns N or raises the :class:`WorkerAbort` made by ``abort``."""
    n = q_plan.shape[0]
    window = int(math.ceil((settings.lookahead_time_s + settings.deviation_window_s) / period)) + 2
    stale_ticks = max(2, int(math.ceil(settings.stale_state_s / period)))
    last_stamp, same_stamp = -1.0, 0
    look, gain = settings.lookahead_time_s, settings.gain
    dt = timedelta(microseconds=round(period * 1e6))
    start = phase_locked_start(control, receive, period, settings.send_phase)
    control.waitPeriod(start - dt)  # until the first send time
    link.mark(True)
    link.event("stream_start", f"servoJ {n} samples every {period:g} s, lookahead {look:g} s, "
                               f"gain {gain:g}")  # fmt: skip
    previous_send = time.monotonic()
    triggers = np.zeros(n)  # the controller timestamp each setpoint was sent on, s
    need_s = -math.inf  # the earliest controller timestamp the next send may go on, s
    waits, max_wait_s = 0, 0.0
    k = 0
    try:
        for k in range(n):
            now = control.initPeriod()
            t_start = start + k * dt
            if now - t_start > dt / 2:  # late by more than half a period (a stall): re-anchor,
                start += ((now - t_start) // dt + 1) * dt  # keep the phase, never burst
                t_start = start + k * dt
            trigger = receive.getTimestamp()
            if trigger < need_s:  # the controller has not ticked since the previous send
                waited_from = time.monotonic()
                trigger = _wait_for_tick(control, receive, need_s, period, settings, abort)
                waits, max_wait_s = waits + 1, max(max_wait_s, time.monotonic() - waited_from)
            control.servoJ(rows[k], 0.0, 0.0, period, look, gain)
            triggers[k] = trigger
            need_s = next_trigger_s(trigger, receive.getTimestamp(), period)
            send_ns = now_ns()
            gap_s, previous_send = time.monotonic() - previous_send, time.monotonic()
            link.sent(send_ns, k)
            actual = receive.getActualQ()
            link.actual(send_ns, actual, receive.getTargetQ(), receive.getTargetQd())
            if link.lost:
                raise abort("interrupted", "the supervising process went away", True)
            if not (control.isConnected() and receive.isConnected()):
                raise abort("dropped", "the RTDE connection to the controller was lost", False)
            stamp = receive.getTimestamp()
            same_stamp = same_stamp + 1 if stamp == last_stamp else 0
            last_stamp = stamp
            if same_stamp > stale_ticks:
                raise abort("dropped", f"no new robot state for {same_stamp} periods", False)
            if receive.isProtectiveStopped():
                raise abort("protective_stop", "the controller raised a protective stop", True)
            if not control.isProgramRunning():
                raise abort("program_stopped", _stopped_detail(settings, gap_s), False)
            lo = max(0, k - window)
            dev = float(np.min(np.max(np.abs(q_plan[lo : k + 1] - actual), axis=1)))
            if dev > settings.max_deviation_rad:
                raise abort("deviation", f"actual_q is {dev:.4f} rad from the plan (limit "
                                         f"{settings.max_deviation_rad:g} rad)", True)  # fmt: skip
            control.waitPeriod(t_start)
    except KeyboardInterrupt:
        raise abort("interrupted", "interrupted (Ctrl-C)", True) from None
    finally:
        timing = ServoTiming.from_triggers(triggers[: link.sent_count], period, waits, max_wait_s)
        link.timing = timing.as_stats()
    link.mark(False)
    link.event("stream_end", f"{n} of {n} samples sent; {timing.inferred_holds} holds inferred "
                             f"from the controller's timestamps, {waits} sends waited for the "
                             "controller's next tick")  # fmt: skip
    return n


def _wait_for_tick(control: Any, receive: Any, need_s: float, period_s: float,
                   settings: StreamSettings, abort: Any) -> float:  # fmt: skip
    """Poll the controller's timestamp until it reaches ``need_s`` (s); returns it.

    A wait longer than :data:`WATCHDOG_KICK_FRACTION` of ur_rtde's watchdog period kicks the
    watchdog (``kickWatchdog``: no setpoint, the controller holds its target), so a controller
    that publishes its ticks late does not stop the script for the packets the wait withheld.
    Raises the :class:`WorkerAbort` made by ``abort`` when the connection drops or no new
    tick comes within ``stale_state_s``.
    """
    start = time.monotonic()
    deadline = start + settings.stale_state_s
    kick_s = WATCHDOG_KICK_FRACTION / settings.watchdog_hz if settings.watchdog_hz > 0 else math.inf
    next_kick = start + kick_s
    while True:
        stamp = float(receive.getTimestamp())
        if stamp >= need_s:
            return stamp
        if not (control.isConnected() and receive.isConnected()):
            raise abort("dropped", "the RTDE connection to the controller was lost", False)
        now = time.monotonic()
        if now > deadline:
            raise abort("dropped", f"no new robot state for {settings.stale_state_s:g} s "
                        "(the controller's timestamp stopped)", False)  # fmt: skip
        if now >= next_kick:
            control.kickWatchdog()
            next_kick = now + kick_s
        time.sleep(period_s / 20)


def run_job(job_path: Path, out: IO[str]) -> int:
    """Run the job described in ``job_path`` (JSON), reporting on ``out``; returns 0."""
    job = json.loads(job_path.read_text(encoding="utf-8"))
    q_plan = np.load(job["q_path"])
    settings = StreamSettings(**job["settings"])
    link = Link(out)
    try:
        cell = None if job.get("cell") is None else CellSetup(**job["cell"])
        sent = stream_here(job["host"], q_plan, float(job["period_s"]), link, settings, cell)
        link.outcome({"sent": sent, "timing": link.timing or {}})
    except WorkerAbort as exc:
        link.outcome({"abort": {"reason": exc.reason, "detail": exc.detail,
                                "sample": exc.sample, "stop_sent": exc.stop_sent},
                      "timing": link.timing or {}})  # fmt: skip
    except (PreflightError, WorkerConnectionError, DriverError) as exc:
        if isinstance(exc, ControllerNotReady):
            link.outcome({"error": {"kind": "not_ready", "message": exc.reason}})
        else:
            link.outcome({"error": {"kind": "connection", "message": str(exc)}})
    except KeyboardInterrupt:  # before the stream (connecting): stop whatever may move
        stop = stop_robot(job["host"])
        link.outcome({"abort": {"reason": "interrupted", "detail": "interrupted (Ctrl-C)",
                                "sample": link.sent_count, "stop_sent": stop}})  # fmt: skip
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m drivers.stream.servoj_worker JOB.json FD``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m drivers.stream.servoj_worker JOB.json FD", file=sys.stderr)
        return 2
    with os.fdopen(int(args[1]), "w", encoding="ascii", buffering=1) as out:
        return run_job(Path(args[0]), out)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
