"""Reading a controller's primary interface (TCP 30001): its version and arm kinematics.

A blocking-socket adapter over :mod:`drivers.wire.primary`: connect, take the version message
the controller sends first (it fixes the layouts), then read robot state messages until one
carries the kinematics info (the calibrated DH parameters and per-joint checksums) and the
configuration data (robot type). Works with any controller that speaks the primary interface
of 3.5+ or 5.x: the mock, URSim, a real arm. Every wait is bounded by one deadline.

:func:`read_calibration` turns what was read into a :class:`planner.calibration.ArmCalibration`
(DH deltas from the nominal table of the robot model).
"""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass

from drivers.errors import DriverError
from drivers.wire.errors import PrimaryProtocolError, WireError
from drivers.wire.primary import (
    HEADER,
    PRIMARY_PORT,
    ConfigurationData,
    KinematicsInfo,
    MessageDecoder,
    MessageType,
    PrimaryLayout,
    RawSubPackage,
    RobotStateMessage,
    StateType,
    VersionMessage,
    decode_message,
)
from planner.calibration import ArmCalibration, DhParameters
from planner.robot import ROBOTS, robot_for_type

DEFAULT_TIMEOUT_S = 5.0
"""Longest wait for the version message plus the kinematics info, s (state comes at 10 Hz)."""
ROBOT_TYPE_NAMES = {1: "UR5", 2: "UR10", 3: "UR3", 4: "UR16", 5: "UR18", 6: "UR8 Long",
                    7: "UR20", 8: "UR30", 9: "UR15"}  # fmt: skip
"""Configuration data robot type codes (UR's numbering)."""


class PrimaryClientError(DriverError):
    """The primary interface could not be read: refused, silent, closed or not a primary stream.

    Attributes:
        host, port: the controller address.
    """

    def __init__(self, message: str, host: str, port: int) -> None:
        self.host, self.port = host, port
        super().__init__(message)


@dataclass(frozen=True)
class ControllerKinematics:
    """What :func:`read_kinematics` read.

    Attributes:
        version: the controller's version message.
        kinematics: its kinematics info (calibrated DH, checksums).
        configuration: its configuration data (nominal DH, limits, robot type).
    """

    version: VersionMessage
    kinematics: KinematicsInfo
    configuration: ConfigurationData

    @property
    def version_text(self) -> str:
        """``"3.15.8.106339"``."""
        return ".".join(str(v) for v in self.version.version)

    def robot_model(self) -> str:
        """The planner's model name of the arm (``ur5`` a CB3 UR5, ``ur10e`` an e-Series UR10):
        the robot type code and the software generation (3.x CB3, 5.x e-Series), looked up in
        :data:`planner.robot.ROBOTS`.

        Raises:
            DriverError: a robot type the planner has no table for.
        """
        return model_name(self.version, self.configuration)


def model_name(version: VersionMessage, configuration: ConfigurationData) -> str:
    """The planner's model name of the arm a controller reports (see
    :meth:`ControllerKinematics.robot_model`; raises :class:`DriverError` likewise)."""
    code = configuration.robot_type
    major = version.major_version
    generation = {3: "cb3", 5: "e-series"}.get(major)
    robot = None if generation is None else robot_for_type(code, generation)
    if robot is not None:
        return robot.name
    name = ROBOT_TYPE_NAMES.get(code, f"robot type {code}")
    text = ".".join(str(v) for v in version.version)
    raise DriverError(f"the controller reports a {name} (software {text}); the "
                      f"planner's robot table has {', '.join(ROBOTS)}")  # fmt: skip


_DECODED = (StateType.CONFIGURATION_DATA,)
"""Decoded as the state arrives; the kinematics info is decoded by :func:`_kinematics`."""


def read_kinematics(
    host: str, port: int = PRIMARY_PORT, timeout_s: float = DEFAULT_TIMEOUT_S
) -> ControllerKinematics:
    """Connect to ``host:port`` and read the version, kinematics info and configuration data.

    Raises:
        PrimaryClientError: no connection, no version message first, no kinematics info
            within ``timeout_s``, a closed socket, or bytes that are not a primary stream.
    """
    version, kinematics, configuration = _read(host, port, timeout_s, None)
    if kinematics is None:  # pragma: no cover - _read waits for it without a grace period
        raise PrimaryClientError("no kinematics info", host, port)
    return ControllerKinematics(version, kinematics, configuration)


KINEMATICS_GRACE_S = 1.0
"""How long :func:`read_identity` waits for the kinematics info once the configuration data
is in, s (state comes at 10 Hz; a controller may send the DH only when it changes)."""


@dataclass(frozen=True)
class ControllerIdentity:
    """Which arm a controller says it is (:func:`read_identity`).

    Attributes:
        robot: the planner's model name (``"ur10e"``), from the robot type and generation.
        calibration_checksum: :attr:`planner.calibration.ArmCalibration.checksum` of the DH
            table its kinematics info reports, or None when it reported none in time.
        version_text: the controller's software version.
    """

    robot: str
    calibration_checksum: str | None
    version_text: str


