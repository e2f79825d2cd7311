"""The RTDE setpoint program: a URScript control loop that servos to setpoints streamed
over RTDE, one per control period.

Register protocol (``b`` = ``register_base``, default 24; valid 0-40; UR reserves 0-23 for
fieldbus/PLC use and leaves 24-47 to external RTDE clients)::

    client -> robot (RTDE inputs; send all eight in ONE input recipe, every control period)
      input_double_register_b+0 .. b+5   setpoint q, rad: base, shoulder, elbow, wrist 1-3
      input_int_register_b+6             sequence number (int32); watched by the RTDE watchdog
      input_int_register_b+7             command: 0 WAIT, 1 SERVO, 2 DONE   (RtdeCommand)
    robot -> client (RTDE outputs)
      output_int_register_b+6            echo: sequence number of the last executed setpoint
      output_int_register_b+7            state: 1 READY, 2 SERVOING, 3 DONE, 4 STALE,
                                         5 REJECTED                       (RtdeProgramState)
      output_int_register_b+0            setpoint source of the servoj targets commanded from
                                         now on: 1 the client's setpoints, 2 extrapolations
                                         (urscript.setpoint_source, declared in the header)

With the default base: doubles 24-29, input ints 30 (sequence) and 31 (command), output ints
30 (echo), 31 (state) and 24 (setpoint source). Nothing else is read or written.

Handshake, client side:

1. Before uploading the program, start the RTDE input stream with ``command = 0`` (WAIT),
   ``sequence = S0`` (a fresh value per run, e.g. random in 1..2**30) and the setpoint equal
   to the robot's actual joint positions. Keep sending every period from now on: the program
   arms ``rtde_set_watchdog("input_int_register_<b+6>", f, "stop")`` first thing and is
   stopped by the controller when the sequence register is not updated at ``f`` Hz
   (``watchdog_min_frequency_hz``, default 10 Hz).
2. Upload the program and wait until ``state == 1`` (READY) and ``echo == S0``; the echo
   check tells this run from a previous one that left READY behind.
3. Every control period k = 1, 2, ...: write setpoint q_k, ``sequence = S0 + k`` (int32
   wrap-around is fine: any change counts as new) and ``command = 1`` (SERVO). The first
   setpoint must be the robot's actual position within ``max_joint_speed_rad_s`` x period.
   Each tick the program reads the registers; a changed sequence with SERVO is executed with
   one ``servoj(q, t=<period>, lookahead_time, gain)``, echoed, and ``state`` becomes 2.
   Compare the echo with what you sent: a gap means a setpoint was overwritten before the
   controller saw it (you sent two within one tick).
4. After the last setpoint (at rest), write ``command = 2`` (DONE). The program calls
   ``stopj`` and sets ``state = 3``, then ends.

Robot-side stops, each followed by ``stopj(stopj_decel_rad_s2)`` and a final ``state``:

- DONE (3): command 2 seen (at any time, also while READY).
- STALE (4): while servoing, the sequence did not change (or the command was not 1) for more
  than ``max_stale_ticks`` consecutive ticks. During those ticks the program keeps servoing
  towards a target extrapolated at the last setpoint's velocity (as UR's external_control
  script does), so one late packet costs no jump.
- REJECTED (5): a new setpoint lies more than ``max_joint_speed_rad_s`` x period from the
  previous target (from the actual position for the first one) on some joint; nothing moves
  towards it.
- Watchdog: no RTDE input update for 1/f s stops the program (controller action "stop");
  ``state`` then keeps its last value (1 or 2), so treat "program not running and state in
  {1, 2}" as a watchdog stop.

Before the first SERVO the program only ``sync()``s; it never moves on its own.
"""

from __future__ import annotations

import math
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

#: Highest register base: the program uses registers base .. base + 7 (0-47 exist).
MAX_REGISTER_BASE = 40
#: Default stale limit as a time, s; converted to whole control ticks.
DEFAULT_MAX_STALE_S = 0.05


class RtdeCommand(IntEnum):
    """Values of ``input_int_register_<base+7>`` written by the client."""

    WAIT = 0
    SERVO = 1
    DONE = 2


class RtdeProgramState(IntEnum):
    """Values of ``output_int_register_<base+7>`` written by the program."""

    READY = 1
    SERVOING = 2
    DONE = 3
    STALE = 4
    REJECTED = 5


@dataclass(frozen=True)
class RtdeRegisters:
    """Register numbers of the setpoint protocol for one ``base`` (see the module docstring).

    Attributes:
        base: first register number, 0-40.
    """

    base: int = 24

    def __post_init__(self) -> None:
        check_int_range("register_base", self.base, 0, MAX_REGISTER_BASE)

    @property
    def setpoint_double_registers(self) -> tuple[int, ...]:
        """``input_double_register`` numbers of q[0..5], rad."""
        return tuple(range(self.base, self.base + 6))

    @property
    def sequence_input_int_register(self) -> int:
        """``input_int_register`` number of the sequence number."""
        return self.base + 6

    @property
    def command_input_int_register(self) -> int:
        """``input_int_register`` number of the command (:class:`RtdeCommand`)."""
        return self.base + 7

    @property
    def echo_output_int_register(self) -> int:
        """``output_int_register`` number of the last executed sequence number."""
        return self.base + 6

    @property
    def state_output_int_register(self) -> int:
        """``output_int_register`` number of the state (:class:`RtdeProgramState`)."""
        return self.base + 7

    @property
    def source_output_int_register(self) -> int:
        """``output_int_register`` number of the setpoint source (:class:`SetpointSource`)."""
        return self.base

    @property
    def watchdog_variable(self) -> str:
        """The RTDE input name given to ``rtde_set_watchdog``."""
        return f"input_int_register_{self.sequence_input_int_register}"

    @property
    def input_fields(self) -> tuple[str, ...]:
        """RTDE input recipe field names, in a recommended order (6 DOUBLE, 2 INT32)."""
        return tuple(f"input_double_register_{i}" for i in self.setpoint_double_registers) + (
            f"input_int_register_{self.sequence_input_int_register}",
            f"input_int_register_{self.command_input_int_register}",
        )

    @property
    def output_fields(self) -> tuple[str, ...]:
        """RTDE output recipe field names the client should subscribe to (2 INT32)."""
        return (
            f"output_int_register_{self.echo_output_int_register}",
            f"output_int_register_{self.state_output_int_register}",
        )


