"""Run an exported ``servoj`` program: send it to a script port and follow it until it ends.

The program (:func:`urscript.render_servoj_program`, which moves to the first sample with a
slow ``movej`` itself) is written to the secondary interface (TCP 30002). The controller starts
it at once, replacing any running program. This module then follows ``runtime_state`` and the
joints over RTDE (:class:`drivers.stream.rtde_client.RtdeClient`) until the program has
started and stopped again, stopping the run with :class:`drivers.stream.stream_run.StreamAborted`
on a protective stop, a dropped connection or Ctrl-C (each after sending ``stopj``).

:func:`send_script` and :func:`stop_robot` are the plain-socket helpers the other ways use for a
best-effort stop when their own connection is gone.
"""

from __future__ import annotations

import array
import contextlib
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.errors import DriverError
from drivers.record.run_recording import RunLog, now_ns
from drivers.stream.preflight import ControllerStatus, check_controller_ready
from drivers.stream.rtde_client import RtdeClient, RtdeConnectionLost
from drivers.stream.stream_run import StreamAborted

SECONDARY_PORT = 30002
DASHBOARD_PORT = 29999
SCRIPT_TIMEOUT_S = 2.0
"""Connect/send timeout of a script upload, s."""
SCRIPT_DELIVERY_S = 0.5
"""After an upload, longest wait for the controller to acknowledge the last byte, s."""
STOP_RETRY_S = 3.0
"""How long :func:`stop_robot` keeps trying to reach a controller that does not answer, s."""
STOPJ_DECEL_RAD_S2 = 2.0
START_TOLERANCE_RAD = 1e-9
"""``target_q`` within this of the first sample counts as "at the first sample", rad."""
"""Deceleration of the stop sent after an abort, rad/s^2."""
PLAYING, STOPPED = 2, 1
STATE_FIELDS = ("timestamp", "actual_q", "target_q", "target_qd", "robot_mode", "safety_mode",
                "safety_status_bits", "runtime_state")  # fmt: skip


class ScriptUploadError(DriverError):
    """A program could not be sent to the controller's script port."""


def send_script(host: str, source: str, *, port: int = SECONDARY_PORT,
                timeout_s: float = SCRIPT_TIMEOUT_S) -> None:  # fmt: skip
    """Write ``source`` (ASCII, ``\\n`` line ends) to ``host:port`` and close the connection.

    The script ports talk back (version message, robot state), and closing a socket with
    unread bytes resets the connection, which throws away what the kernel has not sent yet: a
    long program could arrive cut. So before closing, the upload waits (at most
    :data:`SCRIPT_DELIVERY_S`) until the controller has acknowledged every byte, then reads
    what it sent, so the close is a normal one. It does not wait for the controller to answer
    or close (the register stream must keep feeding the program's watchdog meanwhile).
    """
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.sendall(source.encode("ascii"))
            _close_after_delivery(sock, SCRIPT_DELIVERY_S)
    except OSError as exc:
        raise ScriptUploadError(f"cannot send the program to {host}:{port}: "
                                f"{exc.strerror or exc}") from None  # fmt: skip
    except UnicodeEncodeError as exc:
        raise ScriptUploadError(f"the program is not ASCII: {exc}") from None


def _close_after_delivery(sock: socket.socket, limit_s: float) -> None:
    """Wait until the peer acknowledged every byte written (Linux ``TIOCOUTQ``; at most
    ``limit_s`` s), then read and discard what it sent, without blocking."""
    if sys.platform.startswith("linux"):
        import fcntl
        import termios

        deadline = time.monotonic() + limit_s
        unsent = array.array("i", [0])
        while time.monotonic() < deadline:
            fcntl.ioctl(sock.fileno(), termios.TIOCOUTQ, unsent, True)
            if unsent[0] == 0:
                break
            time.sleep(0.001)
    sock.setblocking(False)
    with contextlib.suppress(BlockingIOError, InterruptedError, ConnectionError):
        while sock.recv(65536):
            pass


UNREACHABLE = "the controller did not answer"
"""How :func:`stop_robot` begins when its first attempts found no controller."""


def stop_robot(
    host: str, *, decel_rad_s2: float = STOPJ_DECEL_RAD_S2, timeout_s: float = 0.5,
    retry_s: float = STOP_RETRY_S,
) -> str:  # fmt: skip
    """Best effort: send ``stopj`` to 30002 and ``stop`` to the dashboard; say what worked.

    While neither port answers (a controller restarting, a cable being replugged) the attempt is
    repeated for up to ``retry_s`` seconds; the answer then starts with :data:`UNREACHABLE`
    and says for how long (s) the controller did not answer.
    """
    first = time.monotonic()
    deadline = first + retry_s
    retried = False
    while True:
        done = []
        try:
            send_script(host, f"stopj({decel_rad_s2:g})\n", timeout_s=timeout_s)
            done.append(f"stopj({decel_rad_s2:g}) sent")
        except ScriptUploadError:
            pass
        try:
            with socket.create_connection((host, DASHBOARD_PORT), timeout=timeout_s) as sock:
                sock.settimeout(timeout_s)
                sock.recv(1024)  # banner
                sock.sendall(b"stop\n")
                sock.recv(1024)
            done.append("dashboard stop sent")
        except OSError:
            pass
        if done:
            said = ", ".join(done)
            if not retried:
                return said
            return f"{UNREACHABLE} for {time.monotonic() - first:.1f} s, then {said}"
        if time.monotonic() > deadline:
            return f"the controller could not be reached to send a stop for {retry_s:g} s"
        retried = True
        time.sleep(0.1)


