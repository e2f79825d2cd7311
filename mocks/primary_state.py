"""What the mock sends on its script ports, built from the controller state, without I/O.

* Primary (30001) and secondary (30002): a version message on connect, then a robot state
  message every 0.1 s of controller time (10 Hz) with robot mode data, joint data, cartesian
  info, kinematics info, masterboard data, tool data and configuration data, in that order
  (URSim 5.8's order, without the sub-packages UR documents as internal or not modelled here).
* Real-time (30003): one packet per control tick, nothing on connect (as the controller).

Layouts and versions come from :mod:`drivers.wire.primary` and :mod:`drivers.wire.realtime`
for the controller generation's version (:mod:`planner.controllers`). Each message is packed
once per tick and the same bytes go to every connection (:class:`ScriptPortOutput`).

Kinematics info: the nominal DH table of the mock's arm (``urtraj mock --model``, default the
generation's robot) with URSim's checksums (0xFFFFFFFF) and calibration status 0, or the
calibrated DH of an :class:`ArmCalibration` (``urtraj mock --calibration cal.toml``) with its
checksums (CRC-32 of the joint's four parameters, big-endian doubles, when the file has none).
The controller's own kinematics (``actual_TCP_pose``, IK of pose targets) are the calibrated
ones then, as on a real arm. Configuration data: the arm's robot type, limits and nominal DH.

Values the controller model does not have are constants, named below with their source.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Mapping

from drivers.wire.errors import UnsupportedVersionError
from drivers.wire.primary import (
    HEADER,
    PRIMARY_STATE_RATE_HZ,
    CartesianInfo,
    ConfigurationData,
    JointData,
    KinematicsInfo,
    MasterboardData,
    MessageType,
    PrimaryLayout,
    RobotModeData,
    ToolData,
    VersionMessage,
)
from drivers.wire.realtime import RealtimeLayout, layout_for_version
from planner.calibration import ArmCalibration, DhParameters
from planner.controllers import ControllerGeneration
from planner.robot import RobotModel, get_robot

from .controller import Controller, RobotMode, RuntimeState, SafetyMode

PROJECT_NAME = "URControl"
BUILD_DATE = "urtraj mock"
"""The version message's build date (free text on the wire)."""
URSIM_CHECKSUM = 0xFFFFFFFF
"""URSim reports this checksum for every joint (no calibration)."""
BOARD_IDS = {"cb3": (0, 0, 0), "e-series": (6, 4, 3)}
"""(masterboard version, controller box type, robot sub type): e-Series as URSim 5.8 (UR5e)
reports them; no CB3 capture was available, so the mock sends 0s."""
MAX_JOINT_ACCELERATION_RAD_S2 = 40.0
"""Configuration data joint acceleration limit (URSim 5.8 reports 40 rad/s^2 per joint)."""
MOVE_DEFAULTS = (math.radians(60.0), math.radians(80.0), 0.25, 1.2, 0.25)
"""v/a joint default (rad/s, rad/s^2), v/a tool default (m/s, m/s^2), equivalent radius (m):
PolyScope's defaults, as URSim 5.8 reports them."""
MASTERBOARD_TEMPERATURE_C = 24.0
"""No thermal model: URSim 5.8's value."""

_RT_SOURCES = {
    "time": "timestamp", "q_target": "target_q", "qd_target": "target_qd",
    "qdd_target": "target_qdd", "i_target": "target_current", "m_target": "target_moment",
    "q_actual": "actual_q", "qd_actual": "actual_qd", "i_actual": "actual_current",
    "i_control": "joint_control_output", "tool_vector_actual": "actual_TCP_pose",
    "tcp_speed_actual": "actual_TCP_speed", "tcp_force": "actual_TCP_force",
    "tool_vector_target": "target_TCP_pose", "tcp_speed_target": "target_TCP_speed",
    "digital_input_bits": "actual_digital_input_bits", "motor_temperatures": "joint_temperatures",
    "controller_timer": "actual_execution_time", "robot_mode": "robot_mode",
    "joint_modes": "joint_mode", "safety_mode": "safety_mode",
    "tool_accelerometer_values": "actual_tool_accelerometer", "speed_scaling": "speed_scaling",
    "linear_momentum_norm": "actual_momentum", "v_main": "actual_main_voltage",
    "v_robot": "actual_robot_voltage", "i_robot": "actual_robot_current",
    "v_actual": "actual_joint_voltage", "digital_outputs": "actual_digital_output_bits",
    "program_state": "runtime_state", "elbow_position": "elbow_position",
    "elbow_velocity": "elbow_velocity", "safety_status": "safety_status",
    "payload_mass": "payload", "payload_cog": "payload_cog", "payload_inertia": "payload_inertia",
}  # fmt: skip
"""Real-time field -> the controller value (RTDE name) it carries; the rest are 0."""


