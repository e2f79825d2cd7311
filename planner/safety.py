"""The controller's safety-page limits as planning constraints (``[limits.safety]``).

A UR controller's safety configuration (PolyScope, Safety > Robot Limits) caps the speed of
the tool and of the elbow and the time the arm may take to stop. A trajectory that goes
faster is slowed down or stopped by the controller, so the plan would not be what runs. The
planner therefore treats these limits as constraints like any other, certified at every
sample (:mod:`planner.feasibility`) and re-checked before a program is written or a setpoint
streamed (:mod:`planner.check`). What each one means here:

``tcp_speed_m_s`` (scenario ``tcp_speed_mm_s``)
    The norm of the linear velocity, m/s. UR applies the tool speed limit "at the tool flange
    and the center of the user-defined tool positions", so it is checked at both: constraint
    ``tcp_speed`` has two axes, 0 the TCP, 1 the flange origin (equal without a TCP).
``elbow_speed_m_s`` (scenario ``elbow_speed_mm_s``)
    The norm of the linear velocity of the elbow, m/s: the origin of DH frame 2, on the axis
    of joint 3 (the elbow joint), the same point the controller reports as RTDE
    ``elbow_position``. It moves with joints 1 and 2 only. Constraint ``elbow_speed``, 1 axis.
``stopping_time_s`` (scenario ``stopping_time_s``)
    UR gives no model of how hard its controller brakes (the stopping times it publishes are
    measured curves per joint, payload and speed), so the planner cannot predict the
    controller's own stop. What it can certify is this: from every sample, a stop that
    decelerates each joint at the plan's own joint acceleration limit ``a_j`` (the limits
    every sample already respects) reaches rest within the stopping time, i.e.
    ``|qd_j| <= a_j * stopping_time_s`` for every joint. Constraint ``stopping_time``, 6 axes
    (ratio ``|qd_j| / (a_j * t_stop)``). It is a bound on the plan, not a guarantee about the
    controller's braking; the controller still enforces its own limit.

The model's maximum joint speeds (:attr:`planner.robot.RobotModel.max_joint_velocity_rad_s`)
need no constraint of their own: no scenario or sidecar may set a joint speed limit above
them (:meth:`planner.robot.RobotModel.check_joint_limits`), so the ``joint_velocity``
constraint certifies them at every sample.

Every ratio is linear in the joint rates, so it scales with ``1 / T`` (power 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import PlannerError
from .kinematics import dh_transform

FloatArray = NDArray[np.float64]

MAX_SAFETY_SPEED_M_S = 5.0
"""Largest tool or elbow speed limit accepted, m/s: 5000 mm/s, the largest speed limit the
pendant's Robot Limits offer (the *Least Restricted* preset)."""

SAFETY_FIELDS: dict[str, tuple[str, float]] = {
    "tcp_speed_m_s": ("m/s", MAX_SAFETY_SPEED_M_S),
    "elbow_speed_m_s": ("m/s", MAX_SAFETY_SPEED_M_S),
    "stopping_time_s": ("s", math.inf),
}
"""Field of :class:`SafetyLimits` -> (SI unit, largest value accepted). The stopping time has
no upper bound here: UR publishes no largest setting, and a long one only never binds."""

SCENARIO_KEYS: dict[str, tuple[str, str, float]] = {
    "tcp_speed_mm_s": ("tcp_speed_m_s", "mm/s", 1e-3),
    "elbow_speed_mm_s": ("elbow_speed_m_s", "mm/s", 1e-3),
    "stopping_time_s": ("stopping_time_s", "s", 1.0),
}
"""``[limits.safety]`` key -> (field of :class:`SafetyLimits`, unit, factor to SI)."""

CONSTRAINT_AXES: dict[str, tuple[str, ...]] = {
    "tcp_speed": ("TCP", "flange"),
    "elbow_speed": ("elbow (joint 3 axis)",),
    "stopping_time": tuple(f"joint {j + 1}" for j in range(6)),
}
"""Names of the axes of each safety constraint, for reports."""


class SafetyLimitError(PlannerError, ValueError):
    """A safety limit is not a finite positive number within its maximum.

    Attributes:
        key: the field (``"tcp_speed_m_s"``); value: the offending value in SI units;
        detail: what is wrong with it.
    """

    def __init__(self, key: str, value: float, detail: str) -> None:
        self.key, self.value, self.detail = key, value, detail
        unit = SAFETY_FIELDS[key][0]
        super().__init__(f"{key} = {value:.6g} {unit}: {detail}")


