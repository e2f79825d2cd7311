"""Stream a trajectory with ur_rtde's ``servoJ``: a supervised worker process with deadlines.

ur_rtde holds the GIL in its constructors and blocking calls (measured: a Python thread's
``join(timeout)`` does not return while ``RTDEReceiveInterface(host)`` waits on a controller
that accepts the connection and never answers). So :func:`stream_servoj` runs ur_rtde in a
worker process (:mod:`drivers.stream.servoj_worker`) and supervises it:

* every step of the worker announces a deadline (connect: ``connect_timeout_s`` per ur_rtde
  interface; the approach: twice its planned duration plus a margin; streaming:
  ``stall_timeout_s`` between two setpoints); a worker that misses one is killed and the robot
  is stopped through fresh sockets (``stopj`` and a dashboard ``stop``);
* everything the worker sends (setpoints, robot state, events) is appended to the run's
  :class:`~drivers.record.run_recording.RunLog` as it arrives, so a killed worker loses
  nothing already reported;
* Ctrl-C is forwarded to the worker once (it runs in its own session, so a terminal's SIGINT
  reaches it only this way), which stops the robot with ``servoStop`` and reports; a second
  Ctrl-C, or no report within the stop deadline, abandons it.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from drivers.errors import DriverError
from drivers.record.run_recording import RunLog, now_ns
from drivers.stream import worker_link as wl
from drivers.stream.cell import CellSetup
from drivers.stream.preflight import CheckedTrajectory, ControllerNotReady
from drivers.stream.program_upload import UNREACHABLE, stop_robot
from drivers.stream.rtde_client import RtdeClient, RtdeConnectionLost, RtdeSetupError
from drivers.stream.settings import StreamSettings
from drivers.stream.stream_run import StreamAborted
from drivers.wire.mcap_records import EventLevel
from drivers.wire.rtde_fields import MOCK_SERVO_HOLDS_FIELD

WORKER_START_S = 30.0
"""Deadline for the worker's first line (a Python start with numpy and ur_rtde imports), s."""
INTERRUPT_GRACE_S = 10.0
"""How long a forwarded Ctrl-C may take to stop the robot and report, s."""
EXIT_GRACE_S = 10.0
"""How long the worker may take to exit after its outcome, s."""
CONNECT_PHASES = ("start", "connect_receive", "connect_control")
POLL_S = 0.05
"""How often the supervisor checks the worker's deadline, s."""
HOLDS_READ_TIMEOUT_S = 2.0
"""Longest wait for the controller's hold count before and after a stream, s."""
HOLDS_READ_RATE_HZ = 125.0
"""Output rate asked for that one package, Hz (every generation serves it)."""


class ServoConnectionError(DriverError):
    """ur_rtde could not connect to (or set up) the controller."""


