"""Stream setpoints through RTDE input registers to the project's look-ahead setpoint program.

The program (:func:`urscript.lookahead_program.render_lookahead_program`) and its register
protocol are documented in :mod:`urscript.lookahead_program`; this module is the client side,
over :class:`drivers.stream.rtde_client.RtdeClient`:

0. if the joints are not at the first sample: run a ``movej``-only program (no ``servoj``, so
   nothing but the plan's samples is ever servoed) through
   :func:`drivers.stream.program_upload.run_program`;
1. start the input stream with ``command = WAIT`` and a fresh ``session``; upload the program
   and wait for ``state == READY`` with the session echoed;
2. paced by the controller: for every output package (one per control period; a late read
   drains to the newest), send ONE input package with ``first = written`` (the program's
   count of stored samples in that package) and the next samples, up to P per package and
   never more than ``lookahead_samples`` ahead of ``consumed``; ``LAST`` once the package
   reaches the final sample. The client never sleeps to time a setpoint: the program executes
   one buffered sample per control period, so a late package only lowers the buffer level;
3. the program ends by itself after the last sample (``state == DONE``).

Delivery statistics (:class:`DeliveryStats`, in the run's events and metadata): the program's
minimum buffer level, the controller periods the client did not answer (late packets, from the
controller's ``timestamp``), and the client's lead over the controller (samples sent ahead of
the one executing, as a time).

The run aborts (program stopped with ``ABORT`` plus ``stopj``/dashboard ``stop``) on a
protective stop, a program that stopped early (REJECTED, watchdog), a dropped connection, a
deviation from the plan, or Ctrl-C; an UNDERFLOW (buffer empty before the last sample) is
stopped by the program itself with a deceleration ramp and aborts the run at that sample.
"""

from __future__ import annotations

import dataclasses
import math
import random
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.errors import DriverError
from drivers.record.run_recording import RunLog, now_ns
from drivers.stream.cell import CellSetup
from drivers.stream.preflight import (
    CheckedTrajectory,
    check_controller_ready,
    check_start_distance,
)
from drivers.stream.program_upload import (
    PLAYING,
    STATE_FIELDS,
    ProgramRunSettings,
    run_program,
    send_script,
    status_from_outputs,
    stop_robot,
)
from drivers.stream.rtde_client import RtdeClient, RtdeConnectionLost
from drivers.stream.settings import StreamSettings
from drivers.stream.stream_run import StreamAborted
from planner.trajectory import Trajectory

WAIT, STREAM, LAST, ABORT = 0, 1, 2, 3
READY, STREAMING, STATE_DONE, UNDERFLOW, REJECTED, ABORTED = 1, 2, 3, 4, 5, 6
STATE_NAMES = {1: "READY", 2: "STREAMING", 3: "DONE", 4: "UNDERFLOW", 5: "REJECTED",
               6: "ABORTED"}  # fmt: skip
DONE_WAIT_S = 0.5
"""How long an abort waits for the program to obey ABORT before stopping it from outside, s."""
UNDERFLOW_WAIT_S = 10.0
"""Longest wait for the program's own underflow ramp and stop, s."""


class RegisterProgramError(DriverError):
    """The setpoint program did not become ready (or ended in an unexpected state)."""


@dataclass(frozen=True)
class DeliveryStats:
    """How well the client kept the program's buffer filled during one register stream.

    Attributes:
        lookahead_samples: the program's buffer size, samples.
        buffer_min_samples: lowest buffer level the program saw while streaming (before the
            final package), samples (0 after an underflow).
        late_packets: controller periods whose output package the client did not answer
            (gaps in the answered ``timestamp`` sequence), count.
        lead_min_s, lead_p50_s, lead_p99_s, lead_max_s: the client's lead over the
            controller at each answered package while streaming: the samples the program held
            ahead of the one executing (``written - consumed`` in that output package) times
            the period, s; the minimum is the margin left.
        packages: output packages answered.
    """

    lookahead_samples: int
    buffer_min_samples: int
    late_packets: int
    lead_min_s: float
    lead_p50_s: float
    lead_p99_s: float
    lead_max_s: float
    packages: int

    @classmethod
    def from_samples(cls, lookahead: int, buffer_min: int, late: int, lead_samples: Any,
                     period_s: float, packages: int) -> DeliveryStats:  # fmt: skip
        """From the per-package leads ``lead_samples`` (K,), samples."""
        lead = np.asarray(lead_samples, dtype=float) * period_s
        q = np.percentile(lead, [0, 50, 99, 100]) if lead.size else np.zeros(4)
        return cls(lookahead, buffer_min, late, float(q[0]), float(q[1]), float(q[2]),
                   float(q[3]), packages)  # fmt: skip

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def text(self) -> str:
        lead = "/".join(
            f"{x * 1e3:.1f}"
            for x in (self.lead_min_s, self.lead_p50_s, self.lead_p99_s, self.lead_max_s)
        )
        return (f"buffer minimum {self.buffer_min_samples} of {self.lookahead_samples} "
                f"samples, {self.late_packets} late packets, lead min/p50/p99/max {lead} ms "
                f"over {self.packages} packages")  # fmt: skip


