"""The look-ahead RTDE setpoint program: the client keeps a ring buffer in the program filled
ahead of time; the program executes exactly one buffered setpoint per control period.

Register layout (``b`` = ``register_base``, default 24; UR reserves registers 0-23 for
fieldbus/PLC use and leaves 24-47 to RTDE clients)::

    client -> robot (RTDE inputs; all in ONE input recipe, one package per output package)
      input_double_register_b+6j .. b+6j+5   setpoint j of the package (j = 0 .. P-1), rad
      input_int_register_b+0                 first: sample index of setpoint 0 of the package
      input_int_register_b+1                 count: valid setpoints in the package, 0 .. P
      input_int_register_b+2                 command: 0 WAIT, 1 STREAM, 2 LAST, 3 ABORT
                                             (LookaheadCommand); watched by the RTDE watchdog
      input_int_register_b+3                 session: a fresh value per run (read at start)
    robot -> client (RTDE outputs)
      output_int_register_b+0                written: samples stored so far (next index wanted)
      output_int_register_b+1                consumed: samples executed so far; after an
                                             UNDERFLOW, the index of the missing sample
      output_int_register_b+2                state: 1 READY, 2 STREAMING, 3 DONE, 4 UNDERFLOW,
                                             5 REJECTED, 6 ABORTED     (LookaheadState)
      output_int_register_b+3                minimum buffer level seen while streaming, samples
      output_int_register_b+4                session echo
      output_int_register_b+5                setpoint source of the servoj targets commanded
                                             from now on: 0 none yet, 1 plan samples, 3 the
                                             underflow stop ramp (urscript.setpoint_source)

``P`` (setpoints per package) is ``min(MAX_SETPOINTS_PER_PACKAGE, (R - b) // 6)`` with ``R``
the controller generation's register budget (:attr:`planner.controllers.ControllerGeneration.
rtde_registers`, 48 on CB3 and e-Series): with b = 24, four setpoints in doubles 24-47.

Protocol:

1. The client starts its input stream (``command = WAIT``, ``session = S``), uploads the program
   and waits for ``state == READY`` with ``session echo == S``.
2. Every output package (one per control period, paced by the controller), the client sends
   ``first = written`` (as last reported) and the next ``count`` samples from there, at most P
   and never past ``consumed + capacity``; ``command = LAST`` once the package reaches the
   final sample (``total = first + count``), else ``STREAM``. The program stores the samples of
   a package it does not hold yet (``first <= written``; packages are idempotent, so a
   re-sent or late one is harmless, and a package with ``first > written`` is ignored).
3. The program starts executing once the buffer is full (``capacity`` samples, or all samples
   when LAST came first), then runs one ``servoj(q_k, t=<period>)`` per control period, in
   sample order, and ends with ``stopj`` and ``state == DONE`` after the last sample.
4. A late package lowers the buffer level and changes nothing else. An empty buffer before the
   last sample is an UNDERFLOW: the program decelerates along the last commanded direction
   (``ramp_decel_rad_s2``, from the last step's velocity to rest), stops and reports
   ``state = UNDERFLOW`` with the missing sample's index in ``consumed``. It never invents a
   setpoint of the plan: the ramp's targets are declared ``STOP_RAMP`` in the source register
   (written before the first of them; plan samples are declared ``PLAN`` when streaming
   starts), and the header names that register (:mod:`urscript.setpoint_source`), so the
   mock's recording tells every ramp setpoint from a plan sample.

Other stops (each then ``stopj(stopj_decel_rad_s2)``): ABORT from the client; REJECTED for a
setpoint farther than ``max_joint_speed_rad_s`` x period from the previous target; the RTDE
watchdog (no input package for ``1 / watchdog_min_frequency_hz`` s, chosen longer than the
buffer so a paused client meets UNDERFLOW first; the program disarms it during the ramp).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from .controllers import get_controller
from .parameters import (
    STOPJ_DECEL_RANGE_RAD_S2,
    ServoSettings,
    check_int_range,
    check_range,
    format_float,
)
from .render import render_template
from .servoj_program import header_block, program_function_name
from .setpoint_source import DIRECTIVE_KEY, SetpointSource, directive_value
from .tool_setup import ToolSetup

MAX_SETPOINTS_PER_PACKAGE = 4
"""Setpoints per input package at most (24 double registers, 24-47)."""
CAPACITY_RANGE = (2, 1000)
"""Ring buffer size, setpoints."""
INPUT_INTS = 4
OUTPUT_INTS = 6
WATCHDOG_MARGIN_S = 0.2
"""The watchdog fires this long after the buffer (at most) would have run empty, s."""


class LookaheadCommand(IntEnum):
    """Values of ``input_int_register_<b+2>``."""

    WAIT = 0
    STREAM = 1
    LAST = 2
    ABORT = 3


class LookaheadState(IntEnum):
    """Values of ``output_int_register_<b+2>``."""

    READY = 1
    STREAMING = 2
    DONE = 3
    UNDERFLOW = 4
    REJECTED = 5
    ABORTED = 6


@dataclass(frozen=True)
class LookaheadRegisters:
    """Register numbers of the look-ahead protocol (module docstring).

    Attributes:
        base: first register number b.
        rtde_registers: registers per type and direction of the controller generation.
    """

    base: int = 24
    rtde_registers: int = 48

    def __post_init__(self) -> None:
        check_int_range("register_base", self.base, 0, self.rtde_registers - 6)

    @property
    def setpoints_per_package(self) -> int:
        """P: setpoints one input package carries."""
        return min(MAX_SETPOINTS_PER_PACKAGE, (self.rtde_registers - self.base) // 6)

    def double_registers(self, j: int) -> tuple[int, ...]:
        """``input_double_register`` numbers of setpoint ``j`` of a package (6)."""
        start = self.base + 6 * j
        return tuple(range(start, start + 6))

    @property
    def first(self) -> int:
        return self.base

    @property
    def count(self) -> int:
        return self.base + 1

    @property
    def command(self) -> int:
        return self.base + 2

    @property
    def session(self) -> int:
        """Input (session) and output (session echo) int register."""
        return self.base + 3

    @property
    def written(self) -> int:
        return self.base

    @property
    def consumed(self) -> int:
        return self.base + 1

    @property
    def state(self) -> int:
        return self.base + 2

    @property
    def min_level(self) -> int:
        return self.base + 3

    @property
    def session_echo(self) -> int:
        return self.base + 4

    @property
    def source(self) -> int:
        """Output int register of the setpoint source (:class:`SetpointSource`)."""
        return self.base + 5

    @property
    def input_fields(self) -> tuple[str, ...]:
        """RTDE input recipe: 6 P doubles, then first, count, command, session (INT32)."""
        doubles = tuple(
            f"input_double_register_{r}"
            for j in range(self.setpoints_per_package)
            for r in self.double_registers(j)
        )
        ints = (self.first, self.count, self.command, self.session)
        return doubles + tuple(f"input_int_register_{i}" for i in ints)

    @property
    def output_fields(self) -> tuple[str, ...]:
        """RTDE output recipe: written, consumed, state, min level, session echo, setpoint
        source (INT32)."""
        outs = (self.written, self.consumed, self.state, self.min_level, self.session_echo,
                self.source)  # fmt: skip
        return tuple(f"output_int_register_{i}" for i in outs)


def watchdog_frequency_hz(capacity: int, control_period_s: float) -> float:
    """The watchdog rate for a buffer of ``capacity`` setpoints, Hz: it expires
    :data:`WATCHDOG_MARGIN_S` after a full buffer would have run empty."""
    return 1.0 / (capacity * control_period_s + WATCHDOG_MARGIN_S)


def render_lookahead_program(
    *,
    controller: str,
    capacity: int,
    name: str = "rtde_lookahead",
    register_base: int = 24,
    lookahead_time_s: float = 0.1,
    gain: float = 300,
    max_joint_speed_rad_s: float = 3.15,
    ramp_decel_rad_s2: float = 4.0,
    stopj_decel_rad_s2: float = 2.0,
    tool: ToolSetup | None = None,
) -> str:
    """The URScript look-ahead setpoint program (protocol in the module docstring).

    Args:
        controller: ``"cb3"`` or ``"e-series"``; sets servoj's ``t`` and the register budget.
        capacity: ring buffer size, setpoints, 2-1000 (the client's look-ahead).
        register_base: first register b (module docstring); P >= 1 setpoints must fit.
        lookahead_time_s, gain: servoj parameters (0.03-0.2 s, 100-2000).
        max_joint_speed_rad_s: largest accepted joint step per period, as a speed, rad/s.
        ramp_decel_rad_s2: deceleration of the underflow ramp, rad/s^2, 0.1-10.
        stopj_decel_rad_s2: stopj deceleration at the end, rad/s^2, 0.1-10.
        tool: the TCP and payload (:class:`urscript.tool_setup.ToolSetup`), set before the
            program moves; None: not set.

    Raises:
        ExportParameterError: a parameter is out of range; the message names value and unit.
    """
    ctrl = get_controller(controller)
    regs = LookaheadRegisters(register_base, ctrl.rtde_registers)
    check_int_range("capacity", capacity, *CAPACITY_RANGE)
    servo = ServoSettings(lookahead_time_s=lookahead_time_s, gain=gain)
    period = ctrl.control_period_s
    speed = check_range("max_joint_speed", max_joint_speed_rad_s, 0.1, 6.3, "rad/s")
    ramp = check_range("ramp_decel", ramp_decel_rad_s2, *STOPJ_DECEL_RANGE_RAD_S2, "rad/s^2")
    decel = check_range("stopj_decel", stopj_decel_rad_s2, *STOPJ_DECEL_RANGE_RAD_S2, "rad/s^2")
    f_hz = watchdog_frequency_hz(capacity, period)
    per = regs.setpoints_per_package
    function_name = program_function_name(name)
    header = header_block(
        [
            ("", "urtraj look-ahead setpoint program; do not edit; protocol: "
                 "urscript/lookahead_program.py"),
            ("controller", ctrl.summary),
            ("in", f"input_double_register_{regs.base}..{regs.base + 6 * per - 1} = {per} "
                   f"setpoints (rad); input_int_register_{regs.first}/{regs.count}/"
                   f"{regs.command}/{regs.session} = first, count, command (0 wait, 1 stream, "
                   "2 last, 3 abort), session"),
            ("out", f"output_int_register_{regs.written}/{regs.consumed}/{regs.state}/"
                    f"{regs.min_level}/{regs.session_echo} = written, consumed, state (1 ready,"
                    " 2 streaming, 3 done, 4 underflow, 5 rejected, 6 aborted), minimum buffer "
                    "level, session"),
            (DIRECTIVE_KEY, directive_value(regs.source)),
            ("buffer", f"{capacity} setpoints ({capacity * period:g} s); watchdog "
                       f"{f_hz:.4g} Hz; underflow ramp {ramp:g} rad/s^2"),
        ]
    )  # fmt: skip
    empty = "[" + ", ".join(["[0, 0, 0, 0, 0, 0]"] * capacity) + "]"
    values = {
        "function_name": function_name,
        "header": header,
        "per_package": str(per),
        "capacity": str(capacity),
        "empty_buffer": empty,
        "double_base": str(regs.base),
        "first_register": str(regs.first),
        "count_register": str(regs.count),
        "command_register": str(regs.command),
        "session_register": str(regs.session),
        "written_register": str(regs.written),
        "consumed_register": str(regs.consumed),
        "state_register": str(regs.state),
        "min_level_register": str(regs.min_level),
        "session_echo_register": str(regs.session_echo),
        "source_register": str(regs.source),
        "source_plan": str(int(SetpointSource.PLAN)),
        "source_stop_ramp": str(int(SetpointSource.STOP_RAMP)),
        "watchdog_min_frequency_hz": format_float(f_hz),
        "control_period_s": format_float(period),
        "lookahead_time_s": format_float(servo.lookahead_time_s),
        "gain": format_float(servo.gain),
        "max_step_rad": format_float(speed * period),
        "ramp_decel_rad_s2": format_float(ramp),
        "ramp_step_rad": format_float(ramp * period * period),
        "stopj_decel_rad_s2": format_float(decel),
        **{f"command_{c.name.lower()}": str(int(c)) for c in LookaheadCommand
           if c != LookaheadCommand.WAIT},
        **{f"state_{s.name.lower()}": str(int(s)) for s in LookaheadState},
    }  # fmt: skip
    setup = [] if tool is None else tool.lines()
    values["header"] += "".join(f"\n  {line}" for line in setup)
    return render_template("rtde_lookahead.script", values)
