"""Every command id of ur_rtde 1.6.5's control script, and what the mock does with each.

ur_rtde's ``RTDEControlInterface`` writes a command id to ``input_int_register_0`` (+24 with
``FLAG_UPPER_RANGE_REGISTERS``), its arguments to ``input_double_register_0..`` and
``input_int_register_1..``. The uploaded script (``rtde_control.script``) answers in
``output_double_register_0..5`` (poses, joints, torques) and ``output_int_register_1`` (yes/no
answers, 1 or 0), then signals "done" with ``output_int_register_0 = 2``; the client waits for
it, clears the command (0), reads the answer and the script writes 1 ("ready") again.
``output_int_register_2`` carries the progress of an asynchronous move.

How a command fails, on the controller and in the mock: a URScript function that fails raises
a runtime error, the controller stops the program, ``runtime_state`` leaves PLAYING, and
ur_rtde's ``sendCommand`` (which polls ``isProgramRunning()`` while waiting for "done")
returns False: boolean calls return False, getters raise ``RuntimeError("... did not
succeed!")`` and every later call fails until ``reuploadScript()``. The mock fails every
command it does not emulate the same way (:class:`CommandRefused`, turned into a
``runtime_error`` event, ERROR level, and a program stop by :meth:`Controller.tick`). A
protective stop makes a waiting ``sendCommand`` return False as well. Real-time commands
(forceMode, servo, speed, getJointTorques, getStepTime, toolContact,
getActualJointPositionsHistory, setExternalForceTorque) do not wait: ur_rtde returns True (or
reads the answer registers) right after sending, so the answer of a real-time getter is the
one of the previous call, on the controller as in the mock.

=====  ==========================================  ==========================================
 id     ur_rtde 1.6.5 (RTDEControlInterface)        the mock
=====  ==========================================  ==========================================
  0     (clear, sent after every command)           handshake: "ready" (1) again
  1     moveJ(q, v, a, async)                       emulated: movej, trapezoid (mocks.motion)
  2     moveJ_IK(pose, v, a, async)                 emulated: IK near the current joints
  3     moveL(pose, v, a, async)                    emulated: straight line, slerp, IK per tick
  4     moveL_FK(q, v, a, async)                    emulated: movel to FK(q) with the TCP
  6     forceMode(frame, sel, wrench, type, lim)    accepted and recorded, no contact model
                                                    (WARNING once: the arm ignores the wrench)
  7     forceModeStop()                             emulated: ends force mode, stopl(10)
  8     zeroFtSensor()                              emulated: the TCP force is always zero
  9     speedJ(qd, a, t)                            emulated: joint speed ramp
 10     speedL(xd, a, t)                            emulated: TCP twist ramp (a m/s^2 and
                                                    rad/s^2), integrated per tick, IK
 11     servoJ(q, v, a, t, lookahead, gain)         emulated (Controller.servo, safety check)
 12     servoC(pose, v, a, blend)                   refused
 15     speedStop(a)                                emulated: stopj(a)
 16     servoStop(a)                                emulated: stop(a)
 17     setPayload(mass, cog)                       emulated: RTDE payload, payload_cog
 18     teachMode()                                 refused
 19     endTeachMode()                              emulated: never in teach mode, nothing to end
 20     forceModeSetDamping(d)                      accepted and recorded (0 <= d <= 1)
 21     forceModeSetGainScaling(s)                  accepted and recorded (0 <= s <= 2)
 24     servoL(pose, v, a, t, lookahead, gain)      emulated: IK, then as servoJ
 25     toolContact(direction)                      refused (no contact model)
 26     getStepTime()                               emulated: the control period, s
 27     getActualJointPositionsHistory(steps)       emulated: actual_q ``steps`` ticks ago
                                                    (at most HISTORY_TICKS; more: refused)
 28     getTargetWaypoint()                         emulated: goal of the active move
 29     setTcp(pose)                                emulated: TCP of FK, IK, actual_TCP_pose
 30     getInverseKinematics(x, qnear, ep, eo)      emulated: planner IK, branch nearest qnear
 31     triggerProtectiveStop()                     emulated: protective stop (safety mode 3)
 33     stopL(a, async)                             emulated: joint deceleration (approx.)
 34     stopJ(a, async)                             emulated
 35     setWatchdog(f)                              emulated: rtde_set_watchdog(.., "stop")
 36     isPoseWithinSafetyLimits(pose)              emulated: IK solution inside joint ranges
 37     isJointsWithinSafetyLimits(q)               emulated: inside joint ranges
 38     getJointTorques()                           zeros (no contact model: the external
                                                    torque is zero), WARNING once per script
 39     poseTrans(p_from, p_from_to)                emulated
 40     getTCPOffset()                              emulated
 41     jogStart(speeds, feature)                   refused
 42     jogStop()                                   emulated: nothing jogs; stopl(1.2)
 43     getForwardKinematics()                      emulated: FK(actual_q) with the TCP
 44     getForwardKinematics(q, tcp_offset)         emulated: FK(q) with ``tcp_offset``; with
                                                    ``q`` only, ur_rtde leaves registers 6..11
                                                    as the last command wrote them and the
                                                    script reads its TCP there (as on a robot)
 45     moveJ(path) / moveL(path) / movePath(p)     emulated: the injected path, point by point
                                                    (blends approximated, mocks.move_path)
 46     getInverseKinematics(x)                     emulated: near the current joints
 47     isSteady()                                  emulated: target_qd == 0 for
                                                    IS_STEADY_WINDOW_S
 51     moveUntilContact(xd, dir, a)                refused (no contact model)
 52     freedriveMode(axes, feature)                refused
 53     endFreedriveMode()                          emulated: never in freedrive
 54     getFreedriveStatus()                        emulated: 0 (never in freedrive)
 55     setExternalForceTorque(w)                   accepted: the RTDE field is written
 56     ftRtdeInputEnable(...)                      refused
 57     enableExternalFtSensor(...)                 refused
 58     getActualToolFlangePose()                   emulated: flange pose at actual_q
 59     setGravity(direction)                       accepted and recorded (no dynamics model)
 60     getInverseKinematicsHasSolution(x)          emulated
 61     getInverseKinematicsHasSolution(x, qn, ..)  emulated
 62     startContactDetection(direction)            refused
 63     stopContactDetection()                      refused
 64     readContactDetection()                      refused
 65     setTargetPayload(mass, cog, inertia)        emulated: payload, payload_cog, _inertia
 66     directTorque(torque)                        refused (1.6.5's script: placeholder)
 67     getMassMatrix()                             refused (placeholder in 1.6.5's script)
 68     getCoriolisAndCentrifugalTorques()          refused (placeholder)
 69     getTargetJointAccelerations()               refused (placeholder)
 70     getJacobian()                               refused (placeholder)
 71     getJacobianTimeDerivative()                 refused (placeholder)
 99     kickWatchdog()                              emulated: feeds the watchdog
255     stopScript()                                emulated: the script ends
=====  ==========================================  ==========================================

Ids 13, 14, 22, 23, 48, 49 and 50 belong to ``RTDEIOInterface``, which writes RTDE input
fields directly (the mock applies them); they never reach this script, and like any id not
in the table they are refused if they do.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from planner.errors import PlannerError
from planner.so3 import matrix_to_rotvec, pose_rotvec_to_matrix

from .controller import Controller, flange_pose
from .errors import ProgramRuntimeError
from .motion import JointMove, LinearMove, Stop
from .move_path import PathMove

FloatArray = NDArray[np.float64]

EMULATED, ACCEPTED, REFUSED = "emulated", "accepted", "refused"


@dataclass(frozen=True)
class CommandSpec:
    """One row of the table: script name, ur_rtde method and what the mock does."""

    name: str
    method: str
    handling: str

    def __post_init__(self) -> None:
        if self.handling not in (EMULATED, ACCEPTED, REFUSED):
            raise ValueError(f"unknown handling {self.handling!r}")


def _c(name: str, method: str, handling: str = EMULATED) -> CommandSpec:
    return CommandSpec(name, method, handling)


COMMANDS: dict[int, CommandSpec] = {
    0: _c("clear", "(clear)"), 1: _c("moveJ", "moveJ"), 2: _c("moveJ_IK", "moveJ_IK"),
    3: _c("moveL", "moveL"), 4: _c("moveL_FK", "moveL_FK"),
    6: _c("forceMode", "forceMode", ACCEPTED), 7: _c("forceModeStop", "forceModeStop"),
    8: _c("zeroFtSensor", "zeroFtSensor"), 9: _c("speedJ", "speedJ"),
    10: _c("speedL", "speedL"), 11: _c("servoJ", "servoJ"),
    12: _c("servoC", "servoC", REFUSED), 15: _c("speedStop", "speedStop"),
    16: _c("servoStop", "servoStop"), 17: _c("setPayload", "setPayload"),
    18: _c("teachMode", "teachMode", REFUSED), 19: _c("endTeachMode", "endTeachMode"),
    20: _c("forceModeSetDamping", "forceModeSetDamping", ACCEPTED),
    21: _c("forceModeSetGainScaling", "forceModeSetGainScaling", ACCEPTED),
    24: _c("servoL", "servoL"), 25: _c("toolContact", "toolContact", REFUSED),
    26: _c("getStepTime", "getStepTime"),
    27: _c("getActualJointPositionsHistory", "getActualJointPositionsHistory"),
    28: _c("getTargetWaypoint", "getTargetWaypoint"), 29: _c("setTcp", "setTcp"),
    30: _c("getInverseKinematicsArgs", "getInverseKinematics"),
    31: _c("triggerProtectiveStop", "triggerProtectiveStop"), 33: _c("stopL", "stopL"),
    34: _c("stopJ", "stopJ"), 35: _c("setWatchdog", "setWatchdog"),
    36: _c("isPoseWithinSafetyLimits", "isPoseWithinSafetyLimits"),
    37: _c("isJointsWithinSafetyLimits", "isJointsWithinSafetyLimits"),
    38: _c("getJointTorques", "getJointTorques", ACCEPTED), 39: _c("poseTrans", "poseTrans"),
    40: _c("getTCPOffset", "getTCPOffset"), 41: _c("jogStart", "jogStart", REFUSED),
    42: _c("jogStop", "jogStop"), 43: _c("getForwardKinematicsDefault", "getForwardKinematics"),
    44: _c("getForwardKinematicsArgs", "getForwardKinematics"),
    45: _c("movePath", "moveJ(path)/moveL(path)/movePath"),
    46: _c("getInverseKinematicsDefault", "getInverseKinematics"), 47: _c("isSteady", "isSteady"),
    51: _c("moveUntilContact", "moveUntilContact", REFUSED),
    52: _c("freedriveMode", "freedriveMode", REFUSED),
    53: _c("endFreedriveMode", "endFreedriveMode"),
    54: _c("getFreedriveStatus", "getFreedriveStatus"),
    55: _c("setExternalForceTorque", "setExternalForceTorque", ACCEPTED),
    56: _c("ftRtdeInputEnable", "ftRtdeInputEnable", REFUSED),
    57: _c("enableExternalFtSensor", "enableExternalFtSensor", REFUSED),
    58: _c("getActualToolFlangePose", "getActualToolFlangePose"),
    59: _c("setGravity", "setGravity", ACCEPTED),
    60: _c("getInverseKinematicsHasSolutionDefault", "getInverseKinematicsHasSolution"),
    61: _c("getInverseKinematicsHasSolutionArgs", "getInverseKinematicsHasSolution"),
    62: _c("startContactDetection", "startContactDetection", REFUSED),
    63: _c("stopContactDetection", "stopContactDetection", REFUSED),
    64: _c("readContactDetection", "readContactDetection", REFUSED),
    65: _c("setTargetPayload", "setTargetPayload"),
    66: _c("directTorque", "directTorque", REFUSED),
    67: _c("getMassMatrix", "getMassMatrix", REFUSED),
    68: _c("getCoriolisAndCentrifugalTorques", "getCoriolisAndCentrifugalTorques", REFUSED),
    69: _c("getTargetJointAccelerations", "getTargetJointAccelerations", REFUSED),
    70: _c("getJacobian", "getJacobian", REFUSED),
    71: _c("getJacobianTimeDerivative", "getJacobianTimeDerivative", REFUSED),
    99: _c("kickWatchdog", "kickWatchdog"), 255: _c("stopScript", "stopScript"),
}  # fmt: skip
"""Every command id of ur_rtde 1.6.5's control script (the table of the module docstring)."""

