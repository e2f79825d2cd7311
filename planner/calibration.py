"""Per-arm kinematic calibration: DH parameters as offsets from a robot model's nominal table.

A UR controller reports the calibrated Denavit-Hartenberg parameters of its arm in the
*kinematics info* package of its primary interface: per joint ``a`` (m), ``d`` (m), ``alpha``
(rad) and ``theta`` (rad, a joint-zero offset), plus one checksum per joint. This module holds
them relative to the nominal table of the robot model (:data:`planner.robot.ROBOTS`), so one
file serves any tool that starts from the nominal model, and writes/reads the calibration file::

    # urtraj calibration: DH deltas relative to the nominal ur5 table (planner/robot.py)
    format = "urtraj-calibration"
    version = 1
    robot = "ur5"
    controller_version = "3.15.8.106339"   # informational: what reported it
    calibration_status = 0                 # as the controller reported it (uint32)

    [[joint]]                              # six tables, base joint first
    delta_a_m = 0.0
    delta_d_m = 0.0002
    delta_alpha_rad = 0.0
    delta_theta_rad = -1.5e-5
    checksum = 4294967295                  # the controller's per-joint checksum (uint32)

Calibrated parameter = nominal + delta, per joint, in the standard (distal) DH convention of
:mod:`planner.robot`: ``T_i = Rz(q_i + theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``. Deltas are not
bounded: a raw UR calibration may move ``d`` and ``theta`` of the parallel joints by large
amounts that cancel along the chain. ``checksum`` is optional when a file is written by hand.
The planner uses a calibration through :meth:`ArmCalibration.apply` (a calibrated
:class:`~planner.robot.RobotModel`); it first refuses deltas implausible for a factory
calibration (:meth:`ArmCalibration.check_plausible`: 10 mm, 1 deg), which the IK refinement
from the nominal structure needs.
"""

from __future__ import annotations

import math
import struct
import sys
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ScenarioError
from .robot import ROBOTS, RobotModel, get_robot

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

FloatArray = NDArray[np.float64]

FORMAT_NAME = "urtraj-calibration"
FORMAT_VERSION = 1
UINT32_MAX = 0xFFFFFFFF
MAX_DELTA_LENGTH_M = 0.010
"""Largest |delta a| or |delta d| of a calibration the planner uses, m (10 mm)."""
MAX_DELTA_ANGLE_RAD = math.radians(1.0)
"""Largest |delta alpha| or |delta theta| of a calibration the planner uses, rad (1 deg)."""
_JOINT_KEYS = ("delta_a_m", "delta_d_m", "delta_alpha_rad", "delta_theta_rad")
_TOP_KEYS = {"format", "version", "robot", "controller_version", "calibration_status", "joint"}


class CalibrationError(ScenarioError):
    """A calibration file or value is invalid (bad input: CLI exit code 2).

    Attributes (from :class:`~planner.errors.ScenarioError`): ``source`` (file name) and
    ``key`` (``"joint[2].delta_d_m"``).
    """


def _six(values: Sequence[float], what: str) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    if len(out) != 6 or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what} needs 6 finite values, got {values!r}")
    return out


@dataclass(frozen=True)
class DhParameters:
    """Absolute DH parameters of one arm, standard convention, base joint first.

    Attributes:
        a_m, d_m: link lengths and offsets, metres, 6 values each.
        alpha_rad: link twists, radians, 6 values.
        theta_rad: joint-zero offsets, radians, 6 values (0 on the nominal table).
    """

    a_m: tuple[float, ...]
    d_m: tuple[float, ...]
    alpha_rad: tuple[float, ...]
    theta_rad: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("a_m", "d_m", "alpha_rad", "theta_rad"):
            object.__setattr__(self, name, _six(getattr(self, name), f"DhParameters.{name}"))

    @classmethod
    def nominal(cls, robot: RobotModel) -> DhParameters:
        """The robot model's nominal table (theta offsets 0)."""
        return cls(robot.a_m, robot.d_m, robot.alpha_rad, (0.0,) * 6)

    def as_array(self) -> FloatArray:
        """``[a, d, alpha, theta]`` rows, shape (4, 6) (m, m, rad, rad)."""
        return np.array([self.a_m, self.d_m, self.alpha_rad, self.theta_rad], dtype=float)