def render_rtde_program(
    *,
    controller: str,
    name: str = "rtde_setpoints",
    register_base: int = 24,
    lookahead_time_s: float = 0.1,
    gain: float = 300,
    watchdog_min_frequency_hz: float = 10.0,
    max_stale_ticks: int | None = None,
    max_joint_speed_rad_s: float = 3.15,
    stopj_decel_rad_s2: float = 2.0,
) -> str:
    """The URScript RTDE setpoint program (protocol in the module docstring).

    Args:
        controller: ``"cb3"`` (0.008 s) or ``"e-series"`` (0.002 s); sets servoj's ``t``.
        name: program name, sanitized into ``urtraj_<name>``.
        register_base: first register number ``b``, 0-40 (registers b..b+7 are used).
        lookahead_time_s: servoj lookahead_time, s, 0.03-0.2.
        gain: servoj gain, 100-2000.
        watchdog_min_frequency_hz: RTDE watchdog minimum update rate of the sequence register,
            Hz, 1 to the control rate.
        max_stale_ticks: ticks without a new setpoint tolerated while servoing, 1-1000; default
            ``ceil(0.05 s / period)`` (7 on CB3, 25 on e-Series).
        max_joint_speed_rad_s: largest accepted joint step per period, as a speed, rad/s,
            0.1-6.3.
        stopj_decel_rad_s2: stopj deceleration, rad/s^2, 0.1-10.

    Raises:
        ExportParameterError: a parameter is out of range; the message names value and unit.
    """
    ctrl = get_controller(controller)
    regs = RtdeRegisters(register_base)
    servo = ServoSettings(lookahead_time_s=lookahead_time_s, gain=gain)
    period = ctrl.control_period_s
    f_hz = check_range("watchdog_min_frequency", watchdog_min_frequency_hz, 1.0,
                       ctrl.control_rate_hz, "Hz")  # fmt: skip
    if max_stale_ticks is None:
        max_stale_ticks = math.ceil(DEFAULT_MAX_STALE_S / period - 1e-9)
    stale = check_int_range("max_stale_ticks", max_stale_ticks, 1, 1000)
    speed = check_range("max_joint_speed", max_joint_speed_rad_s, 0.1, 6.3, "rad/s")
    decel = check_range("stopj_decel", stopj_decel_rad_s2, *STOPJ_DECEL_RANGE_RAD_S2, "rad/s^2")
    function_name = program_function_name(name)
    max_step = speed * period
    q_regs = regs.setpoint_double_registers
    header = header_block(
        [
            ("", "urtraj RTDE setpoint program; do not edit; protocol: urscript/rtde_program.py"),
            ("controller", ctrl.summary),
            ("in", f"input_double_register_{q_regs[0]}..{q_regs[-1]} = setpoint q (rad)"),
            ("in", f"input_int_register_{regs.sequence_input_int_register} = sequence, "
                   f"input_int_register_{regs.command_input_int_register} = command "
                   "(0 wait, 1 servo, 2 done)"),
            ("out", f"output_int_register_{regs.echo_output_int_register} = last executed "
                    f"sequence, output_int_register_{regs.state_output_int_register} = state "
                    "(1 ready, 2 servoing, 3 done, 4 stale, 5 rejected)"),
            ("stops", f"watchdog {f_hz:g} Hz; stale after {stale} ticks; step above "
                      f"{format_float(max_step)} rad ({speed:g} rad/s) rejected"),
            (DIRECTIVE_KEY, directive_value(regs.source_output_int_register)),
        ]
    )  # fmt: skip
    values = {
        "function_name": function_name,
        "header": header,
        **{f"q{i}_register": str(r) for i, r in enumerate(q_regs)},
        "sequence_register": str(regs.sequence_input_int_register),
        "command_register": str(regs.command_input_int_register),
        "echo_register": str(regs.echo_output_int_register),
        "state_register": str(regs.state_output_int_register),
        "source_register": str(regs.source_output_int_register),
        "source_plan": str(int(SetpointSource.PLAN)),
        "source_extrapolation": str(int(SetpointSource.EXTRAPOLATION)),
        "watchdog_min_frequency_hz": format_float(f_hz),
        "control_period_s": format_float(period),
        "lookahead_time_s": format_float(servo.lookahead_time_s),
        "gain": format_float(servo.gain),
        "max_stale_ticks": str(stale),
        "max_step_rad": format_float(max_step),
        "stopj_decel_rad_s2": format_float(decel),
        **{f"command_{c.name.lower()}": str(int(c)) for c in RtdeCommand if c != RtdeCommand.WAIT},
        **{f"state_{s.name.lower()}": str(int(s)) for s in RtdeProgramState},
    }
    return render_template("rtde_setpoints.script", values)