def approach_program(q_rad: Any, *, speed_rad_s: float, accel_rad_s2: float,
                     cell: CellSetup | None = None) -> str:  # fmt: skip
    """A program that only ``movej``s to ``q_rad`` (6,) rad: no ``servoj``, so the approach
    commands no setpoint of the plan (the stream itself executes sample 0). It sets ``cell``'s
    TCP and payload first."""
    from urscript.parameters import format_float
    from urscript.servoj_program import header_block

    q = ", ".join(format_float(float(x)) for x in q_rad)
    header = header_block([("", "urtraj approach: move to the first sample of a register "
                                "stream")])  # fmt: skip
    setup = "".join(f"\n  {line}" for line in ([] if cell is None else cell.program_lines()))
    return (f"def urtraj_approach():\n{header}{setup}\n  movej([{q}], "
            f"a={format_float(accel_rad_s2)}, v={format_float(speed_rad_s)})\nend\n")  # fmt: skip


def approach(host: str, traj: Trajectory, log: RunLog, *, settings: StreamSettings,
             frequency_hz: float, cell: CellSetup | None = None) -> None:  # fmt: skip
    """Move to the first sample with a ``movej`` program, if needed."""
    source = approach_program(traj.q_rad[0], speed_rad_s=min(settings.approach_speed_rad_s, 1.05),
                              accel_rad_s2=min(settings.approach_accel_rad_s2, 1.4),
                              cell=cell)  # fmt: skip
    sub = RunLog(way=log.way, command_name="approach")
    try:
        run_program(host, source, sub, n_samples=1, period_s=traj.sample_period_s,
                    settings=ProgramRunSettings(motion_timeout_s=60.0),
                    frequency_hz=frequency_hz)  # fmt: skip
    finally:
        log.events.extend(sub.events)
        log.actual.extend(sub.actual)


def stream_registers(host: str, run: CheckedTrajectory, log: RunLog,
                     settings: StreamSettings, cell: CellSetup | None = None) -> int:  # fmt: skip
    """Stream ``run.trajectory`` through the registers; returns the setpoints sent (N when
    complete). The look-ahead program sets ``cell``'s TCP and payload before it moves."""
    from urscript.lookahead_program import LookaheadRegisters, render_lookahead_program

    traj = run.trajectory
    controller = run.controller.name
    control_period_s = run.control_period_s
    regs = LookaheadRegisters(settings.register_base, run.controller.rtde_registers)
    frequency_hz = 1.0 / control_period_s
    program = render_lookahead_program(
        controller=controller, capacity=settings.lookahead_for(control_period_s),
        register_base=settings.register_base, lookahead_time_s=settings.lookahead_time_s,
        gain=settings.gain, tool=None if cell is None else cell.tool_setup(),
    )  # fmt: skip
    with RtdeClient(host) as probe:
        probe.setup_outputs(STATE_FIELDS, frequency_hz)
        probe.start()
        status = status_from_outputs(probe.receive())
    check_controller_ready(status)
    if check_start_distance(status.actual_q_rad, traj.q_rad[0]).max_abs_rad > 1e-6:
        approach(host, traj, log, settings=settings, frequency_hz=frequency_hz, cell=cell)
    with RtdeClient(host) as client:
        client.setup_outputs(STATE_FIELDS + regs.output_fields, frequency_hz)
        recipe = client.setup_inputs(regs.input_fields)
        client.start()
        session = _Session(host, client, recipe, regs, traj, log, settings)
        return session.run(program)


