"""Primary (TCP 30001) and secondary (30002) client interfaces: messages and framing, no I/O.

Every message is ``int32 size`` (whole message, header included), ``uint8 type``, payload;
big-endian, no padding. On connect the controller sends a *version message* (type 20, robot
message type 3); then, at 10 Hz, a *robot state message* (type 16) made of sub-packages, each
``int32 size`` (sub-package, header included), ``uint8 type``, body. Layouts follow UR's
"Client Interfaces" documentation (CB3 3.14 / e-Series 5.9, and the 5.x primary-secondary guide)
and were checked against a robot state message of URSim 5.8 (UR5e): sizes 47, 251, 101, 225,
75, 37, 445 bytes for the sub-packages below.

=====================  ====  ======================================================  ========
sub-package            type  body (after the 5-byte sub-header)                      size
=====================  ====  ======================================================  ========
robot mode data        0     uint64 timestamp, 7 bool (real robot connected,         47
                             enabled, power on, emergency stopped, protective
                             stopped, program running, paused), int8 robot mode,
                             uint8 control mode, double target speed fraction,
                             speed scaling, target speed fraction limit, uint8
                             reserved (3.5+)
joint data             1     6 x (double q actual, q target, qd actual; float I,      251
                             V, T motor, T micro; uint8 joint mode)
tool data              2     uint8 x2 analog input ranges, double x2 analog          37
                             inputs, float 48 V, uint8 output voltage, float
                             current, float temperature, uint8 tool mode
masterboard data       3     uint32 digital in, out bits; uint8 x2 analog input      74 (3.x)
                             ranges; double x2 analog inputs; int8 x2 output         75 (5.x)
                             domains; double x2 analog outputs; float board
                             temperature, 48 V, robot current, IO current; uint8
                             safety mode, bool reduced mode, bool Euromap67/IMMI
                             installed [uint32 in, out bits, float 24 V, current];
                             uint32 reserved; uint8 operational-mode selector;
                             bool 3-position enabling device; 5.x: uint8 reserved
cartesian info         4     double x6 TCP pose (x, y, z, rx, ry, rz), x6 TCP        101
                             offset (3.2+)
kinematics info        5     uint32 x6 checksums; double x6 DH theta, a, d, alpha;   225
                             uint32 calibration status
configuration data     6     double x12 (min, max) joint limits, x12 (max speed,     445
                             max acceleration), v/a joint default, v/a tool
                             default, equivalent radius; double x6 DH a, d, alpha,
                             theta; int32 masterboard version, controller box
                             type, robot type, robot sub type
=====================  ====  ======================================================  ========

The version message body: ``uint64 timestamp, int8 source (-2), int8 robot message type (3),
int8 project-name length, name, uint8 major, uint8 minor, int32 bugfix, int32 build, build date
(rest of the message)``.

Supported controller versions: 3.2 and later (CB3) and 5.x (e-Series): :class:`PrimaryLayout`.
Per UR's guide, later versions may append fields to a sub-package; :func:`decode_message`
reads the fields it knows and ignores trailing bytes. Sub-package types it does not model (force
mode data, additional info, safety data, ...) come back as :class:`RawSubPackage`.
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar, TypeVar

from drivers.wire.errors import PrimaryProtocolError, UnsupportedVersionError

HEADER = struct.Struct(">iB")
"""Message and sub-package header: int32 size (header included), uint8 type."""
HEADER_SIZE_BYTES = HEADER.size
MAX_MESSAGE_SIZE_BYTES = 1 << 20
"""Larger announced sizes are taken as a corrupt stream (real messages are ~1.4 kB)."""
PRIMARY_STATE_RATE_HZ = 10.0
"""Robot state messages per second on 30001 and 30002."""
MESSAGE_SOURCE_ROBOT_INTERFACE = -2
"""The ``source`` of the version message (URSim 5.8 sends -2)."""
PRIMARY_PORT, SECONDARY_PORT = 30001, 30002


class MessageType(IntEnum):
    """Message types of the primary and secondary interfaces."""

    ROBOT_STATE = 16
    ROBOT_MESSAGE = 20


class StateType(IntEnum):
    """Sub-package types of a robot state message."""

    ROBOT_MODE_DATA = 0
    JOINT_DATA = 1
    TOOL_DATA = 2
    MASTERBOARD_DATA = 3
    CARTESIAN_INFO = 4
    KINEMATICS_INFO = 5
    CONFIGURATION_DATA = 6
    FORCE_MODE_DATA = 7
    ADDITIONAL_INFO = 8
    CALIBRATION_DATA = 9
    SAFETY_DATA = 10
    TOOL_COMM_INFO = 11
    TOOL_MODE_INFO = 12


class RobotMessageType(IntEnum):
    """Robot message types (message type 20)."""

    TEXT = 0
    PROGRAM_LABEL = 1
    POPUP = 2
    VERSION = 3
    SAFETY_MODE = 5
    ERROR_CODE = 6
    KEY = 7
    REQUEST_VALUE = 9
    RUNTIME_EXCEPTION = 10


@dataclass(frozen=True)
class PrimaryLayout:
    """The layout variant of a controller software version (major, minor).

    3.2-3.4 differ from 3.5+ in one place the mock sends: their robot mode data ends with the
    target speed fraction limit (46 bytes; 3.5 appended a reserved byte: 47). Clients written
    for those versions (python-urx 0.11.0) recognise only the shorter package.

    Raises:
        UnsupportedVersionError: a version before 3.2 (other robot mode data and cartesian
            info sizes) or after 5.x.
    """

    major: int
    minor: int

    def __post_init__(self) -> None:
        if not ((self.major == 3 and self.minor >= 2) or self.major == 5):
            raise UnsupportedVersionError(
                f"controller version {self.major}.{self.minor}: only the client-interface "
                "layouts of 3.2-3.x (CB3) and 5.x (e-Series) are implemented",
                (self.major, self.minor),
            )

    @classmethod
    def for_version(cls, version: Sequence[int]) -> PrimaryLayout:
        """The layout of ``version`` = (major, minor, ...)."""
        return cls(int(version[0]), int(version[1]))

    @property
    def robot_mode_trailing_reserved(self) -> bool:
        """3.5+ and 5.x end the robot mode data with a reserved byte (47 bytes; 3.2-3.4: 46)."""
        return not (self.major == 3 and self.minor < 5)

    @property
    def masterboard_trailing_reserved(self) -> bool:
        """5.x appends one reserved byte to the masterboard data (75 bytes, 3.x: 74)."""
        return self.major >= 5


def _six(values: Sequence[float], what: str) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    if len(out) != 6:
        raise ValueError(f"{what} needs 6 values, got {len(out)}")
    return out


def _six_int(values: Sequence[int], what: str) -> tuple[int, ...]:
    out = tuple(int(v) for v in values)
    if len(out) != 6:
        raise ValueError(f"{what} needs 6 values, got {len(out)}")
    return out


def _need(body: bytes, size: int, what: str) -> None:
    if len(body) < size:
        raise PrimaryProtocolError(f"{what} body must be at least {size} bytes, got {len(body)}")


def _sub(state_type: int, body: bytes) -> bytes:
    return HEADER.pack(HEADER_SIZE_BYTES + len(body), state_type) + body


_ROBOT_MODE = struct.Struct(">Q7?bBdddB")
_ROBOT_MODE_3_2 = struct.Struct(">Q7?bBddd")  # 3.2-3.4: no trailing reserved byte


@dataclass(frozen=True)
class RobotModeData:
    """Robot mode data (3.5+ / 5.x layout; 3.2-3.4 without the trailing ``reserved``).

    Attributes:
        timestamp_us: controller time stamp, microseconds.
        robot_mode: -1..8 (7 RUNNING); control_mode: 0 position, 1 teach, 2 force, 3 torque.
        target_speed_fraction, speed_scaling, target_speed_fraction_limit: 0..1.
    """

    TYPE: ClassVar[StateType] = StateType.ROBOT_MODE_DATA
    timestamp_us: int
    is_real_robot_connected: bool
    is_real_robot_enabled: bool
    is_robot_power_on: bool
    is_emergency_stopped: bool
    is_protective_stopped: bool
    is_program_running: bool
    is_program_paused: bool
    robot_mode: int
    control_mode: int
    target_speed_fraction: float
    speed_scaling: float
    target_speed_fraction_limit: float
    reserved: int = 0

    def pack(self, layout: PrimaryLayout) -> bytes:
        values = (
            self.timestamp_us, self.is_real_robot_connected, self.is_real_robot_enabled,
            self.is_robot_power_on, self.is_emergency_stopped, self.is_protective_stopped,
            self.is_program_running, self.is_program_paused, self.robot_mode, self.control_mode,
            self.target_speed_fraction, self.speed_scaling, self.target_speed_fraction_limit,
        )  # fmt: skip
        if layout.robot_mode_trailing_reserved:
            return _sub(self.TYPE, _ROBOT_MODE.pack(*values, self.reserved))
        return _sub(self.TYPE, _ROBOT_MODE_3_2.pack(*values))

    @classmethod
    def unpack(cls, body: bytes, layout: PrimaryLayout) -> RobotModeData:
        codec = _ROBOT_MODE if layout.robot_mode_trailing_reserved else _ROBOT_MODE_3_2
        _need(body, codec.size, "robot mode data")
        return cls(*codec.unpack_from(body))


_JOINT = struct.Struct(">" + "dddffffB" * 6)


@dataclass(frozen=True)
class JointData:
    """Joint data: 6 values per field, base joint first.

    Attributes:
        q_actual_rad, q_target_rad: joint positions, rad; qd_actual_rad_s: rad/s.
        current_a, voltage_v, motor_temperature_c, micro_temperature_c: float32 on the wire.
        joint_mode: per-joint mode codes (253 RUNNING).
    """

    TYPE: ClassVar[StateType] = StateType.JOINT_DATA
    q_actual_rad: tuple[float, ...]
    q_target_rad: tuple[float, ...]
    qd_actual_rad_s: tuple[float, ...]
    current_a: tuple[float, ...]
    voltage_v: tuple[float, ...]
    motor_temperature_c: tuple[float, ...]
    micro_temperature_c: tuple[float, ...]
    joint_mode: tuple[int, ...]

    _FLOATS: ClassVar[tuple[str, ...]] = (
        "q_actual_rad", "q_target_rad", "qd_actual_rad_s", "current_a", "voltage_v",
        "motor_temperature_c", "micro_temperature_c",
    )  # fmt: skip

    def __post_init__(self) -> None:
        for name in self._FLOATS:
            object.__setattr__(self, name, _six(getattr(self, name), f"JointData.{name}"))
        object.__setattr__(self, "joint_mode", _six_int(self.joint_mode, "JointData.joint_mode"))

    def pack(self, layout: PrimaryLayout) -> bytes:
        columns = [getattr(self, name) for name in self._FLOATS] + [self.joint_mode]
        flat = [column[j] for j in range(6) for column in columns]
        return _sub(self.TYPE, _JOINT.pack(*flat))

    @classmethod
    def unpack(cls, body: bytes, layout: PrimaryLayout) -> JointData:
        _need(body, _JOINT.size, "joint data")
        flat = _JOINT.unpack_from(body)
        return cls(*(tuple(flat[k::8]) for k in range(8)))


_TOOL = struct.Struct(">BBddfBffB")


@dataclass(frozen=True)
class ToolData:
    """Tool data. Voltages V, current A, temperature degC; ``tool_mode`` 253 RUNNING."""

    TYPE: ClassVar[StateType] = StateType.TOOL_DATA
    analog_input_range2: int
    analog_input_range3: int
    analog_input2: float
    analog_input3: float
    tool_voltage_48v: float
    tool_output_voltage: int
    tool_current_a: float
    tool_temperature_c: float
    tool_mode: int

    def pack(self, layout: PrimaryLayout) -> bytes:
        return _sub(self.TYPE, _TOOL.pack(
            self.analog_input_range2, self.analog_input_range3, self.analog_input2,
            self.analog_input3, self.tool_voltage_48v, self.tool_output_voltage,
            self.tool_current_a, self.tool_temperature_c, self.tool_mode))  # fmt: skip

    @classmethod
    def unpack(cls, body: bytes, layout: PrimaryLayout) -> ToolData:
        _need(body, _TOOL.size, "tool data")
        return cls(*_TOOL.unpack_from(body))


_MB_HEAD = struct.Struct(">IIBBddbbddffffB??")
_MB_EUROMAP = struct.Struct(">IIff")
_MB_TAIL = struct.Struct(">IB?")
_MB_TAIL5 = struct.Struct(">IB?B")


@dataclass(frozen=True)
class Euromap67:
    """The Euromap67 (CB3) / IMMI (e-Series) interface block of the masterboard data."""

    input_bits: int
    output_bits: int
    voltage_24v: float
    current_a: float


@dataclass(frozen=True)
class MasterboardData:
    """Masterboard data. Analog values in V or A per their range/domain; voltages V, currents
    A, temperature degC. ``euromap67`` is None when the interface is not installed."""

    TYPE: ClassVar[StateType] = StateType.MASTERBOARD_DATA
    digital_input_bits: int
    digital_output_bits: int
    analog_input_range0: int
    analog_input_range1: int
    analog_input0: float
    analog_input1: float
    analog_output_domain0: int
    analog_output_domain1: int
    analog_output0: float
    analog_output1: float
    masterboard_temperature_c: float
    robot_voltage_48v: float
    robot_current_a: float
    master_io_current_a: float
    safety_mode: int
    in_reduced_mode: bool
    euromap67: Euromap67 | None = None
    reserved: int = 0
    operational_mode_selector_input: int = 0
    three_position_enabling_device_input: bool = False
    reserved2: int = 0
    """5.x only (not on the wire for 3.x)."""

    def pack(self, layout: PrimaryLayout) -> bytes:
        body = _MB_HEAD.pack(
            self.digital_input_bits, self.digital_output_bits, self.analog_input_range0,
            self.analog_input_range1, self.analog_input0, self.analog_input1,
            self.analog_output_domain0, self.analog_output_domain1, self.analog_output0,
            self.analog_output1, self.masterboard_temperature_c, self.robot_voltage_48v,
            self.robot_current_a, self.master_io_current_a, self.safety_mode,
            self.in_reduced_mode, self.euromap67 is not None)  # fmt: skip
        if self.euromap67 is not None:
            e = self.euromap67
            body += _MB_EUROMAP.pack(e.input_bits, e.output_bits, e.voltage_24v, e.current_a)
        tail = (self.reserved, self.operational_mode_selector_input,
                self.three_position_enabling_device_input)  # fmt: skip
        if layout.masterboard_trailing_reserved:
            body += _MB_TAIL5.pack(*tail, self.reserved2)
        else:
            body += _MB_TAIL.pack(*tail)
        return _sub(self.TYPE, body)

    @classmethod
    def unpack(cls, body: bytes, layout: PrimaryLayout) -> MasterboardData:
        _need(body, _MB_HEAD.size, "masterboard data")
        *head, installed = _MB_HEAD.unpack_from(body)
        offset = _MB_HEAD.size
        euromap = None
        if installed:
            _need(body, offset + _MB_EUROMAP.size, "masterboard data with Euromap67")
            euromap = Euromap67(*_MB_EUROMAP.unpack_from(body, offset))
            offset += _MB_EUROMAP.size
        tail = _MB_TAIL5 if layout.masterboard_trailing_reserved else _MB_TAIL
        _need(body, offset + tail.size, "masterboard data")
        rest = tail.unpack_from(body, offset)
        return cls(*head, euromap, *rest)  # type: ignore[call-arg]  # struct tuples


_CARTESIAN = struct.Struct(">12d")


@dataclass(frozen=True)
class CartesianInfo:
    """TCP pose and TCP offset, each ``[x, y, z, rx, ry, rz]`` (m, rotation vector rad); the
    pose in the base frame, the offset in the flange frame."""

    TYPE: ClassVar[StateType] = StateType.CARTESIAN_INFO
    tcp_pose: tuple[float, ...]
    tcp_offset: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "tcp_pose", _six(self.tcp_pose, "CartesianInfo.tcp_pose"))
        object.__setattr__(self, "tcp_offset", _six(self.tcp_offset, "CartesianInfo.tcp_offset"))

    def pack(self, layout: PrimaryLayout) -> bytes:
        return _sub(self.TYPE, _CARTESIAN.pack(*self.tcp_pose, *self.tcp_offset))

    @classmethod
    def unpack(cls, body: bytes, layout: PrimaryLayout) -> CartesianInfo:
        _need(body, _CARTESIAN.size, "cartesian info")
        v = _CARTESIAN.unpack_from(body)
        return cls(v[:6], v[6:])


_KINEMATICS = struct.Struct(">6I24dI")


@dataclass(frozen=True)
class KinematicsInfo:
    """The arm's calibrated DH parameters (standard convention), base joint first.

    Attributes:
        checksums: per-joint checksums (uint32; URSim sends 0xFFFFFFFF).
        dh_theta_rad, dh_a_m, dh_d_m, dh_alpha_rad: 6 values each.
        calibration_status: uint32 status word as the controller reports it.
    """

    TYPE: ClassVar[StateType] = StateType.KINEMATICS_INFO
    checksums: tuple[int, ...]
    dh_theta_rad: tuple[float, ...]
    dh_a_m: tuple[float, ...]
    dh_d_m: tuple[float, ...]
    dh_alpha_rad: tuple[float, ...]
    calibration_status: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "checksums", _six_int(self.checksums, "checksums"))
        for name in ("dh_theta_rad", "dh_a_m", "dh_d_m", "dh_alpha_rad"):
            object.__setattr__(self, name, _six(getattr(self, name), f"KinematicsInfo.{name}"))

    def pack(self, layout: PrimaryLayout) -> bytes:
        return _sub(self.TYPE, _KINEMATICS.pack(
            *self.checksums, *self.dh_theta_rad, *self.dh_a_m, *self.dh_d_m, *self.dh_alpha_rad,
            self.calibration_status))  # fmt: skip

    @classmethod
    def unpack(cls, body: bytes, layout: PrimaryLayout) -> KinematicsInfo:
        _need(body, _KINEMATICS.size, "kinematics info")
        v = _KINEMATICS.unpack_from(body)
        return cls(v[0:6], v[6:12], v[12:18], v[18:24], v[24:30], v[30])


_CONFIGURATION = struct.Struct(">12d12d5d24d4i")


@dataclass(frozen=True)
class ConfigurationData:
    """Configuration data: limits, defaults and the nominal DH table (6 values per field).

    Attributes:
        joint_min_rad, joint_max_rad: position limits, rad.
        joint_max_speed_rad_s, joint_max_acceleration_rad_s2: motion limits.
        v_joint_default_rad_s, a_joint_default_rad_s2, v_tool_default_m_s,
        a_tool_default_m_s2, eq_radius_m: move defaults.
        dh_a_m, dh_d_m, dh_alpha_rad, dh_theta_rad: the nominal DH table.
        robot_type: 1 UR5, 2 UR10, 3 UR3, ...
    """

    TYPE: ClassVar[StateType] = StateType.CONFIGURATION_DATA
    joint_min_rad: tuple[float, ...]
    joint_max_rad: tuple[float, ...]
    joint_max_speed_rad_s: tuple[float, ...]
    joint_max_acceleration_rad_s2: tuple[float, ...]
    v_joint_default_rad_s: float
    a_joint_default_rad_s2: float
    v_tool_default_m_s: float
    a_tool_default_m_s2: float
    eq_radius_m: float
    dh_a_m: tuple[float, ...]
    dh_d_m: tuple[float, ...]
    dh_alpha_rad: tuple[float, ...]
    dh_theta_rad: tuple[float, ...]
    masterboard_version: int
    controller_box_type: int
    robot_type: int
    robot_sub_type: int

    _SIXES: ClassVar[tuple[str, ...]] = (
        "joint_min_rad", "joint_max_rad", "joint_max_speed_rad_s",
        "joint_max_acceleration_rad_s2", "dh_a_m", "dh_d_m", "dh_alpha_rad", "dh_theta_rad",
    )  # fmt: skip

    def __post_init__(self) -> None:
        for name in self._SIXES:
            object.__setattr__(self, name, _six(getattr(self, name), f"ConfigurationData.{name}"))

    def pack(self, layout: PrimaryLayout) -> bytes:
        limits = [v for j in range(6) for v in (self.joint_min_rad[j], self.joint_max_rad[j])]
        motion = [v for j in range(6) for v in (self.joint_max_speed_rad_s[j],
                                               self.joint_max_acceleration_rad_s2[j])]  # fmt: skip
        return _sub(self.TYPE, _CONFIGURATION.pack(
            *limits, *motion, self.v_joint_default_rad_s, self.a_joint_default_rad_s2,
            self.v_tool_default_m_s, self.a_tool_default_m_s2, self.eq_radius_m, *self.dh_a_m,
            *self.dh_d_m, *self.dh_alpha_rad, *self.dh_theta_rad, self.masterboard_version,
            self.controller_box_type, self.robot_type, self.robot_sub_type))  # fmt: skip

    @classmethod
    def unpack(cls, body: bytes, layout: PrimaryLayout) -> ConfigurationData:
        _need(body, _CONFIGURATION.size, "configuration data")
        v = _CONFIGURATION.unpack_from(body)
        return cls(v[0:12:2], v[1:12:2], v[12:24:2], v[13:24:2], *v[24:29], v[29:35], v[35:41],
                   v[41:47], v[47:53], *v[53:57])  # type: ignore[call-arg]  # fmt: skip


@dataclass(frozen=True)
class RawSubPackage:
    """A sub-package this module does not model: its type and body, kept as they came."""

    state_type: int
    body: bytes

    def pack(self, layout: PrimaryLayout) -> bytes:
        return _sub(self.state_type, self.body)


SubPackage = (RobotModeData | JointData | ToolData | MasterboardData | CartesianInfo
              | KinematicsInfo | ConfigurationData | RawSubPackage)  # fmt: skip
_MODELED: dict[int, type[SubPackage]] = {
    cls.TYPE: cls
    for cls in (RobotModeData, JointData, ToolData, MasterboardData, CartesianInfo,
                KinematicsInfo, ConfigurationData)
}  # fmt: skip
P = TypeVar("P", RobotModeData, JointData, ToolData, MasterboardData, CartesianInfo,
            KinematicsInfo, ConfigurationData)  # fmt: skip


def _frame(message_type: int, payload: bytes) -> bytes:
    size = HEADER_SIZE_BYTES + len(payload)
    if size > MAX_MESSAGE_SIZE_BYTES:
        raise PrimaryProtocolError(f"message of {size} bytes exceeds {MAX_MESSAGE_SIZE_BYTES}")
    return HEADER.pack(size, message_type) + payload


@dataclass(frozen=True)
class RobotStateMessage:
    """A robot state message (type 16): sub-packages in wire order."""

    packages: tuple[SubPackage, ...]

    def pack(self, layout: PrimaryLayout) -> bytes:
        """The complete message (header included)."""
        return _frame(MessageType.ROBOT_STATE, b"".join(p.pack(layout) for p in self.packages))

    def get(self, kind: type[P]) -> P | None:
        """The first sub-package of class ``kind``, or None."""
        for package in self.packages:
            if isinstance(package, kind):
                return package
        return None

    @classmethod
    def unpack(
        cls, payload: bytes, layout: PrimaryLayout, only: Collection[int] | None = None
    ) -> RobotStateMessage:
        """Decode the payload after the 5-byte message header.

        ``only``: the sub-package types to decode; the others stay :class:`RawSubPackage`
        (a client that needs one package is not stopped by another it cannot read).
        """
        packages: list[SubPackage] = []
        offset = 0
        while offset < len(payload):
            if len(payload) - offset < HEADER_SIZE_BYTES:
                raise PrimaryProtocolError(f"{len(payload) - offset} stray bytes after the "
                                           "last sub-package")  # fmt: skip
            size, state_type = HEADER.unpack_from(payload, offset)
            if size < HEADER_SIZE_BYTES or offset + size > len(payload):
                raise PrimaryProtocolError(
                    f"sub-package type {state_type} announces {size} bytes, "
                    f"{len(payload) - offset} left in the message"
                )
            body = payload[offset + HEADER_SIZE_BYTES : offset + size]
            kind = _MODELED.get(state_type) if only is None or state_type in only else None
            packages.append(kind.unpack(body, layout) if kind is not None  # type: ignore[union-attr]
                            else RawSubPackage(state_type, body))  # fmt: skip
            offset += size
        return cls(tuple(packages))


_ROBOT_MESSAGE_HEAD = struct.Struct(">Qbb")
_VERSION_NUMBERS = struct.Struct(">BBii")


@dataclass(frozen=True)
class VersionMessage:
    """The version message sent on connect (message type 20, robot message type 3).

    Attributes:
        project_name: ``"URControl"``; at most 127 bytes of UTF-8.
        major_version, minor_version (uint8), bugfix_version, build_number (int32).
        build_date: free text (``"04-10-2025, 00:25:33"``).
        timestamp: uint64 (0 on URSim), source: int8 (-2).
    """

    project_name: str
    major_version: int
    minor_version: int
    bugfix_version: int
    build_number: int
    build_date: str
    timestamp: int = 0
    source: int = MESSAGE_SOURCE_ROBOT_INTERFACE

    def __post_init__(self) -> None:
        if len(self.project_name.encode()) > 127:
            raise ValueError("project_name must fit in 127 bytes")

    @property
    def version(self) -> tuple[int, int, int, int]:
        """(major, minor, bugfix, build)."""
        return (self.major_version, self.minor_version, self.bugfix_version, self.build_number)

    def pack(self) -> bytes:
        """The complete message (header included)."""
        name = self.project_name.encode()
        payload = (_ROBOT_MESSAGE_HEAD.pack(self.timestamp, self.source, RobotMessageType.VERSION)
                   + struct.pack(">b", len(name)) + name
                   + _VERSION_NUMBERS.pack(self.major_version, self.minor_version,
                                           self.bugfix_version, self.build_number)
                   + self.build_date.encode())  # fmt: skip
        return _frame(MessageType.ROBOT_MESSAGE, payload)

    @classmethod
    def unpack_body(cls, timestamp: int, source: int, body: bytes) -> VersionMessage:
        """Decode the body after the robot message head (timestamp, source, type)."""
        _need(body, 1, "version message")
        n = struct.unpack_from(">b", body)[0]
        if n < 0:
            raise PrimaryProtocolError(f"version message project name length {n} < 0")
        _need(body, 1 + n + _VERSION_NUMBERS.size, "version message")
        name = body[1 : 1 + n].decode("utf-8", errors="replace")
        numbers = _VERSION_NUMBERS.unpack_from(body, 1 + n)
        date = body[1 + n + _VERSION_NUMBERS.size :].decode("utf-8", errors="replace")
        return cls(name, *numbers, date, timestamp, source)  # type: ignore[call-arg]


@dataclass(frozen=True)
class RawRobotMessage:
    """A robot message (type 20) other than the version message: head and raw body."""

    timestamp: int
    source: int
    message_type: int
    body: bytes


@dataclass(frozen=True)
class RawMessage:
    """A message of a type this module does not decode (program state, safety setup, ...)."""

    message_type: int
    payload: bytes


Message = RobotStateMessage | VersionMessage | RawRobotMessage | RawMessage


def decode_message(frame: bytes, layout: PrimaryLayout | None) -> Message:
    """Decode one complete message (as :class:`MessageDecoder` cuts them).

    A robot state message needs the ``layout`` of the controller (from its version message);
    with ``layout=None`` it comes back as :class:`RawMessage`.

    Raises:
        PrimaryProtocolError: a size that does not match, a truncated or corrupt body.
    """
    if len(frame) < HEADER_SIZE_BYTES:
        raise PrimaryProtocolError(f"message of {len(frame)} bytes is shorter than its header")
    size, message_type = HEADER.unpack_from(frame)
    if size != len(frame):
        raise PrimaryProtocolError(f"message announces {size} bytes, got {len(frame)}")
    payload = frame[HEADER_SIZE_BYTES:]
    if message_type == MessageType.ROBOT_STATE and layout is not None:
        return RobotStateMessage.unpack(payload, layout)
    if message_type == MessageType.ROBOT_MESSAGE:
        _need(payload, _ROBOT_MESSAGE_HEAD.size, "robot message")
        timestamp, source, kind = _ROBOT_MESSAGE_HEAD.unpack_from(payload)
        body = payload[_ROBOT_MESSAGE_HEAD.size :]
        if kind == RobotMessageType.VERSION:
            return VersionMessage.unpack_body(timestamp, source, body)
        return RawRobotMessage(timestamp, source, kind, body)
    return RawMessage(message_type, payload)


class MessageDecoder:
    """Cuts a byte stream into complete messages; never touches a socket."""

    def __init__(self) -> None:
        self._buffer = bytearray()

    def feed(self, data: bytes) -> list[bytes]:
        """Consume ``data``; return the complete messages it finishes, in order.

        Raises:
            PrimaryProtocolError: an announced size below 5 or above
                :data:`MAX_MESSAGE_SIZE_BYTES` (the stream is not a primary interface).
        """
        self._buffer += data
        frames: list[bytes] = []
        while len(self._buffer) >= HEADER_SIZE_BYTES:
            size, message_type = HEADER.unpack_from(self._buffer)
            if not HEADER_SIZE_BYTES <= size <= MAX_MESSAGE_SIZE_BYTES:
                raise PrimaryProtocolError(
                    f"message type {message_type} announces {size} bytes: not a primary stream"
                )
            if len(self._buffer) < size:
                break
            frames.append(bytes(self._buffer[:size]))
            del self._buffer[:size]
        return frames