class _Supervisor:
    """Reads the worker's lines into the run log and enforces the announced deadlines."""

    def __init__(self, host: str, run: CheckedTrajectory, log: RunLog,
                 settings: StreamSettings) -> None:  # fmt: skip
        self.host, self.run, self.log, self.settings = host, run, log, settings
        self.rows = run.trajectory.q_rad.tolist()
        self.phase, self.phase_s = "start", WORKER_START_S
        self.last_word = time.monotonic()
        self.outcome: dict[str, Any] | None = None
        self.bad_line = ""
        self.eof = threading.Event()

    def read(self, stream: Any) -> None:
        """Reader thread: applies every line of the worker as it arrives, then sets ``eof``."""
        try:
            for line in stream:
                try:
                    self.apply(wl.parse_line(line))
                except wl.WorkerLinkError as exc:
                    self.bad_line = str(exc)
                    break
                self.last_word = time.monotonic()
        finally:
            self.eof.set()

    def apply(self, message: wl.Message) -> None:
        log = self.log
        if isinstance(message, wl.Sent):
            log.sent.append((message.ns, message.sample, self.rows[message.sample], {}))
        elif isinstance(message, wl.Actual):
            log.actual.append((message.ns, message.actual_q, message.target_q,
                               message.target_qd))  # fmt: skip
        elif isinstance(message, wl.Event):
            log.events.append((message.ns, message.kind, message.text, EventLevel(message.level)))
        elif isinstance(message, wl.Mark):
            if message.began:
                log.stream_start_ns = message.ns
            else:
                log.stream_end_ns = message.ns
        elif isinstance(message, wl.Phase):
            self.phase, self.phase_s = message.name, message.deadline_s
        else:
            self.outcome = message.data
            self.phase, self.phase_s = "exit", EXIT_GRACE_S

    def supervise(self, proc: subprocess.Popen[bytes]) -> None:
        """Until the worker's end of file; abandons it (and raises) when a deadline passes."""
        interrupted_at: float | None = None
        while True:
            try:
                if self.eof.wait(POLL_S):
                    break
                now = time.monotonic()
                if interrupted_at is not None and now - interrupted_at > INTERRUPT_GRACE_S:
                    self.abandon(proc, f"no report {INTERRUPT_GRACE_S:g} s after Ctrl-C",
                                 reason="interrupted")  # fmt: skip
                if now - self.last_word > self.phase_s:
                    self.abandon(proc, f"no word for {self.phase_s:g} s ({self.phase})")
            except KeyboardInterrupt:
                if interrupted_at is not None:
                    self.abandon(proc, "interrupted twice (Ctrl-C)", reason="interrupted")
                interrupted_at = time.monotonic()
                self.log.event("interrupt", "Ctrl-C: asking the servoJ worker to stop")
                with contextlib.suppress(ProcessLookupError):
                    proc.send_signal(signal.SIGINT)
        if self.bad_line:
            self.abandon(proc, self.bad_line)

    def abandon(self, proc: subprocess.Popen[bytes], why: str, reason: str = "") -> None:
        """Kill the worker, stop the robot through fresh sockets, raise the right error."""
        proc.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=EXIT_GRACE_S)
        if self.outcome is not None:  # it had reported; only its exit hung
            self.log.event("worker", f"the servoJ worker was killed after its report: {why}")
            raise _Abandoned
        stop = stop_robot(self.host)
        self.log.event("abort", f"servoJ worker abandoned: {why}; {stop}", EventLevel.ERROR)
        self.log.stream_end_ns = self.log.stream_end_ns or now_ns()
        if self.phase in CONNECT_PHASES and not reason:
            raise ServoConnectionError(
                f"ur_rtde did not connect to {self.host} within "
                f"{self.settings.connect_timeout_s:g} s ({self.phase}): the controller accepts "
                f"the connection but does not answer; {stop}"
            )
        detail = {
            "approach": f"the approach moveJ did not finish in time ({why})",
            "stream": f"the servoJ stream stalled: {why}",
        }.get(self.phase, why)
        raise self.aborted(reason or ("timeout" if self.phase == "approach" else "dropped"),
                           detail, len(self.log.sent), stop)  # fmt: skip

    def aborted(self, reason: str, detail: str, sample: int, stop: str) -> StreamAborted:
        traj = self.run.trajectory
        return StreamAborted(reason, detail, way=self.log.way, sample=sample,
                             n_samples=traj.n_samples, period_s=traj.sample_period_s,
                             stop_sent=stop)  # fmt: skip

    def result(self, returncode: int | None, stderr: str) -> int:
        """The worker's outcome as a return value or the matching exception."""
        out = self.outcome
        if out is not None and isinstance(out.get("timing"), dict):
            self.log.stats.update(out["timing"])
        if out is None:
            tail = " ".join(stderr.strip().splitlines()[-3:])[-300:]
            stop = stop_robot(self.host)
            if not self.log.sent:
                self.log.event("abort", f"servoJ worker exited ({returncode}) without a report: "
                               f"{tail}; {stop}", EventLevel.ERROR)  # fmt: skip
                raise ServoConnectionError(
                    f"the servoJ worker exited ({returncode}) before streaming: {tail or '-'}"
                )
            # the reason first, as the worker's own abort event (and every other way's) has it
            detail = _exit_detail(returncode, tail, stop)
            self.log.event("abort", f"dropped: {detail}; {stop}", EventLevel.ERROR)
            raise self.aborted("dropped", detail, len(self.log.sent), stop)
        if "sent" in out:
            return int(out["sent"])
        if "abort" in out:
            a = out["abort"]
            raise self.aborted(str(a["reason"]), str(a["detail"]), int(a["sample"]),
                               str(a["stop_sent"]))  # fmt: skip
        error = out.get("error", {})
        if error.get("kind") == "not_ready":
            raise ControllerNotReady(str(error.get("message", "")))
        raise ServoConnectionError(str(error.get("message", out)))