def status_from_outputs(values: dict[str, Any]) -> ControllerStatus:
    """A :class:`ControllerStatus` from RTDE outputs named as in :data:`STATE_FIELDS`."""
    return ControllerStatus(
        robot_mode=int(values["robot_mode"]),  # type: ignore[call-overload]
        safety_mode=int(values["safety_mode"]),  # type: ignore[call-overload]
        safety_status_bits=int(values["safety_status_bits"]),  # type: ignore[call-overload]
        runtime_state=int(values["runtime_state"]),  # type: ignore[call-overload]
        actual_q_rad=tuple(values["actual_q"]),  # type: ignore[arg-type]
    )


@dataclass(frozen=True)
class ProgramRunSettings:
    """Timeouts of a program run.

    Attributes:
        start_timeout_s: longest wait for runtime_state PLAYING after the upload, s.
        motion_timeout_s: longest run once playing, s (the caller passes duration + margin).
    """

    start_timeout_s: float = 3.0
    motion_timeout_s: float = 600.0

    def __post_init__(self) -> None:
        if not (self.start_timeout_s > 0 and self.motion_timeout_s > 0):
            raise ValueError("program run timeouts must be positive seconds")


def run_program(
    host: str, source: str, log: RunLog, *, n_samples: int, period_s: float,
    settings: ProgramRunSettings, frequency_hz: float, first_q_rad: Any = None,
    on_state: Callable[[dict[str, Any]], None] | None = None,
) -> int:  # fmt: skip
    """Upload ``source`` and follow it until it stops; returns the output packages seen.

    ``log.actual`` gets every state read. Progress (for messages) counts the control periods
    since ``target_q`` first left ``first_q_rad`` (6,) rad after reaching it, i.e. since the
    servo part began (without ``first_q_rad``: since the program started). Raises
    :class:`StreamAborted` (after a stop) on a protective stop, a lost connection, a timeout or
    KeyboardInterrupt, and
    :class:`drivers.stream.preflight.ControllerNotReady` before the upload.
    """
    way = log.way
    progress = {"sample": 0}

    def abort(reason: str, detail: str) -> StreamAborted:
        stop = stop_robot(host)
        log.event("abort", f"{reason}: {detail}; {stop}")
        return StreamAborted(reason, detail, way=way, sample=progress["sample"],
                             n_samples=n_samples, period_s=period_s, stop_sent=stop)  # fmt: skip

    with RtdeClient(host) as client:
        client.setup_outputs(STATE_FIELDS, frequency_hz)
        client.start()
        values = client.receive()
        check_controller_ready(status_from_outputs(values))
        send_script(host, source)
        log.event("program_sent", f"{len(source)} bytes to {host}:{SECONDARY_PORT}")
        started = False
        t0 = time.monotonic()
        packages = 0
        first = None if first_q_rad is None else np.asarray(first_q_rad, dtype=float)
        at_first, servo_start_ns = first is None, 0
        try:
            while True:
                try:
                    values, count = client.receive_latest()
                except RtdeConnectionLost as exc:
                    raise abort("dropped", str(exc)) from None
                packages += count
                ns = now_ns()
                log.actual.append((ns, values["actual_q"], values["target_q"],  # type: ignore[arg-type]
                                   values["target_qd"]))  # type: ignore[arg-type]  # fmt: skip
                if on_state is not None:
                    on_state(values)
                status = status_from_outputs(values)
                if status.protective_stopped:
                    raise abort("protective_stop", "the controller raised a protective stop")
                running = status.runtime_state == PLAYING
                elapsed = time.monotonic() - t0
                if not started:
                    if running:
                        started = True
                        log.stream_start_ns = ns
                        log.event("program_started", "runtime_state PLAYING")
                        t0 = time.monotonic()
                    elif elapsed > settings.start_timeout_s:
                        raise ControllerNotReadyAfterUpload(settings.start_timeout_s)
                    continue
                if not running:
                    log.stream_end_ns = ns
                    log.event("program_stopped", f"runtime_state {status.runtime_state}")
                    return packages
                if servo_start_ns == 0:
                    gap = 0.0 if first is None else float(np.max(np.abs(
                        np.asarray(values["target_q"]) - first)))  # fmt: skip
                    at_first = at_first or gap < START_TOLERANCE_RAD
                    if at_first and gap >= START_TOLERANCE_RAD or first is None:
                        servo_start_ns = ns
                if servo_start_ns:
                    ticks = round((ns - servo_start_ns) / (period_s * 1e9))
                    progress["sample"] = min(n_samples, 1 + int(ticks))
                if elapsed > settings.motion_timeout_s:
                    raise abort("timeout", f"the program still runs after {elapsed:.1f} s")
        except KeyboardInterrupt:
            raise abort("interrupted", "interrupted (Ctrl-C)") from None


class ControllerNotReadyAfterUpload(DriverError):
    """The uploaded program never started (no remote control? a syntax error?)."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        super().__init__(
            f"the program did not start within {timeout_s:g} s of the upload (runtime_state "
            "never PLAYING): is the controller in remote control, and does the program parse?"
        )
