"""Exceptions raised by the planner.

Every planner failure derives from :class:`PlannerError`; the subclasses carry the offending
data so that a CLI can print one clear line and a caller can react programmatically.
"""

from __future__ import annotations


class PlannerError(Exception):
    """Base class of every error raised by :mod:`planner`."""


class ScenarioError(PlannerError):
    """A scenario file or value is invalid (bad input: CLI exit code 2).

    Attributes:
        source: file name or ``"<string>"``.
        key: dotted key of the offending entry (``"limits.joint.velocity_deg_s"``), or ``""``.
        detail: the message without the source and key.
    """

    def __init__(self, message: str, *, source: str = "", key: str = "") -> None:
        self.source = source
        self.key = key
        self.detail = message
        where = ", ".join(part for part in (source, f"key {key}" if key else "") if part)
        super().__init__(f"{where}: {message}" if where else message)


class JointMaximumExceeded(ScenarioError):
    """A joint limit asks for more than the robot can do (bad input: CLI exit code 2).

    Attributes:
        robot: the robot model's name.
        quantity: ``"speed"`` or ``"acceleration"``.
        joint: 0-based joint index.
        value, maximum: the limit asked for and the robot's maximum, both in ``unit``.
        unit: e.g. ``"deg/s"`` (a scenario) or ``"rad/s^2"`` (a sidecar).
    """

    def __init__(
        self, *, robot: str, quantity: str, joint: int, value: float, maximum: float, unit: str,
        source: str = "", key: str = "",
    ) -> None:  # fmt: skip
        self.robot, self.quantity, self.joint = robot, quantity, joint
        self.value, self.maximum, self.unit = value, maximum, unit
        super().__init__(
            f"entry {joint} (joint {joint + 1}) is {value:.6g} {unit}, above the {robot}'s "
            f"maximum joint {quantity} of {maximum:.6g} {unit}",
            source=source, key=key,
        )  # fmt: skip


class UnreachablePoseError(PlannerError):
    """A Cartesian pose has no inverse-kinematics solution (or sits at a singularity).

    Attributes:
        index: index of the pose in the key-pose list (0-based), or -1 for a sampled pose.
        reason: a short human-readable reason.
        distance_m: how far out of reach the pose is, m (:func:`planner.reach.reach_shortfall`),
            or nan when not measured.
    """

    def __init__(self, message: str, *, index: int = -1, reason: str = "",
                 distance_m: float = float("nan")) -> None:  # fmt: skip
        self.index = index
        self.reason = reason
        self.distance_m = distance_m
        super().__init__(message)


class InfeasibleTrajectoryError(PlannerError):
    """A trajectory violates a limit (CLI exit code 3).

    Attributes:
        constraint: e.g. ``"joint_acceleration"``.
        axis: 0-based axis index.
        ratio: |value| / limit at the worst sample (> 1).
        time_s: time of the worst sample in seconds.
    """

    def __init__(
        self,
        message: str,
        *,
        constraint: str = "",
        axis: int = -1,
        ratio: float = float("nan"),
        time_s: float = float("nan"),
    ) -> None:
        self.constraint = constraint
        self.axis = axis
        self.ratio = ratio
        self.time_s = time_s
        super().__init__(message)


class ResourceLimitExceeded(PlannerError):
    """An input is larger than the planner accepts (a bound of :mod:`planner.bounds`; exit 2).

    Attributes:
        quantity: what was measured, e.g. ``"scenario file size"``.
        value: the measured value; limit: the bound, same unit.
        unit: the unit of value and limit (``"bytes"``, ``"s"``, ``"samples"``, ...).
        name: the name of the bound in :mod:`planner.bounds` (``"MAX_SAMPLES"``).
    """

    def __init__(
        self, quantity: str, *, value: float, limit: float, unit: str, name: str, hint: str = ""
    ) -> None:
        self.quantity, self.value, self.limit, self.unit, self.name = (
            quantity, value, limit, unit, name,
        )  # fmt: skip
        u = f" {unit}" if unit else ""
        super().__init__(
            f"{quantity} is {_number(value)}{u}, above the planner's limit of "
            f"{_number(limit)}{u} (planner.bounds.{name})" + (f"; {hint}" if hint else "")
        )


def _number(v: float) -> str:
    """An integer as digits, a float in 6 significant digits; infinity as "beyond 1.8e308"."""
    if isinstance(v, int):
        return str(v)
    if v == float("inf"):
        return "beyond 1.8e+308"
    return f"{v:.6g}"