def dh_checksums(dh: DhParameters) -> tuple[int, ...]:
    """Per joint: CRC-32 of its (a, d, alpha, theta) as big-endian doubles (the mock's rule)."""
    rows = dh.as_array()
    return tuple(zlib.crc32(struct.pack(">4d", *rows[:, j])) for j in range(6))


def kinematics_info(robot: RobotModel, calibration: ArmCalibration | None) -> KinematicsInfo:
    """The kinematics info package of the mock's arm ``robot`` (nominal model; see the module
    docstring).

    Raises:
        ValueError: the calibration is for another robot model.
    """
    checksums: tuple[int, ...]
    if calibration is None:
        dh, checksums, status = DhParameters.nominal(robot), (URSIM_CHECKSUM,) * 6, 0
    else:
        if calibration.robot != robot.name:
            raise ValueError(f"the calibration is for robot {calibration.robot!r}, the "
                             f"mock is a {robot.name}")  # fmt: skip
        dh = calibration.dh()
        checksums = calibration.checksums or dh_checksums(dh)
        status = calibration.calibration_status
    return KinematicsInfo(checksums, dh.theta_rad, dh.a_m, dh.d_m, dh.alpha_rad, status)


def configuration_data(spec: ControllerGeneration, robot: RobotModel) -> ConfigurationData:
    """Limits, defaults and nominal DH of the nominal arm ``robot`` on generation ``spec``."""
    nominal = DhParameters.nominal(robot)
    return ConfigurationData(
        robot.joint_min_rad, robot.joint_max_rad, robot.max_joint_velocity_rad_s,
        (MAX_JOINT_ACCELERATION_RAD_S2,) * 6, *MOVE_DEFAULTS, nominal.a_m, nominal.d_m,
        nominal.alpha_rad, nominal.theta_rad, BOARD_IDS[spec.name][0], BOARD_IDS[spec.name][1],
        robot.robot_type, BOARD_IDS[spec.name][2],
    )  # fmt: skip


def _bit(value: object, bit: int) -> int:
    return (int(value) >> bit) & 1  # type: ignore[call-overload]


def _floats(value: object) -> tuple[float, ...]:
    return tuple(float(v) for v in value)  # type: ignore[attr-defined]