class _Session:
    """One register-streaming run over a connected, started client."""

    def __init__(self, host: str, client: RtdeClient, recipe: Any, regs: Any, traj: Trajectory,
                 log: RunLog, settings: StreamSettings) -> None:  # fmt: skip
        self.host, self.client, self.recipe, self.regs = host, client, recipe, regs
        self.traj, self.log, self.settings = traj, log, settings
        self.per = regs.setpoints_per_package
        self.q_names = [[f"input_double_register_{r}" for r in regs.double_registers(j)]
                        for j in range(self.per)]  # fmt: skip
        self.first_name = f"input_int_register_{regs.first}"
        self.count_name = f"input_int_register_{regs.count}"
        self.cmd_name = f"input_int_register_{regs.command}"
        self.session_name = f"input_int_register_{regs.session}"
        out = [
            f"output_int_register_{i}"
            for i in (regs.written, regs.consumed, regs.state, regs.min_level, regs.session_echo)
        ]
        self.written_name, self.consumed_name, self.state_name, self.min_name = out[:4]
        self.echo_name = out[4]
        self.session = random.randint(1, 2**30)
        self.rows = traj.q_rad.tolist()
        self.filler = self.rows[0]
        self.first, self.count, self.cmd = 0, 0, WAIT
        self.sent_hi = 0  # samples sent at least once
        self.late = 0
        self.leads: list[int] = []
        self.capacity = settings.lookahead_for(traj.sample_period_s)
        self.buffer_min = self.capacity
        self.stats: DeliveryStats | None = None

    def _send(self, first: int, count: int, cmd: int) -> None:
        values: dict[str, object] = {}
        for j in range(self.per):
            row = self.rows[first + j] if j < count else self.filler
            values.update(zip(self.q_names[j], row, strict=True))
        values[self.first_name], values[self.count_name] = first, count
        values[self.cmd_name], values[self.session_name] = cmd, self.session
        self.client.send(self.recipe, values)
        self.first, self.count, self.cmd = first, count, cmd

    def _tick(self) -> dict[str, object]:
        values, _ = self.client.receive_latest()
        self.log.actual.append((now_ns(), values["actual_q"], values["target_q"],  # type: ignore[arg-type]
                                values["target_qd"]))  # type: ignore[arg-type]  # fmt: skip
        return values

    def _int(self, values: dict[str, object], name: str) -> int:
        return int(values[name])  # type: ignore[call-overload]

    def _abort(self, reason: str, detail: str, sample: int) -> StreamAborted:
        stop = ""
        try:
            self._send(self.first, 0, ABORT)
            stop = "ABORT sent"
            if reason in ("interrupted", "deviation") and self._wait_program_end(DONE_WAIT_S):
                stop += ", the program stopped the arm (stopj)"
            elif reason == "underflow":
                stop = "the program ramped the arm down and stopped (stopj)"
            else:
                stop += ", " + stop_robot(self.host)
        except RtdeConnectionLost:
            stop = stop_robot(self.host) if not stop else stop + ", " + stop_robot(self.host)
        self._record_stats()
        self.log.event("abort", f"{reason}: {detail}; {stop}")
        self.log.stream_end_ns = self.log.stream_end_ns or now_ns()
        return StreamAborted(reason, detail, way=self.log.way, sample=sample,
                             n_samples=self.traj.n_samples, period_s=self.traj.sample_period_s,
                             stop_sent=stop)  # fmt: skip

    def _wait_program_end(self, timeout_s: float) -> bool:
        """True once the program has stopped (within ``timeout_s``); keeps feeding it."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            values = self._tick()
            self._send(self.first, 0, self.cmd)
            if self._int(values, "runtime_state") != PLAYING:
                return True
        return False

    def _record_stats(self) -> None:
        if self.stats is not None:
            return
        self.stats = DeliveryStats.from_samples(
            self.capacity, self.buffer_min, self.late, self.leads,
            self.traj.sample_period_s, len(self.leads),
        )  # fmt: skip
        self.log.stats.update({f"delivery.{k}": v for k, v in self.stats.as_dict().items()})
        self.log.event("delivery", self.stats.text())

    def run(self, program: str) -> int:
        try:
            try:
                self._handshake(program)
                return self._stream()
            except RtdeConnectionLost as exc:
                raise self._abort("dropped", str(exc), self.sent_hi) from None
        except KeyboardInterrupt:
            raise self._abort("interrupted", "interrupted (Ctrl-C)", self.sent_hi) from None

    def _handshake(self, program: str) -> None:
        self._tick()
        self._send(0, 0, WAIT)
        send_script(self.host, program)
        self.log.event("program_sent", f"RTDE look-ahead program, registers base "
                                       f"{self.regs.base}, {self.per} setpoints per package, "
                                       f"buffer {self.capacity} samples, "
                                       f"session {self.session}")  # fmt: skip
        deadline = time.monotonic() + self.settings.ready_timeout_s
        while True:
            values = self._tick()
            self._send(0, 0, WAIT)
            state, echo = self._int(values, self.state_name), self._int(values, self.echo_name)
            if state == READY and echo == self.session and \
                    self._int(values, "runtime_state") == PLAYING:  # fmt: skip
                self.log.event("program_ready", f"state READY, session {echo}")
                return
            if time.monotonic() > deadline:
                raise RegisterProgramError(
                    f"the setpoint program did not report READY with session {self.session} "
                    f"within {self.settings.ready_timeout_s:g} s (state {state}, session "
                    f"{echo}, runtime_state {values['runtime_state']})"
                )

    def _stream(self) -> int:
        traj, log, settings = self.traj, self.log, self.settings
        q_plan, n = traj.q_rad, traj.n_samples
        capacity = self.capacity
        period_s = traj.sample_period_s
        window = int(math.ceil((settings.lookahead_time_s + 0.05) / period_s)) + 2
        log.stream_start_ns = now_ns()
        log.event("stream_start", f"register look-ahead setpoints: {n} samples, buffer "
                                  f"{capacity} samples")  # fmt: skip
        last_ts: float | None = None
        while True:
            values = self._tick()
            ts = float(values["timestamp"])  # type: ignore[arg-type]
            if last_ts is not None:
                self.late += max(0, int(round((ts - last_ts) / period_s)) - 1)
            last_ts = ts
            status = status_from_outputs(values)
            state = self._int(values, self.state_name)
            written = self._int(values, self.written_name)
            consumed = self._int(values, self.consumed_name)
            if state in (STREAMING, UNDERFLOW):
                self.buffer_min = min(self.buffer_min, self._int(values, self.min_name))
            if status.protective_stopped:
                raise self._abort("protective_stop", "the controller raised a protective stop",
                                  consumed)  # fmt: skip
            if state == UNDERFLOW:
                log.stream_end_ns = now_ns()
                self._wait_program_end(UNDERFLOW_WAIT_S)
                raise self._abort("underflow", f"the program's buffer ran empty at sample "
                                  f"{consumed} (the client fell {capacity} samples behind); "
                                  "no setpoint was invented", consumed)  # fmt: skip
            if state == STATE_DONE or status.runtime_state != PLAYING:
                if state == STATE_DONE and consumed == n:
                    break
                raise self._abort("program_stopped", "the setpoint program stopped (state "
                                  f"{STATE_NAMES.get(state, state)}, runtime_state "
                                  f"{status.runtime_state}) after {consumed} samples",
                                  consumed)  # fmt: skip
            actual = np.asarray(values["actual_q"])
            k = max(consumed - 1, 0)
            lo = max(0, k - window)
            dev = float(np.min(np.max(np.abs(q_plan[lo : k + 1] - actual), axis=1)))
            if dev > settings.max_deviation_rad:
                raise self._abort("deviation", f"actual_q is {dev:.4f} rad from the plan",
                                  consumed)  # fmt: skip
            # one package per output package, starting where the program's buffer ends
            first = min(written, n)
            count = max(0, min(self.per, n - first, consumed + capacity - first))
            self._send(first, count, LAST if first + count == n else STREAM)
            if first + count > self.sent_hi:
                sent_ns = now_ns()
                for k_new in range(max(first, self.sent_hi), first + count):
                    log.sent.append((sent_ns, k_new, self.rows[k_new], {"package_first": first}))
                self.sent_hi = first + count
            if state == STREAMING and written < n:  # (the buffer drains after the last one)
                self.leads.append(written - consumed)
        log.stream_end_ns = now_ns()
        self._record_stats()
        self.log.event("stream_end", f"{n} of {n} setpoints executed, program state DONE")
        return n