def read_identity(
    host: str, port: int = PRIMARY_PORT, timeout_s: float = DEFAULT_TIMEOUT_S
) -> ControllerIdentity:
    """The model and the calibrated table's checksum the controller at ``host`` reports.

    Raises:
        PrimaryClientError: see :func:`read_kinematics` (the kinematics info may be missing:
            the checksum is then None); also an arm the planner has no model for.
    """
    version, kinematics, configuration = _read(host, port, timeout_s, KINEMATICS_GRACE_S)
    try:
        name = model_name(version, configuration)
    except DriverError as exc:
        raise PrimaryClientError(str(exc), host, port) from None
    checksum = None
    if kinematics is not None:
        dh = DhParameters(kinematics.dh_a_m, kinematics.dh_d_m, kinematics.dh_alpha_rad,
                          kinematics.dh_theta_rad)  # fmt: skip
        checksum = ArmCalibration.from_dh(name, dh).checksum
    return ControllerIdentity(name, checksum, ".".join(str(v) for v in version.version))


def _read(
    host: str, port: int, timeout_s: float, kinematics_grace_s: float | None
) -> tuple[VersionMessage, KinematicsInfo | None, ConfigurationData]:
    """Version, kinematics info and configuration data of ``host:port``. With
    ``kinematics_grace_s`` the kinematics info is waited for only that long after the
    configuration data (None when it did not come); without, until ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    grace_end: float | None = None
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except OSError as exc:
        raise PrimaryClientError(f"cannot connect: {exc.strerror or exc}", host, port) from None
    decoder = MessageDecoder()
    version: VersionMessage | None = None
    layout: PrimaryLayout | None = None
    kinematics: KinematicsInfo | None = None
    configuration: ConfigurationData | None = None
    try:
        with sock:
            while kinematics is None or configuration is None:
                now = time.monotonic()
                if configuration is not None and kinematics_grace_s is not None:
                    if grace_end is None:
                        grace_end = min(now + kinematics_grace_s, deadline)
                    if now >= grace_end:
                        break  # no kinematics info in time: the caller goes without it
                remaining = (deadline if grace_end is None else grace_end) - now
                if remaining <= 0:
                    missing = ("version message" if version is None else "kinematics info"
                               if kinematics is None else "configuration data")  # fmt: skip
                    raise PrimaryClientError(f"no {missing} within {timeout_s:g} s", host, port)
                sock.settimeout(remaining)
                try:
                    data = sock.recv(65536)
                except TimeoutError:
                    continue
                except OSError as exc:
                    raise PrimaryClientError(f"connection failed: {exc.strerror or exc}", host,
                                             port) from None  # fmt: skip
                if not data:
                    raise PrimaryClientError("the controller closed the connection", host, port)
                for frame in decoder.feed(data):
                    message = decode_message(frame, None)
                    if version is None:
                        if not isinstance(message, VersionMessage):
                            raise PrimaryClientError("the first message is not a version "
                                                     "message: not a primary interface", host,
                                                     port)  # fmt: skip
                        version = message
                        layout = PrimaryLayout.for_version(version.version)
                        continue
                    if layout is None or HEADER.unpack_from(frame)[1] != MessageType.ROBOT_STATE:
                        continue
                    state = RobotStateMessage.unpack(frame[HEADER.size :], layout, _DECODED)
                    configuration = state.get(ConfigurationData) or configuration
                    kinematics = _kinematics(state, layout) or kinematics
    except WireError as exc:
        raise PrimaryClientError(str(exc), host, port) from None
    if version is None or configuration is None:  # the loop ends only once they were read
        raise PrimaryClientError("no version message or configuration data", host, port)
    return version, kinematics, configuration


def _kinematics(state: RobotStateMessage, layout: PrimaryLayout) -> KinematicsInfo | None:
    """The full kinematics info of ``state``, or None (absent, or only its status word: some
    controllers send the DH parameters only when they change)."""
    for package in state.packages:
        if isinstance(package, RawSubPackage) and package.state_type == StateType.KINEMATICS_INFO:
            try:
                return KinematicsInfo.unpack(package.body, layout)
            except PrimaryProtocolError:
                continue
    return None


def read_calibration(
    host: str, port: int = PRIMARY_PORT, timeout_s: float = DEFAULT_TIMEOUT_S,
    robot: str | None = None,
) -> ArmCalibration:  # fmt: skip
    """The arm calibration of the controller at ``host``: its kinematics info as deltas from
    the nominal table of ``robot`` (default: the model the controller reports).

    Raises:
        PrimaryClientError: see :func:`read_kinematics`; also an arm the planner has no model
            for (pass ``robot`` to compare with a model anyway).
    """
    read = read_kinematics(host, port, timeout_s)
    try:
        name = robot.lower() if robot else read.robot_model()
    except DriverError as exc:
        raise PrimaryClientError(str(exc), host, port) from None
    k = read.kinematics
    dh = DhParameters(k.dh_a_m, k.dh_d_m, k.dh_alpha_rad, k.dh_theta_rad)
    return ArmCalibration.from_dh(name, dh, checksums=k.checksums,
                                  calibration_status=k.calibration_status,
                                  controller_version=read.version_text)  # fmt: skip