REFUSAL_REASONS = {
    12: "servoc is not modelled",
    18: "teach mode needs a person moving the arm", 25: "no contact model",
    41: "jogging is not modelled", 51: "no contact model",
    52: "freedrive needs a person moving the arm", 56: "no force/torque sensor model",
    57: "no force/torque sensor model", 62: "no contact model", 63: "no contact model",
    64: "no contact model",
}  # fmt: skip
PLACEHOLDER_REASON = "ur_rtde 1.6.5's script has no implementation (placeholder)"

IS_STEADY_WINDOW_S = 0.1
"""``is_steady()`` is true once ``target_qd`` has been zero for this long, s."""
HISTORY_TICKS = 1000
"""Ticks of ``actual_q`` kept for getActualJointPositionsHistory (2 s at 500 Hz)."""
FORCE_MODE_STOP_DECELERATION = 10.0
"""``forceModeStop``'s ``stopl(10)``, approximated as a joint deceleration, rad/s^2."""
JOG_STOP_DECELERATION = 1.2
"""``jogStop``'s ``stopl(1.2)``, approximated as a joint deceleration, rad/s^2."""
DEFAULT_IK_MAX_ERROR = 1e-10
"""Default ``maxPositionError`` (m) and ``maxOrientationError`` (rad) of get_inverse_kin."""