class ScriptPortOutput:
    """The bytes of the script ports for one controller: packed once, shared by connections."""

    def __init__(self, controller: Controller, calibration: ArmCalibration | None = None) -> None:
        spec = controller.spec
        self.controller = controller
        self.layout = PrimaryLayout.for_version(spec.version)
        try:
            self.realtime_layout: RealtimeLayout | None = layout_for_version(spec.version)
        except UnsupportedVersionError:  # 3.2-3.4: a real-time layout the mock does not model
            self.realtime_layout = None
        major, minor, bugfix, build = spec.version
        nominal = get_robot(controller.robot.name)
        self.kinematics = kinematics_info(nominal, calibration)
        self.version_message = VersionMessage(PROJECT_NAME, major, minor, bugfix, build,
                                              BUILD_DATE).pack()  # fmt: skip
        self._static = self.kinematics.pack(self.layout)
        self._configuration = configuration_data(spec, nominal).pack(self.layout)
        self._period_ns = round(1e9 / PRIMARY_STATE_RATE_HZ)
        self._next_state_ns: int | None = None
        layout = self.realtime_layout
        self._rt_flat = [0.0] * (0 if layout is None else layout.doubles)
        self._rt_plan = [] if layout is None else [
            (where.start, where.stop, _RT_SOURCES[name]) for name, where in layout.slices.items()
            if _RT_SOURCES.get(name) in controller.values
        ]  # fmt: skip

    def state_due(self, now_ns: int) -> bool:
        """True once per 0.1 s of controller time ``now_ns`` (the first call is due)."""
        if self._next_state_ns is not None and now_ns < self._next_state_ns:
            return False
        nxt = (now_ns if self._next_state_ns is None else self._next_state_ns) + self._period_ns
        self._next_state_ns = nxt if nxt > now_ns else now_ns + self._period_ns
        return True

    def state_message(self) -> bytes:
        """The robot state message of the current controller state."""
        lay = self.layout
        body = b"".join((
            self._robot_mode().pack(lay), self._joints().pack(lay), self._cartesian().pack(lay),
            self._static, self._masterboard().pack(lay), self._tool().pack(lay),
            self._configuration,
        ))  # fmt: skip
        return HEADER.pack(HEADER.size + len(body), MessageType.ROBOT_STATE) + body

    def realtime_packet(self) -> bytes:
        """The real-time packet of the current controller state (b"" on a version whose
        real-time layout is not modelled: 3.2-3.4)."""
        if self.realtime_layout is None:
            return b""
        values, flat = self.controller.values, self._rt_flat
        for start, stop, name in self._rt_plan:
            if stop - start == 1:
                flat[start] = values[name]  # type: ignore[call-overload]
            else:
                flat[start:stop] = values[name]  # type: ignore[call-overload]
        layout = self.realtime_layout
        return layout.codec.pack(layout.size_bytes, *flat)

    # ----------------------------------------------------------- sub-packages
    def _robot_mode(self) -> RobotModeData:
        c, v = self.controller, self.controller.values
        return RobotModeData(
            timestamp_us=round(float(v["timestamp"]) * 1e6),  # type: ignore[arg-type]
            is_real_robot_connected=True, is_real_robot_enabled=True,
            is_robot_power_on=c.robot_mode in (RobotMode.IDLE, RobotMode.RUNNING),
            is_emergency_stopped=False,
            is_protective_stopped=c.safety_mode == SafetyMode.PROTECTIVE_STOP,
            is_program_running=c.runtime_state == RuntimeState.PLAYING,
            is_program_paused=c.runtime_state == RuntimeState.PAUSED,
            robot_mode=int(c.robot_mode), control_mode=0,
            target_speed_fraction=float(v["target_speed_fraction"]),  # type: ignore[arg-type]
            speed_scaling=float(v["speed_scaling"]),  # type: ignore[arg-type]
            target_speed_fraction_limit=1.0,
        )  # fmt: skip

    def _joints(self) -> JointData:
        v = self.controller.values
        return JointData(
            _floats(v["actual_q"]), _floats(v["target_q"]), _floats(v["actual_qd"]),
            _floats(v["actual_current"]), _floats(v["actual_joint_voltage"]),
            _floats(v["joint_temperatures"]), (0.0,) * 6,
            tuple(int(m) & 0xFF for m in v["joint_mode"]),  # type: ignore[attr-defined]
        )  # fmt: skip

    def _cartesian(self) -> CartesianInfo:
        v = self.controller.values
        return CartesianInfo(_floats(v["actual_TCP_pose"]), _floats(v["tcp_offset"]))

    def _masterboard(self) -> MasterboardData:
        v = self.controller.values
        io_types = v["analog_io_types"]
        return MasterboardData(
            int(v["actual_digital_input_bits"]) & 0xFFFFFFFF,  # type: ignore[call-overload]
            int(v["actual_digital_output_bits"]) & 0xFFFFFFFF,  # type: ignore[call-overload]
            _bit(io_types, 0), _bit(io_types, 1),
            float(v["standard_analog_input0"]), float(v["standard_analog_input1"]),  # type: ignore[arg-type]
            _bit(io_types, 2), _bit(io_types, 3),
            float(v["standard_analog_output0"]), float(v["standard_analog_output1"]),  # type: ignore[arg-type]
            MASTERBOARD_TEMPERATURE_C, float(v["actual_robot_voltage"]),  # type: ignore[arg-type]
            float(v["actual_robot_current"]), float(v["io_current"]),  # type: ignore[arg-type]
            int(self.controller.safety_mode), False,
        )  # fmt: skip

    def _tool(self) -> ToolData:
        v = self.controller.values
        types = v["tool_analog_input_types"]
        return ToolData(
            _bit(types, 0), _bit(types, 1),
            float(v["tool_analog_input0"]), float(v["tool_analog_input1"]),  # type: ignore[arg-type]
            float(v["actual_robot_voltage"]),  # type: ignore[arg-type]
            int(v["tool_output_voltage"]) & 0xFF,  # type: ignore[call-overload]
            float(v["tool_output_current"]), float(v["tool_temperature"]),  # type: ignore[arg-type]
            int(v["tool_mode"]) & 0xFF,  # type: ignore[call-overload]
        )  # fmt: skip


def roles_of_ports(ports: tuple[int, ...]) -> Mapping[int, str]:
    """Script ports in order -> ``"primary"``, ``"secondary"``, ``"realtime"``."""
    return dict(zip(ports, ("primary", "secondary", "realtime"), strict=False))
