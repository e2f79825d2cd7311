"""Emulation of ur_rtde's uploaded control script (``def rtde_control(): ... end``).

The real script polls ``input_int_register_0`` (+24 with upper-range registers) once per tick:

* real-time commands (servoJ 11, servoL 24, speedJ 9, ...) are executed and
  ``output_int_register_0`` stays 1 (ready);
* any other command runs once; when it is done the script writes 2, waits for the client's
  clear (0) and writes 1 again; 255 ends the script.

The emulation mirrors that loop per control tick (:meth:`UrRtdeControlScript.step`). The list
of real-time command codes and the register offset are read from the uploaded script itself.
ur_rtde 1.6.5's ``kickWatchdog()`` writes ``input_int_register_0 = 0`` (observed on the
wire), so every package counts as a kick, as on the controller. Commands are also inspected
as they arrive (:meth:`UrRtdeControlScript.on_input`, packet level)
to record every setpoint exactly as received; servoJ/servoL setpoints are handed to
:meth:`mocks.controller.Controller.servo` right then (its safety check sees every setpoint of
the stream, not only the last one of each tick).

Every command id of ur_rtde 1.6.5 is either emulated or refused the way the controller fails a
script (a runtime error stops the program, ur_rtde's call returns False or raises): the table
is in :mod:`mocks.urrtde_commands`, which also runs the non-motion commands (kinematics, TCP,
payload, is_steady, ...). Path moves (``moveJ(path)``, command 45) run the path ur_rtde
injects into the uploaded script (:mod:`mocks.move_path`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Protocol

import numpy as np

from planner.errors import PlannerError

from .controller import Controller
from .motion import JointMove, LinearMove, SpeedMove, Stop, ToolSpeedMove
from .move_path import MovePathError, PathMove, PathWaypoint, parse_move_path
from .urrtde_commands import COMMANDS, CommandRefused, ScriptServices, refusal_reason

REALTIME_COMMANDS_DEFAULT = frozenset({24, 11, 9, 10, 6, 25, 26, 27, 38, 58})
COMMAND_NAMES = {cmd: spec.name for cmd, spec in COMMANDS.items()}
"""Name of every command id (the table of :mod:`mocks.urrtde_commands`)."""
SETPOINT_COMMANDS = frozenset({1, 2, 3, 4, 9, 10, 11, 12, 24})
"""Commands whose input_double_register_0..5 carry a joint or pose setpoint."""
SETPOINT_KIND = {1: "joints_rad", 2: "pose_m_rad", 3: "pose_m_rad", 4: "joints_rad",
                 9: "joint_speeds_rad_s", 10: "tcp_speed_m_rad_s", 11: "joints_rad",
                 12: "pose_m_rad", 24: "pose_m_rad"}  # fmt: skip
"""What the six recorded values of each setpoint command are (``q_rad`` holds them as sent)."""
_SERVO = ("speed", "acceleration", "t", "lookahead_time", "gain")
_MOVE = ("speed", "acceleration")
_SPEED = ("acceleration", "t")
PARAMETER_NAMES = {1: _MOVE, 2: _MOVE, 3: _MOVE, 4: _MOVE, 9: _SPEED, 10: _SPEED, 11: _SERVO,
                   12: ("speed", "acceleration", "blend"), 24: _SERVO}  # fmt: skip
"""Names under which input_double_register_6.. of each setpoint command are recorded."""
SERVO_J, SERVO_L, SPEED_J, FORCE_MODE, MOVE_PATH, STOP_SCRIPT = 11, 24, 9, 6, 45, 255
SPEED_L = 10
REALTIME_SERVICES = frozenset({26, 27, 38, 58})
"""Real-time getters answered every tick (getStepTime, ...History, ...Torques, ...Flange)."""
ASYNC_RUNNING = 32768
"""Bit 15 of ``output_int_register_2``: an asynchronous operation is running."""
PATH_COMMAND_NAMES = {"movej": "moveJ_path", "movel": "moveL_path", "movep": "moveP_path"}
"""Recorded command name of each waypoint of an injected path."""
READY, DONE = 1, 2
_SETPOINT_LAYOUTS = {
    cmd: (COMMAND_NAMES.get(cmd, f"cmd{cmd}"), SETPOINT_KIND[cmd], PARAMETER_NAMES.get(cmd, ()))
    for cmd in SETPOINT_COMMANDS
}
"""Recorded name, setpoint kind and parameter names of each setpoint command, looked up once
per package (a servo stream sends 500 a second)."""

_RT_LINE = re.compile(r"^\s*if\s+cmd\s*==\s*\d+(?:\s+or\s+cmd\s*==\s*\d+)+\s*:", re.MULTILINE)
# ur_rtde 1.6.5 substitutes the offset after the trailing comment, i.e. at the start of the
# next line: "global reg_offset_int = # int register offset\n0    global ..."
_OFFSET = re.compile(r"global\s+reg_offset_int\s*=\s*(?:#[^\n]*\n)?\s*(\d+)")


def is_ur_rtde_control_script(source: str) -> bool:
    """True for the control script ur_rtde uploads (``def rtde_control():``)."""
    return re.search(r"^def\s+rtde_control\s*\(\s*\)\s*:", source, re.MULTILINE) is not None


def parse_realtime_commands(source: str) -> frozenset[int]:
    """Real-time command codes from the main loop's ``if cmd == 24 or cmd == 11 ...`` line."""
    lines = _RT_LINE.findall(source)
    if not lines:
        return REALTIME_COMMANDS_DEFAULT
    best = max(lines, key=len)
    return frozenset(int(x) for x in re.findall(r"\d+", best))