@dataclass(frozen=True)
class ArmCalibration:
    """The calibration of one arm: per-joint DH deltas from ``robot``'s nominal table.

    Attributes:
        robot: the robot model name (a key of :data:`planner.robot.ROBOTS`).
        delta_a_m, delta_d_m: metres, 6 values each.
        delta_alpha_rad, delta_theta_rad: radians, 6 values each.
        checksums: the controller's per-joint checksums (6 uint32), or None if unknown.
        calibration_status: the controller's calibration status word (uint32), as reported.
        controller_version: the software version of the controller it was read from ("" if
            written by hand); informational only.
    """

    robot: str
    delta_a_m: tuple[float, ...] = (0.0,) * 6
    delta_d_m: tuple[float, ...] = (0.0,) * 6
    delta_alpha_rad: tuple[float, ...] = (0.0,) * 6
    delta_theta_rad: tuple[float, ...] = (0.0,) * 6
    checksums: tuple[int, ...] | None = None
    calibration_status: int = 0
    controller_version: str = ""

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ValueError(f"unknown robot model {self.robot!r} (expected one of {list(ROBOTS)})")
        for name in _JOINT_KEYS:
            object.__setattr__(self, name, _six(getattr(self, name), f"ArmCalibration.{name}"))
        if self.checksums is not None:
            sums = tuple(int(c) for c in self.checksums)
            if len(sums) != 6 or not all(0 <= c <= UINT32_MAX for c in sums):
                raise ValueError(f"checksums must be 6 uint32 values, got {self.checksums!r}")
            object.__setattr__(self, "checksums", sums)
        if not 0 <= self.calibration_status <= UINT32_MAX:
            raise ValueError(f"calibration_status must be a uint32, got {self.calibration_status}")

    @property
    def model(self) -> RobotModel:
        """The nominal robot model the deltas are relative to."""
        return ROBOTS[self.robot]

    def dh(self) -> DhParameters:
        """Calibrated absolute DH parameters: nominal + delta, per joint."""
        nominal = DhParameters.nominal(self.model).as_array()
        deltas = np.array([self.delta_a_m, self.delta_d_m, self.delta_alpha_rad,
                           self.delta_theta_rad])  # fmt: skip
        a, d, alpha, theta = (tuple(row.tolist()) for row in nominal + deltas)
        return DhParameters(a, d, alpha, theta)

    def apply(self, nominal: RobotModel | None = None) -> RobotModel:
        """The calibrated arm: ``nominal`` (default :attr:`model`) with the calibrated DH
        table and joint-zero offsets; name, limits and generation unchanged.

        Raises:
            ValueError: ``nominal`` is another robot model than the calibration's.
        """
        base = self.model if nominal is None else nominal
        if base.name != self.robot:
            raise ValueError(f"the calibration is for robot {self.robot!r}, not {base.name!r}")
        dh = self.dh()
        return replace(base, a_m=dh.a_m, d_m=dh.d_m, alpha_rad=dh.alpha_rad,
                       theta_offset_rad=dh.theta_rad)  # fmt: skip

    @property
    def checksum(self) -> str:
        """One checksum of the calibrated table, 8 hex digits: CRC-32 of the 24 calibrated DH
        values (a, d, alpha, theta per joint, big-endian doubles). Recorded in the trajectory
        sidecar; independent of the controller's per-joint :attr:`checksums`."""
        packed = struct.pack(">24d", *self.dh().as_array().T.ravel())
        return f"{zlib.crc32(packed):08x}"

    def check_plausible(self, *, source: str = "") -> None:
        """Refuse deltas too large for a factory calibration of a nominal arm: the planner
        starts its IK on the nominal structure and refines it, which needs small deltas.

        Raises:
            CalibrationError: |delta a| or |delta d| > :data:`MAX_DELTA_LENGTH_M`, or
                |delta alpha| or |delta theta| > :data:`MAX_DELTA_ANGLE_RAD`; names the joint.
        """
        checks = (("delta_a_m", MAX_DELTA_LENGTH_M, 1e3, "mm"),
                  ("delta_d_m", MAX_DELTA_LENGTH_M, 1e3, "mm"),
                  ("delta_alpha_rad", MAX_DELTA_ANGLE_RAD, 180.0 / math.pi, "deg"),
                  ("delta_theta_rad", MAX_DELTA_ANGLE_RAD, 180.0 / math.pi, "deg"))  # fmt: skip
        for key, limit, scale, unit in checks:
            for j, value in enumerate(getattr(self, key)):
                if abs(value) > limit:
                    raise CalibrationError(
                        f"{value * scale:.6g} {unit} is implausible for a calibrated "
                        f"{self.robot} (|delta| <= {limit * scale:g} {unit})",
                        source=source,
                        key=f"joint[{j}].{key}",
                    )

    @classmethod
    def from_dh(
        cls, robot: str, dh: DhParameters, *, checksums: Sequence[int] | None = None,
        calibration_status: int = 0, controller_version: str = "",
    ) -> ArmCalibration:  # fmt: skip
        """The deltas of absolute parameters ``dh`` (as a controller reports them) from
        ``robot``'s nominal table. ``from_dh(r, cal.dh())`` equals ``cal`` to within one
        rounding of the nominal value (float subtraction), and ``.dh()`` of the result
        reproduces ``dh`` exactly whenever a delta is small against its nominal value."""
        nominal = DhParameters.nominal(get_robot(robot)).as_array()
        a, d, alpha, theta = (tuple(row.tolist()) for row in dh.as_array() - nominal)
        return cls(robot.lower(), a, d, alpha, theta,
                   None if checksums is None else tuple(checksums), calibration_status,
                   controller_version)  # fmt: skip