class CommandRefused(ProgramRuntimeError):
    """A command the mock does not emulate: the control script fails with a runtime error.

    Attributes:
        command: the command id; ``reason``: why (as the controller's error text).
    """

    def __init__(self, command: int, reason: str) -> None:
        self.command = command
        spec = COMMANDS.get(command)
        name = spec.name if spec else f"command {command}"
        super().__init__("rtde_control", f"{name} (ur_rtde command {command}): {reason}")


class Sink(Protocol):
    def command(
        self, name: str, values: tuple[float, ...], arrival_ns: int, extra: dict
    ) -> None: ...

    def event(self, kind: str, text: str) -> None: ...


def pose_of(matrix: FloatArray) -> FloatArray:
    """UR pose (6,) of a transform (4, 4)."""
    return np.concatenate([matrix[:3, 3], matrix_to_rotvec(matrix[:3, :3])])


class ScriptServices:
    """The control script's non-motion commands on ``controller`` (registers at ``offset``).

    ``async_progress`` writes ``output_int_register_2`` for a running asynchronous move.
    """

    def __init__(self, controller: Controller, sink: Sink, offset: int) -> None:
        self.c = controller
        self.sink = sink
        self.off = offset
        self.history: deque[FloatArray] = deque(maxlen=HISTORY_TICKS + 1)
        self.force_mode: dict[str, object] | None = None
        self._warned: set[str] = set()
        self._handlers: dict[int, Callable[[], None]] = {
            7: self._force_mode_stop, 8: self._zero_ft_sensor, 17: self._set_payload,
            19: self._nothing_to_end, 20: self._force_mode_parameter,
            21: self._force_mode_parameter, 26: self._step_time, 27: self._history,
            28: self._target_waypoint, 29: self._set_tcp, 30: self._ik, 31: self._protective_stop,
            36: self._pose_within_limits, 37: self._joints_within_limits,
            38: self._joint_torques, 39: self._pose_trans, 40: self._tcp_offset, 42: self._jog_stop,
            43: self._fk_default, 44: self._fk_args, 46: self._ik, 47: self._is_steady,
            53: self._nothing_to_end, 54: self._freedrive_status, 55: self._external_wrench,
            58: self._flange_pose, 59: self._set_gravity, 60: self._ik_has_solution,
            61: self._ik_has_solution, 65: self._set_payload,
        }  # fmt: skip
        self._cmd = 0

    # ------------------------------------------------------------- dispatch
    def handles(self, cmd: int) -> bool:
        return cmd in self._handlers

    def run(self, cmd: int) -> None:
        """Execute ``cmd`` (one of :meth:`handles`), or raise :class:`CommandRefused`."""
        self._cmd = cmd
        handler = self._handlers.get(cmd)
        if handler is None:
            raise CommandRefused(cmd, refusal_reason(cmd))
        try:
            handler()
        except PlannerError as exc:
            raise CommandRefused(cmd, str(exc)) from exc

    def on_tick(self) -> None:
        """Once per control tick while the script runs: keep the joint position history."""
        self.history.append(self.c.actual_q)

    def warn_once(self, key: str, text: str) -> None:
        """A WARNING-level ``not_modelled`` event, once per script run and ``key``."""
        if key not in self._warned:
            self._warned.add(key)
            self.sink.event("not_modelled", text)

    # ------------------------------------------------------------- registers
    def _doubles(self, first: int, n: int = 6) -> FloatArray:
        return np.array([self.c.input_double(self.off + first + i) for i in range(n)])

    def _ints(self, first: int, n: int) -> list[int]:
        return [self.c.input_int(self.off + first + i) for i in range(n)]

    def _answer(self, values: FloatArray) -> None:
        for i, v in enumerate(np.asarray(values, dtype=float).tolist()):
            self.c.set_output_double(self.off + i, v)

    def _answer_bool(self, yes: bool) -> None:
        self.c.set_output_int(self.off + 1, 1 if yes else 0)

    def _finite(self, values: FloatArray, what: str) -> FloatArray:
        if not np.all(np.isfinite(values)):
            raise CommandRefused(self._cmd, f"{what} must be finite, got {values.tolist()}")
        return values

    def _record(self, values: FloatArray, **extra: object) -> None:
        name = COMMANDS[self._cmd].name
        self.sink.command(name, tuple(float(v) for v in values), self.c.now_ns, dict(extra))

    # ------------------------------------------------------------- kinematics
    def _solve_ik(
        self, pose: FloatArray, q_near: FloatArray, max_pos_m: float, max_rot_rad: float
    ) -> FloatArray | None:
        """IK (6,) of ``pose`` nearest ``q_near`` within the errors, or None (no solution)."""
        self._finite(pose, "pose")
        self._finite(q_near, "qnear")
        try:
            q = self.c.ik(pose, q_near)
        except PlannerError:
            return None
        reached = pose_rotvec_to_matrix(self.c.tcp_pose_at(q))
        wanted = pose_rotvec_to_matrix(pose)
        pos_err = float(np.linalg.norm(reached[:3, 3] - wanted[:3, 3]))
        rot_err = float(np.linalg.norm(matrix_to_rotvec(wanted[:3, :3].T @ reached[:3, :3])))
        # the planner's closed form is exact to ~1e-15; below 1e-12 the limit is not binding
        if pos_err > max(max_pos_m, 1e-12) or rot_err > max(max_rot_rad, 1e-12):
            return None
        return q

    def _ik_request(self) -> tuple[FloatArray, FloatArray, float, float]:
        pose = self._doubles(0)
        if self._cmd in (30, 61):  # with qnear and the error limits
            q_near = self._doubles(6)
            max_pos = self.c.input_double(self.off + 12)
            max_rot = self.c.input_double(self.off + 13)
            return pose, q_near, max_pos, max_rot
        return pose, self.c.actual_q, DEFAULT_IK_MAX_ERROR, DEFAULT_IK_MAX_ERROR

    def _ik(self) -> None:
        pose, q_near, max_pos, max_rot = self._ik_request()
        q = self._solve_ik(pose, q_near, max_pos, max_rot)
        if q is None:  # get_inverse_kin raises when it finds no solution
            raise CommandRefused(
                self._cmd, f"get_inverse_kin: no solution for pose {pose.tolist()} (m, rad)"
            )
        self._answer(q)

    def _ik_has_solution(self) -> None:
        pose, q_near, max_pos, max_rot = self._ik_request()
        self._answer_bool(self._solve_ik(pose, q_near, max_pos, max_rot) is not None)

    def _fk_default(self) -> None:
        self._answer(self.c.tcp_pose_at(self.c.actual_q))

    def _fk_args(self) -> None:
        q = self._finite(self._doubles(0), "q")
        tcp = self._finite(self._doubles(6), "tcp_offset")
        flange = pose_rotvec_to_matrix(self._flange(q))
        self._answer(pose_of(flange @ pose_rotvec_to_matrix(tcp)))

    def _flange(self, q: FloatArray) -> FloatArray:
        return flange_pose(self.c.robot, q)[1]

    def _flange_pose(self) -> None:
        self._answer(self._flange(self.c.actual_q))

    def _pose_trans(self) -> None:
        p_from = self._finite(self._doubles(0), "p_from")
        p_from_to = self._finite(self._doubles(6), "p_from_to")
        self._answer(pose_of(pose_rotvec_to_matrix(p_from) @ pose_rotvec_to_matrix(p_from_to)))

    def _pose_within_limits(self) -> None:
        pose = self._finite(self._doubles(0), "pose")
        ok = self._solve_ik(pose, self.c.actual_q, 1e-6, 1e-6) is not None
        self._answer_bool(ok)

    def _joints_within_limits(self) -> None:
        q = self._doubles(0)
        r = self.c.robot
        self._answer_bool(
            bool(np.all(np.isfinite(q)) and np.all(q >= r.joint_min) and np.all(q <= r.joint_max))
        )

    def _target_waypoint(self) -> None:
        motion = self.c.motion
        if isinstance(motion, JointMove):
            self._answer(self.c.tcp_pose_at(motion.q_goal))
        elif isinstance(motion, LinearMove):
            self._answer(motion.pose_at(1.0))
        elif isinstance(motion, PathMove):
            self._answer(motion.waypoint_pose())
        else:
            self._answer(self.c.target_tcp_pose)

    # --------------------------------------------------------------- settings
    def _set_tcp(self) -> None:
        tcp = self._finite(self._doubles(0), "tcp pose")
        self.c.set_tcp(tcp)
        self._record(tcp, setpoint="tcp_offset_m_rad")

    def _tcp_offset(self) -> None:
        self._answer(self.c.tcp_offset)

    def _set_payload(self) -> None:
        mass = self.c.input_double(self.off)
        cog = self._doubles(1, 3)
        if not (math.isfinite(mass) and mass >= 0 and np.all(np.isfinite(cog))):
            raise CommandRefused(self._cmd, f"payload mass {mass} kg / cog {cog.tolist()} m")
        v = self.c.values
        if np.any(cog):  # a zero cog keeps the current one (get_target_payload_cog())
            v["payload_cog"] = tuple(cog.tolist())
        v["payload"] = mass
        extra: dict[str, object] = {"mass_kg": mass, "cog_m": list(v["payload_cog"])}  # type: ignore[call-overload]
        if self._cmd == 65:
            inertia = self._finite(self._doubles(4), "inertia")
            v["payload_inertia"] = tuple(inertia.tolist())
            extra["inertia_kg_m2"] = inertia.tolist()
        self.sink.event("command", f"{COMMANDS[self._cmd].name}: {extra}")

    def _set_gravity(self) -> None:
        direction = self._finite(self._doubles(0, 3), "gravity direction")
        self.sink.event("command", f"setGravity: {direction.tolist()} m/s^2")
        self.warn_once("gravity", "setGravity recorded: the mock has no dynamics model")

    def _force_mode_parameter(self) -> None:
        value = self.c.input_double(self.off)
        high = 1.0 if self._cmd == 20 else 2.0
        if not (math.isfinite(value) and 0.0 <= value <= high):
            raise CommandRefused(self._cmd, f"value {value} outside [0, {high}]")
        self.sink.event("command", f"{COMMANDS[self._cmd].name}: {value}")

    def on_force_mode(self, values: dict[str, object], arrival_ns: int) -> None:
        """forceMode (real-time, every package): record frame, selection, wrench, limits."""
        frame = [float(values.get(f"input_double_register_{self.off + i}", 0.0)) for i in range(6)]  # type: ignore[arg-type]
        doubles = [float(values.get(f"input_double_register_{self.off + i}", 0.0))  # type: ignore[arg-type]
                   for i in range(6, 18)]  # fmt: skip
        ints = [int(values.get(f"input_int_register_{self.off + i}", 0)) for i in range(1, 8)]  # type: ignore[call-overload]
        self.force_mode = {"type": ints[0], "selection_vector": ints[1:],
                           "wrench": doubles[:6], "limits": doubles[6:]}  # fmt: skip
        self.sink.command("forceMode", tuple(frame), arrival_ns,
                          {"setpoint": "task_frame_m_rad", **self.force_mode})  # fmt: skip

    def force_mode_tick(self) -> None:
        """forceMode as a real-time command in the script loop (after :meth:`on_force_mode`)."""
        self.warn_once(
            "force_mode",
            "forceMode accepted and recorded; no contact model: the arm does not respond "
            "to the wrench",
        )

    def _force_mode_stop(self) -> None:
        self.force_mode = None
        self.c.motion = Stop(self.c.target_qd, FORCE_MODE_STOP_DECELERATION)
        self.sink.event("command", "forceModeStop: end_force_mode(), stopl(10)")

    def _zero_ft_sensor(self) -> None:
        self.sink.event("command", "zeroFtSensor: the mock's TCP force is always zero")

    def _external_wrench(self) -> None:
        self.sink.event("command", "setExternalForceTorque: external_force_torque written")

    def _nothing_to_end(self) -> None:
        self.sink.event("command", f"{COMMANDS[self._cmd].name}: not active, nothing to end")

    def _freedrive_status(self) -> None:
        self.c.set_output_int(self.off + 1, 0)

    def _jog_stop(self) -> None:
        self.c.motion = Stop(self.c.target_qd, JOG_STOP_DECELERATION)

    # ------------------------------------------------------------ state reads
    def _protective_stop(self) -> None:
        self.c.protective_stop("protective_stop() called by the program (triggerProtectiveStop)")

    def _is_steady(self) -> None:
        self._answer_bool(self.c.still_ticks * self.c.dt_s >= IS_STEADY_WINDOW_S - 1e-9)

    def _step_time(self) -> None:
        self.c.set_output_double(self.off, self.c.dt_s)

    def _history(self) -> None:
        steps = self.c.input_int(self.off + 1)
        if not 0 <= steps < len(self.history):
            raise CommandRefused(
                self._cmd, f"history of {steps} steps not available (0..{len(self.history) - 1})"
            )
        self._answer(self.history[-1 - steps])

    def _joint_torques(self) -> None:
        self._answer(np.zeros(6))
        self.warn_once(
            "joint_torques",
            "getJointTorques: zeros; no contact model, so the torque beyond the robot's own "
            "dynamics (what get_joint_torques() reports) is zero",
        )


def refusal_reason(cmd: int) -> str:
    """Why the mock refuses ``cmd`` (for the runtime error text)."""
    if 66 <= cmd <= 71:
        return PLACEHOLDER_REASON
    if cmd in REFUSAL_REASONS:
        return f"not emulated by the mock: {REFUSAL_REASONS[cmd]}"
    if cmd in (13, 14, 22, 23, 48, 49, 50):
        return "an RTDEIOInterface command, not a control-script command"
    return "not a command of ur_rtde 1.6.5's control script"