def _exit_detail(returncode: int | None, tail: str, stop: str) -> str:
    """Why a worker that streamed died without a report: its signal, and the lost connection.

    ur_rtde can crash (SIGSEGV in its receive thread) when the controller cuts the sockets; a
    stop that found the controller unreachable (:data:`UNREACHABLE`) shows that it did.
    """
    how = f"exited ({returncode})"
    if returncode is not None and returncode < 0:
        with contextlib.suppress(ValueError):
            how = f"was killed by {signal.Signals(-returncode).name} inside ur_rtde"
    lost = "; the connection to the controller was lost" if stop.startswith(UNREACHABLE) else ""
    return f"the servoJ worker {how}{lost}: {tail or '-'}"


class _Abandoned(Exception):
    """The worker was killed after it had reported its outcome."""


def _worker_env() -> dict[str, str]:
    """This environment with the project's root first on PYTHONPATH (runs from a checkout)."""
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    return env


def controller_servo_holds(host: str, timeout_s: float = HOLDS_READ_TIMEOUT_S) -> int | None:
    """The controller's own count of servo holds (:data:`MOCK_SERVO_HOLDS_FIELD`, served by the
    mock), or None when it has none (a real controller answers NOT_FOUND) or does not answer
    within ``timeout_s``."""
    try:
        with RtdeClient(host, timeout_s=timeout_s) as client:
            client.setup_outputs([MOCK_SERVO_HOLDS_FIELD], HOLDS_READ_RATE_HZ)
            client.start()
            return int(client.receive()[MOCK_SERVO_HOLDS_FIELD])  # type: ignore[call-overload]
    except (RtdeSetupError, RtdeConnectionLost, OSError):
        return None


def stream_servoj(host: str, run: CheckedTrajectory, log: RunLog,
                  settings: StreamSettings, cell: CellSetup | None = None) -> int:  # fmt: skip
    """Stream ``run.trajectory`` with servoJ; returns the setpoints sent (N when complete).

    ``log`` receives every sent setpoint, actual state and event as the worker reports them,
    and in its stats the worker's :class:`drivers.stream.servo_timing.ServoTiming` and
    ``servoj.controller_holds``: the holds the controller counted during the stream, when it
    counts them (the mock, :func:`controller_servo_holds`; on a real controller only the
    holds inferred from its timestamps are known).
    Raises :class:`drivers.stream.preflight.PreflightError` (nothing moved),
    :class:`ServoConnectionError`, or :class:`StreamAborted` (the robot was stopped).
    """
    holds_before = controller_servo_holds(host)
    try:
        return _stream_servoj(host, run, log, settings, cell)
    finally:
        if holds_before is not None:
            holds_after = controller_servo_holds(host)
            if holds_after is not None:
                log.stats["servoj.controller_holds"] = holds_after - holds_before
                log.event(
                    "holds",
                    f"the controller counted {holds_after - holds_before} "
                    "holds (ticks without a new servo target) in the stream",
                )


def _stream_servoj(host: str, run: CheckedTrajectory, log: RunLog,
                   settings: StreamSettings, cell: CellSetup | None) -> int:  # fmt: skip
    sup = _Supervisor(host, run, log, settings)
    with tempfile.TemporaryDirectory(prefix="urtraj-servoj-") as tmp:
        q_path, job_path = Path(tmp) / "q.npy", Path(tmp) / "job.json"
        np.save(q_path, run.trajectory.q_rad)
        job = {"host": host, "q_path": str(q_path), "period_s": run.trajectory.sample_period_s,
               "settings": asdict(settings),
               "cell": None if cell is None or cell.is_bare else asdict(cell)}  # fmt: skip
        job_path.write_text(json.dumps(job), encoding="utf-8")
        read_fd, write_fd = os.pipe()
        cmd = [sys.executable, "-m", "drivers.stream.servoj_worker", str(job_path), str(write_fd)]
        try:
            proc = subprocess.Popen(cmd, pass_fds=(write_fd,), stderr=subprocess.PIPE,
                                    start_new_session=True, env=_worker_env())  # fmt: skip
        finally:
            os.close(write_fd)
        stderr_lines: list[bytes] = []
        err_stream = proc.stderr
        threads = [
            threading.Thread(target=sup.read, args=(os.fdopen(read_fd, encoding="ascii"),),
                             daemon=True),
            threading.Thread(target=lambda: stderr_lines.extend(err_stream or ()),
                             daemon=True),
        ]  # fmt: skip
        for t in threads:
            t.start()
        try:
            sup.supervise(proc)
            try:
                returncode: int | None = proc.wait(timeout=EXIT_GRACE_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                returncode = proc.wait()
        except _Abandoned:
            returncode = proc.returncode
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        for t in threads:
            t.join(timeout=1.0)
    stderr = b"".join(stderr_lines).decode("utf-8", errors="replace")
    return sup.result(returncode, stderr)
