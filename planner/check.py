"""The one limit re-check of a sampled trajectory, every sample at once (vectorized, no I/O).

Exporters and drivers call :func:`check_trajectory` before they write a program or stream a
setpoint (skipping it takes an explicit ``force``). It checks, in this order, and raises for
the worst sample of the first failing check:

* the sample period against the controller's control period (one servo target per tick);
* joint positions against the robot's joint range;
* joint velocity ``qd_rad_s`` and acceleration ``qdd_rad_s2`` against the limits (the
  planner's limits from the trajectory's sidecar, or the robot's own for a bare CSV);
* the same limits against finite differences of ``q_rad``: ``(q[k+1] - q[k]) / dt`` and the
  second difference over ``dt**2``. These are what the controller really executes, and for a
  smooth trajectory they are averages of ``qd`` and ``qdd`` (never above their maxima), so a
  file whose velocity columns disagree with its positions is refused too;
* the safety page's limits when the plan set them (:mod:`planner.safety_check`: TCP, flange
  and elbow speed from forward kinematics of the joint samples, and the stopping bound), from
  the velocity columns and from the positions' finite differences;
* that the trajectory ends at rest (:func:`check_ends_at_rest`): a controller holds the last
  setpoint, so a trajectory cut while moving would stop the arm dead in one period;
* with a collision world (:attr:`JointLimits.collision`, from the sidecar), the clearance at
  every sample and between samples (:func:`planner.collision.check_clearance`).

The limits themselves never exceed the robot model's maxima (:meth:`JointLimits.for_robot`
refuses them, :class:`planner.errors.JointMaximumExceeded`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .controllers import PERIOD_TOLERANCE_S
from .errors import InfeasibleTrajectoryError
from .limits import Limits
from .robot import RobotModel
from .safety import SafetyLimits
from .safety_check import check_safety
from .trajectory import Trajectory

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .collision import CollisionModel

FloatArray = NDArray[np.float64]

LIMIT_TOLERANCE = 1e-6
"""Relative slack on every limit (floating-point rounding of the planner's certificate)."""
ROBOT_MAX_JOINT_ACCELERATION_RAD_S2 = 15.0
"""Joint acceleration bound for a bare CSV (no sidecar limits), rad/s^2.

UR arms accelerate their joints at up to ~15-40 rad/s^2 depending on size and payload (the
controller accepts up to the model's ``max_joint_acceleration_rad_s2``, 40 rad/s^2); the low
end is the conservative default when the planner's limits are unknown.
"""
REST_VELOCITY_TOLERANCE_RAD_S = 1e-6
"""Largest |joint velocity| of the last sample of a trajectory that ends at rest, rad/s.

A planned trajectory ends with exactly zero velocity up to rounding (~1e-15 rad/s)."""


class JointLimitExceeded(InfeasibleTrajectoryError):
    """A sample exceeds a joint limit.

    Attributes:
        joint: 0-based joint index.
        quantity: ``position``, ``velocity``, ``acceleration``, ``velocity (finite
            difference)`` or ``acceleration (finite difference)``.
        value: the offending value (rad, rad/s or rad/s^2); limit: the limit, same unit.
        sample: 0-based sample index; time_s: its time, s.
        unit: the unit of value and limit; source: where the limit came from.
    """

    def __init__(
        self, *, joint: int, quantity: str, value: float, limit: float, sample: int,
        time_s: float, unit: str, source: str,
    ) -> None:  # fmt: skip
        self.joint, self.quantity, self.value, self.limit = joint, quantity, value, limit
        self.sample, self.unit, self.source = sample, unit, source
        super().__init__(
            f"joint {joint + 1} {quantity} {value:.6g} {unit} exceeds the {source} limit "
            f"{limit:.6g} {unit} at sample {sample} (t = {time_s:.3f} s); skipping this check "
            "takes force=True (--force)",
            constraint=f"joint_{quantity.split()[0]}", axis=joint,
            ratio=abs(value) / limit if limit else math.inf, time_s=time_s,
        )  # fmt: skip


class TrajectoryNotAtRest(InfeasibleTrajectoryError):
    """The last sample of a trajectory is not at rest (a truncated trajectory).

    Attributes:
        joint: 0-based joint index.
        quantity: ``"velocity"`` (the last row's ``qd``, rad/s) or ``"stop acceleration"``
            (holding the last sample after the last step, ``|q[N-1] - q[N-2]| / dt**2``, rad/s^2).
        value, limit: the offending value and its bound, in ``unit``.
        time_s: time of the last sample, s.
    """

    def __init__(self, *, joint: int, quantity: str, value: float, limit: float, unit: str,
                 time_s: float) -> None:  # fmt: skip
        self.joint, self.quantity, self.value, self.limit = joint, quantity, value, limit
        self.unit = unit
        super().__init__(
            f"the trajectory does not end at rest (truncated?): at its last sample "
            f"(t = {time_s:.6g} s) joint {joint + 1} {quantity} is {value:.6g} {unit}, "
            f"above {limit:.6g} {unit}",
            constraint="end_at_rest", axis=joint,
            ratio=abs(value) / limit if limit else math.inf, time_s=time_s,
        )  # fmt: skip


class SamplePeriodMismatch(InfeasibleTrajectoryError):
    """The trajectory is not sampled at the controller's control period."""

    def __init__(self, *, sample_period_s: float, control_period_s: float, controller: str):
        self.sample_period_s, self.control_period_s = sample_period_s, control_period_s
        self.controller = controller
        super().__init__(
            f"the trajectory is sampled every {sample_period_s:.6g} s but the {controller} "
            f"controller servos every {control_period_s:.6g} s; plan with "
            f"--rate-hz {1.0 / control_period_s:g}",
            constraint="sample_period",
        )


@dataclass(frozen=True)
class JointLimits:
    """Symmetric joint limits a trajectory is re-checked against.

    Attributes:
        velocity_rad_s: (6,) rad/s. acceleration_rad_s2: (6,) rad/s^2.
        position_min_rad, position_max_rad: (6,) rad, the robot's joint range.
        source: where they came from (``"sidecar"`` or ``"ur5 robot"``), shown in messages.
        safety: the plan's safety-page limits, or None (none set, or a bare CSV).
        arm: the arm the safety limits are checked on (calibrated table and TCP, as planned);
            required with ``safety``.
        collision: the cell's collision world compiled for the arm (the sidecar's), or None:
            every sample and every period between samples keeps its clearance
            (:func:`planner.collision.check_clearance`).
    """

    velocity_rad_s: FloatArray
    acceleration_rad_s2: FloatArray
    position_min_rad: FloatArray
    position_max_rad: FloatArray
    source: str
    safety: SafetyLimits | None = None
    arm: RobotModel | None = None
    collision: CollisionModel | None = None

    def __post_init__(self) -> None:
        for name in ("velocity_rad_s", "acceleration_rad_s2", "position_min_rad",
                     "position_max_rad"):  # fmt: skip
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (6,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"JointLimits.{name} needs 6 finite values, got {arr!r}")
            object.__setattr__(self, name, arr)
        if np.any(self.velocity_rad_s <= 0) or np.any(self.acceleration_rad_s2 <= 0):
            raise ValueError("joint velocity and acceleration limits must be positive")
        if np.any(self.position_min_rad >= self.position_max_rad):
            raise ValueError("position_min_rad must be below position_max_rad")
        if self.safety is not None and self.arm is None:
            raise ValueError("JointLimits with safety limits need the arm to check them on")

    @classmethod
    def for_robot(
        cls, robot: RobotModel, limits: Limits | None = None, *, arm: RobotModel | None = None
    ) -> JointLimits:
        """The planner's ``limits`` within ``robot``'s joint range, or the robot's own.

        ``arm`` is the arm as planned (calibrated table, TCP; default ``robot``), on which
        the safety limits of ``limits`` are checked.

        Raises:
            JointMaximumExceeded: ``limits`` ask for more joint speed or acceleration than the
                robot's maxima.
        """
        if limits is None:
            acceleration = np.minimum(ROBOT_MAX_JOINT_ACCELERATION_RAD_S2,
                                      robot.max_joint_acceleration)  # fmt: skip
            return cls(robot.max_joint_velocity, acceleration, robot.joint_min, robot.joint_max,
                       f"{robot.name} robot")  # fmt: skip
        robot.check_joint_limits(limits.joint_velocity_rad_s, limits.joint_acceleration_rad_s2,
                                 velocity_key="joint_velocity_rad_s",
                                 acceleration_key="joint_acceleration_rad_s2")  # fmt: skip
        return cls(limits.joint_velocity_rad_s, limits.joint_acceleration_rad_s2,
                   robot.joint_min, robot.joint_max, "sidecar", limits.safety,
                   arm or robot)  # fmt: skip


def _worst(values: FloatArray, limit: FloatArray) -> tuple[int, int] | None:
    """(sample, joint) of the largest |value| / limit above 1 + tolerance, else None."""
    if values.size == 0:
        return None
    ratio = np.abs(values) / limit
    k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    if ratio[k, j] > 1.0 + LIMIT_TOLERANCE:
        return int(k), int(j)
    return None


def check_ends_at_rest(traj: Trajectory, limits: JointLimits) -> None:
    """Refuse a trajectory whose last sample is not at rest (raises :class:`TrajectoryNotAtRest`).

    At rest means, for every joint j: the last row's velocity ``|qd[N-1, j]|`` is at most
    :data:`REST_VELOCITY_TOLERANCE_RAD_S` (rad/s), and holding the last sample, as the controller
    does after the last setpoint, stays within the acceleration limit:
    ``|q[N-1, j] - q[N-2, j]| / dt**2 <= acceleration_rad_s2[j] * (1 + LIMIT_TOLERANCE)``
    (rad/s^2; dt the sample period, s). A rest-to-rest plan decelerating at ``a`` ends with a
    last step of about ``a * dt**2 / 2``, half that bound; a trajectory cut while moving at
    ``v`` has ``v / dt`` there (0.5 rad/s at 125 Hz: 62.5 rad/s^2).
    """
    time_s = float(traj.t_s[-1])
    qd = np.abs(traj.qd_rad_s[-1])
    if np.any(qd > REST_VELOCITY_TOLERANCE_RAD_S):
        j = int(np.argmax(qd))
        raise TrajectoryNotAtRest(joint=j, quantity="velocity", value=float(traj.qd_rad_s[-1, j]),
                                  limit=REST_VELOCITY_TOLERANCE_RAD_S, unit="rad/s",
                                  time_s=time_s)  # fmt: skip
    stop = np.abs(traj.q_rad[-1] - traj.q_rad[-2]) / traj.sample_period_s**2
    ratio = stop / limits.acceleration_rad_s2
    if np.any(ratio > 1.0 + LIMIT_TOLERANCE):
        j = int(np.argmax(ratio))
        raise TrajectoryNotAtRest(joint=j, quantity="stop acceleration", value=float(stop[j]),
                                  limit=float(limits.acceleration_rad_s2[j]), unit="rad/s^2",
                                  time_s=time_s)  # fmt: skip


def check_trajectory(
    traj: Trajectory, limits: JointLimits, control_period_s: float | None = None,
    controller: str = "",
) -> None:  # fmt: skip
    """Check every sample of ``traj`` against ``limits`` and the control period (seconds).

    Raises :class:`SamplePeriodMismatch`, :class:`JointLimitExceeded` or
    :class:`TrajectoryNotAtRest` (see the module docstring for the order); returns None when
    every sample is within its limits and the trajectory ends at rest.
    """
    period = traj.sample_period_s
    if control_period_s is not None and not (
        math.isfinite(period) and abs(period - control_period_s) <= PERIOD_TOLERANCE_S
    ):
        raise SamplePeriodMismatch(sample_period_s=period, control_period_s=control_period_s,
                                   controller=controller or "target")  # fmt: skip
    q = traj.q_rad
    for bound, bad in ((limits.position_min_rad, q < limits.position_min_rad),
                       (limits.position_max_rad, q > limits.position_max_rad)):  # fmt: skip
        if np.any(bad):
            k, j = (int(v) for v in np.argwhere(bad)[0])
            raise JointLimitExceeded(joint=j, quantity="position", value=float(q[k, j]),
                                     limit=float(bound[j]), sample=k, time_s=float(traj.t_s[k]),
                                     unit="rad", source="robot range")  # fmt: skip
    qd_fd = np.diff(q, axis=0) / period
    qdd_fd = np.diff(q, n=2, axis=0) / period**2
    checks = (
        ("velocity", traj.qd_rad_s, limits.velocity_rad_s, "rad/s", 0),
        ("acceleration", traj.qdd_rad_s2, limits.acceleration_rad_s2, "rad/s^2", 0),
        ("velocity (finite difference)", qd_fd, limits.velocity_rad_s, "rad/s", 1),
        ("acceleration (finite difference)", qdd_fd, limits.acceleration_rad_s2, "rad/s^2", 1),
    )
    for quantity, values, limit, unit, shift in checks:
        worst = _worst(values, limit)
        if worst is not None:
            k, j = worst
            raise JointLimitExceeded(joint=j, quantity=quantity, value=float(values[k, j]),
                                     limit=float(limit[j]), sample=k + shift,
                                     time_s=float(traj.t_s[k + shift]), unit=unit,
                                     source=limits.source)  # fmt: skip
    if limits.safety is not None and limits.arm is not None:
        check_safety(traj.q_rad, traj.qd_rad_s, traj.t_s, period, limits.arm, limits.safety,
                     limits.acceleration_rad_s2, LIMIT_TOLERANCE)  # fmt: skip
    check_ends_at_rest(traj, limits)
    if limits.collision is not None:
        from .collision import check_clearance

        check_clearance(limits.collision, traj.t_s, traj.q_rad, traj.qd_rad_s,
                        limits.acceleration_rad_s2)  # fmt: skip