def parse_register_offset(source: str) -> int:
    """The script's ``reg_offset_int`` (0, or 24 with FLAG_UPPER_RANGE_REGISTERS)."""
    match = _OFFSET.search(source)
    return int(match.group(1)) if match else 0


class CommandSink(Protocol):
    """Where commands and their problems are reported (the mock's recorder + log)."""

    def command(
        self, name: str, values: tuple[float, ...], arrival_ns: int, extra: dict
    ) -> None: ...

    def event(self, kind: str, text: str) -> None: ...


class UrRtdeControlScript:
    """One running instance of ur_rtde's control script on ``controller``."""

    def __init__(self, controller: Controller, sink: CommandSink, source: str) -> None:
        self.c = controller
        self.sink = sink
        self.realtime = parse_realtime_commands(source)
        self.off = parse_register_offset(source)
        self._cmd_name = f"input_int_register_{self.off}"
        self.command_register = self._cmd_name
        self._ready_name = f"output_int_register_{self.off}"
        """The input register that carries the command code (``input_int_register_0`` or 24)."""
        self._double_names = [f"input_double_register_{self.off + i}" for i in range(11)]
        self._executing = False
        self._waiting: object | None = None
        self._async_motion: object | None = None
        self._async_op_id = 0
        self._arrival_ns = 0
        self.services = ScriptServices(controller, sink, self.off)
        self.path: tuple[PathWaypoint, ...] = ()
        self.path_error: MovePathError | None = None
        try:
            self.path = parse_move_path(source)
        except MovePathError as exc:
            self.path_error = exc
        controller.set_output_int(self.off, READY)
        controller.set_output_int(self.off + 2, 0)

    # ------------------------------------------------------------ packet level
    def on_input(self, values: Mapping[str, object], arrival_ns: int) -> bool:
        """Inspect an input package before it is applied; False rejects the package."""
        cmd_value = values.get(self._cmd_name)
        if cmd_value is None:
            return True
        cmd = int(cmd_value)  # type: ignore[call-overload]
        self._arrival_ns = arrival_ns
        known = _SETPOINT_LAYOUTS.get(cmd)
        if known is None:  # no setpoint command
            name = COMMAND_NAMES.get(cmd, f"cmd{cmd}")
            if cmd == FORCE_MODE:
                self.services.on_force_mode(dict(values), arrival_ns)
            elif cmd not in (0, 99):
                self.sink.event("command", name)
            return True
        name, kind, parameters = known
        regs = list(map(values.get, self._double_names))
        if None in regs[:6]:
            return True
        setpoint = tuple(map(float, regs[:6]))  # type: ignore[arg-type]
        extra: dict[str, object] = {"setpoint": kind}
        given = regs[6 : 6 + len(parameters)]
        if None in given:  # a recipe without some parameter: only those it carries
            pairs = zip(parameters, given, strict=True)
            extra.update((k, float(r)) for k, r in pairs if r is not None)  # type: ignore[arg-type]
        else:  # the streaming case
            extra.update(zip(parameters, map(float, given), strict=True))  # type: ignore[arg-type]
        self.sink.command(name, setpoint, arrival_ns, extra)
        finite = all(map(math.isfinite, setpoint))
        servo_time_s = float(extra.get("t", self.c.dt_s))  # type: ignore[arg-type]
        servo = cmd in (SERVO_J, SERVO_L)
        if servo and finite and not (math.isfinite(servo_time_s) and servo_time_s > 0):
            finite = False
        if not finite:
            self.sink.event("rejected_setpoint", f"{name} rejected: non-finite value or time")
            return False
        if self.c.program is None or self._waiting is not None:
            return True  # paused, stopped or inside a blocking move: recorded, not executed
        if servo:  # every servo setpoint, as it arrives, through the controller's safety check
            q: tuple[float, ...] | np.ndarray = setpoint  # Controller.servo makes its array
            if cmd == SERVO_L:
                try:
                    q = self.c.ik(np.array(setpoint), self.c.target_q)
                except PlannerError as exc:
                    self.c.stop_program(f"runtime error: servoL: {exc}", decelerate=False)
                    return False
            return self.c.servo(q, servo_time_s, arrival_ns=arrival_ns)
        return True

    # -------------------------------------------------------------- tick level
    def step(self) -> bool:
        """One iteration of the script's main loop; False when the script ends."""
        c = self.c
        self.services.on_tick()
        if self._async_motion is not None and c.motion is not self._async_motion:
            self._async_motion = None  # finished or replaced: the async operation ended
            c.set_output_int(self.off + 2, self._async_op_id << 24)
        if self._waiting is not None:
            if c.motion is self._waiting and not c.motion.finished:  # type: ignore[union-attr]
                return True
            self._waiting = None
            c.set_output_int(self.off + 2, self._async_op_id << 24)
            c.set_output_int(self.off, DONE)
            return True
        cmd = int(c.values[self._cmd_name])  # type: ignore[call-overload]  # c.input_int(off)
        if cmd in self.realtime:
            self._realtime(cmd)
            c.values[self._ready_name] = READY  # c.set_output_int(off, READY), every tick
        elif cmd == 0:
            self._executing = False
            c.values[self._ready_name] = READY
        elif not self._executing:
            self._executing = True
            if cmd == STOP_SCRIPT:
                self.sink.event("text_message", "Received stop script!")
                return False
            self._regular(cmd)
            if self._waiting is None and c.program is not None:  # a protective stop pauses
                c.set_output_int(self.off, DONE)
        return True

    def _q(self, first: int = 0) -> np.ndarray:
        return np.array([self.c.input_double(self.off + first + i) for i in range(6)])

    def _realtime(self, cmd: int) -> None:
        c = self.c
        if cmd in (SERVO_J, SERVO_L):
            return  # applied through Controller.servo as each package arrived (on_input)
        if cmd == SPEED_J:
            qd = self._q()
            if not np.all(np.isfinite(qd)):
                return
            if isinstance(c.motion, SpeedMove):
                c.motion.qd_target = qd
            else:
                c.motion = SpeedMove(c.target_qd, qd, c.input_double(self.off + 6))
        elif cmd == SPEED_L:  # speedl(xd, a, t): the TCP twist, ramped with a, held
            xd = self._q()
            if not np.all(np.isfinite(xd)):
                return
            a = c.input_double(self.off + 6)
            if isinstance(c.motion, ToolSpeedMove):
                c.motion.xd_target = xd
                c.motion.set_acceleration(a)
            else:
                c.motion = ToolSpeedMove(c.target_tcp_speed, xd, a, c.tcp_pose_at, c.ik_track)
        elif cmd == FORCE_MODE:
            self.services.force_mode_tick()
        elif cmd in REALTIME_SERVICES:
            self.services.run(cmd)
        else:  # the controller's script fails: runtime error, the program stops
            raise CommandRefused(cmd, refusal_reason(cmd))

    def _regular(self, cmd: int) -> None:
        """Run a regular command; a failure raises :class:`CommandRefused` (runtime error)."""
        c = self.c
        v = c.input_double(self.off + 6)
        a = c.input_double(self.off + 7)
        is_async = c.input_int(self.off + 1) == 1
        try:
            if cmd in (1, 2):
                q = self._q() if cmd == 1 else c.ik(self._q(), c.actual_q)
                self._start(JointMove(c.target_q, q, v * c.speed_fraction, a), is_async)
            elif cmd in (3, 4):
                goal = self._q() if cmd == 3 else c.tcp_pose_at(self._q())
                start = c.tcp_pose_at(c.target_q)
                self._start(LinearMove(start, goal, v * c.speed_fraction, a, c.ik_track), is_async)
            elif cmd in (15, 16, 33, 34):
                is_async = is_async and cmd in (33, 34)
                self._start(Stop(c.target_qd, c.input_double(self.off)), is_async)
            elif cmd == 35:
                c.set_watchdog(f"input_int_register_{self.off}", c.input_double(self.off))
            elif cmd == MOVE_PATH:
                self._move_path(is_async)
            else:
                self.services.run(cmd)
        except (ValueError, PlannerError) as exc:
            raise CommandRefused(cmd, str(exc)) from exc

    def _move_path(self, is_async: bool) -> None:
        """Command 45: run the path injected into the uploaded script, point by point."""
        if self.path_error is not None:
            raise CommandRefused(MOVE_PATH, str(self.path_error))
        if not self.path:
            raise CommandRefused(MOVE_PATH, "no path was injected into exec_move_path()")
        c = self.c
        for i, w in enumerate(self.path):
            self.sink.command(PATH_COMMAND_NAMES[w.kind], w.target, self._arrival_ns, {
                "setpoint": "pose_m_rad" if w.is_pose else "joints_rad", "speed": w.speed,
                "acceleration": w.acceleration, "blend": w.blend_m, "path_index": i,
                "path_length": len(self.path),
            })  # fmt: skip
        blended = [i for i, w in enumerate(self.path[:-1]) if w.blend_m > 0]
        if blended:  # no silent success: say the corners are not rounded
            radii = ", ".join(f"{r:g}" for r in sorted({self.path[i].blend_m for i in blended}))
            self.sink.event("not_modelled", f"movePath: blend radii {radii} m "
                            f"at {len(blended)} of {len(self.path)} waypoints are not rounded: "
                            "the arm stops at every waypoint (mocks.move_path)")  # fmt: skip
        motion = PathMove(self.path, c.target_q, c.speed_fraction, c.tcp_pose_at, c.ik,
                          on_segment=self._path_progress, ik_step=c.ik_track)  # fmt: skip
        self._start(motion, is_async)

    def _path_progress(self, index: int) -> None:
        """``signal_async_progress(index)`` as each waypoint's segment starts."""
        progress = min(index, ASYNC_RUNNING - 1)
        self.c.set_output_int(self.off + 2, (self._async_op_id << 24) | ASYNC_RUNNING | progress)

    def _start(self, motion: object, is_async: bool) -> None:
        self.c.motion = motion  # type: ignore[assignment]
        self._async_op_id = (self._async_op_id + 1) % 128
        if is_async:
            self.c.set_output_int(self.off + 2, (self._async_op_id << 24) | ASYNC_RUNNING)
            self._async_motion = motion
        else:
            self._waiting = motion


def deliver_input(
    controller: Controller, script: UrRtdeControlScript | None, values: Mapping[str, object],
    arrival_ns: int,
) -> bool:  # fmt: skip
    """Apply one input package; a package the script refuses is not applied at all.

    A refused package (non-finite setpoint, protective stop) still feeds the watchdog, as the
    real controller counts every write of the watched register. Returns False when refused.
    """
    if script is not None and not script.on_input(values, arrival_ns):
        controller.kick_watchdog(values, arrival_ns)
        return False
    controller.apply_inputs(values, arrival_ns)
    return True
