"""Kinematic limits of a planning problem, in SI units (metres, radians, seconds).

Scenario files state limits in the paper's units (deg/s, mm/s, ...); :mod:`planner.scenario`
converts them. Each vector has one entry per axis: six joints, or the six pose-space axes
``(x, y, z, phi0, phi1, phi2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .safety import SAFETY_FIELDS, SafetyLimitError, SafetyLimits

FloatArray = NDArray[np.float64]


def _check(name: str, values: FloatArray | None, size: int) -> None:
    if values is None:
        return
    if values.shape != (size,):
        raise ValueError(f"{name} needs {size} values, got shape {values.shape}")
    if not np.all(np.isfinite(values)) or np.any(values <= 0.0):
        raise ValueError(f"{name} must be finite and positive, got {values.tolist()}")


@dataclass(frozen=True)
class Limits:
    """Joint and Cartesian limits, symmetric (|value| <= limit).

    Attributes:
        joint_velocity_rad_s: (6,) rad/s.
        joint_acceleration_rad_s2: (6,) rad/s^2.
        cartesian_position_m: (3,) m, bound on |x|, |y|, |z| of the flange in the base frame.
        cartesian_velocity: (6,) m/s x3 then rad/s x3 (rates of the orientation coordinates).
        cartesian_acceleration: (6,) m/s^2 x3 then rad/s^2 x3.
        joint_jerk_rad_s3: optional (6,) rad/s^3.
        cartesian_jerk: optional (6,) m/s^3 x3 then rad/s^3 x3.
        safety: optional safety-page limits (tool and elbow speed, stopping time), see
            :mod:`planner.safety`; None when the scenario sets none.
    """

    joint_velocity_rad_s: FloatArray
    joint_acceleration_rad_s2: FloatArray
    cartesian_position_m: FloatArray
    cartesian_velocity: FloatArray
    cartesian_acceleration: FloatArray
    joint_jerk_rad_s3: FloatArray | None = None
    cartesian_jerk: FloatArray | None = None
    safety: SafetyLimits | None = None

    def __post_init__(self) -> None:
        _check("joint_velocity_rad_s", self.joint_velocity_rad_s, 6)
        _check("joint_acceleration_rad_s2", self.joint_acceleration_rad_s2, 6)
        _check("cartesian_position_m", self.cartesian_position_m, 3)
        _check("cartesian_velocity", self.cartesian_velocity, 6)
        _check("cartesian_acceleration", self.cartesian_acceleration, 6)
        _check("joint_jerk_rad_s3", self.joint_jerk_rad_s3, 6)
        _check("cartesian_jerk", self.cartesian_jerk, 6)

    def to_json(self) -> dict[str, Any]:
        """Plain-JSON form in SI units (the keys carry the units); ``safety`` only when set."""

        def conv(a: FloatArray | None) -> list[float] | None:
            return None if a is None else [float(v) for v in a]

        return {
            "joint_velocity_rad_s": conv(self.joint_velocity_rad_s),
            "joint_acceleration_rad_s2": conv(self.joint_acceleration_rad_s2),
            "joint_jerk_rad_s3": conv(self.joint_jerk_rad_s3),
            "cartesian_position_m": conv(self.cartesian_position_m),
            "cartesian_velocity_m_s_rad_s": conv(self.cartesian_velocity),
            "cartesian_acceleration_m_s2_rad_s2": conv(self.cartesian_acceleration),
            "cartesian_jerk_m_s3_rad_s3": conv(self.cartesian_jerk),
            **({} if self.safety is None else {SAFETY_JSON_KEY: self.safety.to_json()}),
        }

    @classmethod
    def from_json(cls, data: object) -> Limits:
        """Inverse of :meth:`to_json`, strictly: the keys of :data:`JSON_KEYS` only, each a list
        of the right number of finite positive numbers (JSON numbers, not strings or booleans),
        the jerk entries optional (absent or null).

        Raises:
            LimitsFormatError: naming the key, the entry and its unit.
        """
        if not isinstance(data, dict):
            raise LimitsFormatError(f"must be an object, got {type(data).__name__}")
        unknown = sorted(set(data) - set(JSON_KEYS) - {SAFETY_JSON_KEY})
        if unknown:
            raise LimitsFormatError(
                f"unknown key (allowed: {', '.join(JSON_KEYS)})", key=str(unknown[0])
            )
        values: dict[str, FloatArray | None] = {}
        for key, (size, unit, required) in JSON_KEYS.items():
            raw = data.get(key)
            if raw is None:
                if required:
                    raise LimitsFormatError(f"is required ({size} values, {unit})", key=key)
                values[key] = None
                continue
            values[key] = _json_vector(raw, key, size, unit)
        return cls(
            joint_velocity_rad_s=_present(values["joint_velocity_rad_s"]),
            joint_acceleration_rad_s2=_present(values["joint_acceleration_rad_s2"]),
            cartesian_position_m=_present(values["cartesian_position_m"]),
            cartesian_velocity=_present(values["cartesian_velocity_m_s_rad_s"]),
            cartesian_acceleration=_present(values["cartesian_acceleration_m_s2_rad_s2"]),
            joint_jerk_rad_s3=values["joint_jerk_rad_s3"],
            cartesian_jerk=values["cartesian_jerk_m_s3_rad_s3"],
            safety=_safety_from_json(data.get(SAFETY_JSON_KEY)),
        )


class LimitsFormatError(ValueError):
    """The JSON form of :class:`Limits` is malformed.

    Attributes:
        key: the offending key (``"joint_velocity_rad_s"``), or ``""`` for the whole object.
        detail: the message without the key.
    """

    def __init__(self, message: str, *, key: str = "") -> None:
        self.key = key
        self.detail = message
        super().__init__(f"key {key}: {message}" if key else message)


JSON_KEYS: dict[str, tuple[int, str, bool]] = {
    "joint_velocity_rad_s": (6, "rad/s", True),
    "joint_acceleration_rad_s2": (6, "rad/s^2", True),
    "joint_jerk_rad_s3": (6, "rad/s^3", False),
    "cartesian_position_m": (3, "m", True),
    "cartesian_velocity_m_s_rad_s": (6, "m/s x3, rad/s x3", True),
    "cartesian_acceleration_m_s2_rad_s2": (6, "m/s^2 x3, rad/s^2 x3", True),
    "cartesian_jerk_m_s3_rad_s3": (6, "m/s^3 x3, rad/s^3 x3", False),
}
"""Keys of :meth:`Limits.to_json`: (number of values, unit, required)."""


def _json_vector(raw: object, key: str, size: int, unit: str) -> FloatArray:
    if not isinstance(raw, list):
        raise LimitsFormatError(f"must be a list of {size} numbers ({unit})", key=key)
    if len(raw) != size:
        raise LimitsFormatError(f"needs {size} values ({unit}), got {len(raw)}", key=key)
    for i, v in enumerate(raw):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise LimitsFormatError(f"entry {i} is not a number: {v!r}", key=key)
        try:
            value = float(v)
        except OverflowError:  # a JSON integer beyond the float range
            value = math.inf
        if not math.isfinite(value) or value <= 0:
            raise LimitsFormatError(
                f"entry {i} is {value:.6g} {unit}: must be finite and positive", key=key
            )
    return np.asarray([float(v) for v in raw], dtype=float)


SAFETY_JSON_KEY = "safety"
"""Key of the optional safety limits in :meth:`Limits.to_json`: an object of the fields of
:class:`planner.safety.SafetyLimits` (SI units in the names), each a positive number or null."""


def _safety_from_json(raw: object) -> SafetyLimits | None:
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise LimitsFormatError("must be an object", key=SAFETY_JSON_KEY)
    fields = {f: unit for f, (unit, _) in SAFETY_FIELDS.items()}
    for name, value in raw.items():
        key = f"{SAFETY_JSON_KEY}.{name}"
        if name not in fields:
            raise LimitsFormatError(f"unknown key (allowed: {', '.join(fields)})", key=key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise LimitsFormatError(f"is not a number: {value!r}", key=key)
    try:
        return SafetyLimits(**{f: None if v is None else float(v) for f, v in raw.items()})
    except SafetyLimitError as exc:
        raise LimitsFormatError(f"{exc.value:.6g} {fields[exc.key]}: {exc.detail}",
                                key=f"{SAFETY_JSON_KEY}.{exc.key}") from None  # fmt: skip
    except OverflowError:
        raise LimitsFormatError("a number beyond the float range", key=SAFETY_JSON_KEY) from None


def _present(values: FloatArray | None) -> FloatArray:
    if values is None:  # pragma: no cover - required keys were checked
        raise LimitsFormatError("a required limit is missing")
    return values