def safety_value_problem(
    field_name: str, value_si: float, unit: str = "", factor: float = 1.0
) -> str:
    """What is wrong with ``value_si`` as the safety limit ``field_name``, or ``""``: not
    finite, not positive, or above its maximum (shown in ``unit``, ``factor`` to SI; the SI
    unit by default)."""
    si_unit, maximum = SAFETY_FIELDS[field_name]
    if not math.isfinite(value_si) or value_si <= 0.0:
        return "must be finite and positive"
    if value_si > maximum * (1 + 1e-12):
        return (f"is above {maximum / factor:g} {unit or si_unit}, the largest the pendant "
                "accepts")  # fmt: skip
    return ""


@dataclass(frozen=True)
class SafetyLimits:
    """The safety page's robot limits, SI units; None where the limit is not set.

    Attributes:
        tcp_speed_m_s: tool speed limit at the TCP and the flange, m/s (0 < v <= 5).
        elbow_speed_m_s: elbow speed limit, m/s (0 < v <= 5).
        stopping_time_s: stopping time limit, s (> 0), modelled as in the module docstring.
    """

    tcp_speed_m_s: float | None = None
    elbow_speed_m_s: float | None = None
    stopping_time_s: float | None = None

    def __post_init__(self) -> None:
        for key in SAFETY_FIELDS:
            value = getattr(self, key)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SafetyLimitError(key, math.nan, f"must be a number, got {value!r}")
            v = float(value)
            problem = safety_value_problem(key, v)
            if problem:
                raise SafetyLimitError(key, v, problem)
            object.__setattr__(self, key, v)

    @property
    def any(self) -> bool:
        """Whether any limit is set."""
        return any(getattr(self, f) is not None for f in SAFETY_FIELDS)

    def to_json(self) -> dict[str, float | None]:
        """``{"tcp_speed_m_s": ..., "elbow_speed_m_s": ..., "stopping_time_s": ...}``."""
        return {f: getattr(self, f) for f in SAFETY_FIELDS}


def describe_safety_limit(
    safety: SafetyLimits | None, joint_acceleration_rad_s2: FloatArray, constraint: str, axis: int
) -> str:
    """``"tcp_speed at the flange (limit 250 mm/s)"`` for a safety constraint and 0-based axis;
    ``joint_acceleration_rad_s2`` (6,) is the plan's limit the stopping bound uses."""
    safety = safety or SafetyLimits()
    where = CONSTRAINT_AXES[constraint][axis]
    if constraint == "stopping_time":
        a = float(joint_acceleration_rad_s2[axis])
        t_stop = safety.stopping_time_s or 0.0
        return (f"stopping_time of {where} (limit {t_stop:.6g} s: "
                f"|qd| <= {math.degrees(a * t_stop):.6g} deg/s)")  # fmt: skip
    value = safety.tcp_speed_m_s if constraint == "tcp_speed" else safety.elbow_speed_m_s
    return f"{constraint} at the {where} (limit {(value or 0.0) * 1e3:.6g} mm/s)"


def elbow_position_velocity(
    d_m: FloatArray, a_m: FloatArray, alpha_rad: FloatArray, theta_offset_rad: FloatArray,
    q: FloatArray, qd: FloatArray,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The elbow (origin of DH frame 2) and its linear velocity, both (..., 3), base frame.

    ``q`` (..., 6) rad and ``qd`` (..., 6) in rad per unit of time (rad/s, or d/du); the DH
    rows are the arm's (6,) arrays. Only joints 1 and 2 move the elbow:
    ``v = z0 x p2 qd0 + z1 x (p2 - p1) qd1``.
    """
    a1 = dh_transform(q[..., 0] + theta_offset_rad[0], d_m[0], a_m[0], alpha_rad[0])
    a2 = dh_transform(q[..., 1] + theta_offset_rad[1], d_m[1], a_m[1], alpha_rad[1])
    f2 = a1 @ a2
    p1, z1, p2 = a1[..., :3, 3], a1[..., :3, 2], f2[..., :3, 3]
    z0 = np.broadcast_to(np.array([0.0, 0.0, 1.0]), p2.shape)
    v = np.cross(z0, p2) * qd[..., 0:1] + np.cross(z1, p2 - p1) * qd[..., 1:2]
    return p2, v


def stopping_speed_limit_rad_s(
    joint_acceleration_rad_s2: FloatArray, stopping_time_s: float
) -> FloatArray:
    """Largest joint speed (6,) rad/s from which a stop at ``joint_acceleration_rad_s2`` (6,)
    takes at most ``stopping_time_s``: ``a_j * t_stop``."""
    return np.asarray(joint_acceleration_rad_s2, dtype=float) * stopping_time_s