def format_calibration_toml(cal: ArmCalibration) -> str:
    """The calibration file text (see the module docstring); floats are written with ``repr``
    so reading the file back gives the same numbers bit for bit."""
    lines = [
        f"# urtraj calibration: DH deltas relative to the nominal {cal.robot} table "
        "(planner/robot.py)",
        "# calibrated = nominal + delta per joint; a, d in m; alpha, theta in rad",
        f'format = "{FORMAT_NAME}"',
        f"version = {FORMAT_VERSION}",
        f'robot = "{cal.robot}"',
    ]
    if cal.controller_version:
        lines.append(f'controller_version = "{_toml_string(cal.controller_version)}"')
    lines.append(f"calibration_status = {cal.calibration_status}")
    for i in range(6):
        lines += ["", f"[[joint]]  # joint {i}"]
        lines += [f"{key} = {getattr(cal, key)[i]!r}" for key in _JOINT_KEYS]
        if cal.checksums is not None:
            lines.append(f"checksum = {cal.checksums[i]}")
    return "\n".join(lines) + "\n"


def _toml_string(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', '\\"')


def parse_calibration_toml(text: str, *, source: str = "<string>") -> ArmCalibration:
    """Parse and validate calibration file text.

    Raises:
        CalibrationError: syntax, unknown or missing keys, wrong counts or types, non-finite
            numbers; the message names the file, the key and the value.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"TOML syntax error: {exc}", source=source) from None
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise CalibrationError(f"unknown key(s) {unknown}", source=source, key=unknown[0])
    if data.get("format", FORMAT_NAME) != FORMAT_NAME:
        raise CalibrationError(f"{data['format']!r} is not {FORMAT_NAME!r}", source=source,
                               key="format")  # fmt: skip
    if data.get("version", FORMAT_VERSION) != FORMAT_VERSION:
        raise CalibrationError(f"version {data['version']!r} is not {FORMAT_VERSION}",
                               source=source, key="version")  # fmt: skip
    robot = data.get("robot")
    if not isinstance(robot, str) or robot.lower() not in ROBOTS:
        raise CalibrationError(f"{robot!r} is not one of {', '.join(ROBOTS)}", source=source,
                               key="robot")  # fmt: skip
    joints = data.get("joint")
    if not isinstance(joints, list) or len(joints) != 6:
        count = len(joints) if isinstance(joints, list) else 0
        raise CalibrationError(f"needs 6 [[joint]] tables, got {count}", source=source,
                               key="joint")  # fmt: skip
    columns: dict[str, list[float]] = {key: [] for key in _JOINT_KEYS}
    sums: list[int] = []
    for i, joint in enumerate(joints):
        extra = sorted(set(joint) - set(_JOINT_KEYS) - {"checksum"})
        if extra:
            raise CalibrationError(f"unknown key(s) {extra}", source=source,
                                   key=f"joint[{i}].{extra[0]}")  # fmt: skip
        for key in _JOINT_KEYS:
            columns[key].append(_finite(joint.get(key, 0.0), source, f"joint[{i}].{key}"))
        if "checksum" in joint:
            sums.append(_uint32(joint["checksum"], source, f"joint[{i}].checksum"))
    if sums and len(sums) != 6:
        raise CalibrationError("checksum must be given for all six joints or none",
                               source=source, key="joint.checksum")  # fmt: skip
    status = _uint32(data.get("calibration_status", 0), source, "calibration_status")
    version = data.get("controller_version", "")
    if not isinstance(version, str):
        raise CalibrationError(f"{version!r} is not a string", source=source,
                               key="controller_version")  # fmt: skip
    return ArmCalibration(
        robot.lower(), delta_a_m=tuple(columns["delta_a_m"]),
        delta_d_m=tuple(columns["delta_d_m"]), delta_alpha_rad=tuple(columns["delta_alpha_rad"]),
        delta_theta_rad=tuple(columns["delta_theta_rad"]),
        checksums=tuple(sums) if sums else None, calibration_status=status,
        controller_version=version,
    )  # fmt: skip


def _finite(value: Any, source: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CalibrationError(f"{value!r} is not a finite number", source=source, key=key)
    return float(value)


def _uint32(value: Any, source: str, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= UINT32_MAX:
        raise CalibrationError(f"{value!r} is not an integer in 0..{UINT32_MAX}", source=source,
                               key=key)  # fmt: skip
    return value


def read_calibration(path: str | Path) -> ArmCalibration:
    """Read a calibration file.

    Raises:
        CalibrationError: the file cannot be read or is invalid.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise CalibrationError(f"cannot read the file: {exc.strerror or exc}",
                               source=str(p)) from None  # fmt: skip
    return parse_calibration_toml(text, source=str(p))
