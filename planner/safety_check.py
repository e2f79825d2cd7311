"""The re-check of a sampled trajectory against the safety page's limits (:mod:`planner.safety`).

Independent of the planner's certificate: the planner measures the TCP speed on the pose-space
spline's derivative and the joint rates through the inverse Jacobian; this check starts from
the joint samples alone, the way the controller sees them. For every sample it runs the arm's
forward kinematics (the calibrated table with its TCP) and checks

* the speeds the joint-velocity columns give: TCP and flange ``J(q) qd`` (linear part), elbow
  (origin of DH frame 2) ``J_elbow(q) qd``, and the stopping bound ``|qd_j| <= a_j t_stop``;
* the speeds the positions give, which is what the controller executes: the distance between
  consecutive TCP, flange and elbow positions over the sample period, and the joint finite
  differences against the stopping bound.

Samples are processed :data:`CHUNK_SAMPLES` at a time (vectorized; bounded memory).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import InfeasibleTrajectoryError
from .kinematics import frame_chain, jacobian_from_frames
from .robot import RobotModel
from .safety import CONSTRAINT_AXES, SafetyLimits, elbow_position_velocity

FloatArray = NDArray[np.float64]

CHUNK_SAMPLES = 32768
"""Samples evaluated at once (about 2 kB each)."""


class SafetyLimitExceeded(InfeasibleTrajectoryError):
    """A sample exceeds a safety-page limit.

    Attributes:
        quantity: ``tcp_speed``, ``elbow_speed`` or ``stopping_time``; where: the axis name
            (``"flange"``, ``"joint 2"``); how: ``"velocity"`` (from the qd columns) or
            ``"finite difference"`` (from the positions).
        value, limit: the speed and its bound (m/s for the speeds, rad/s for the stopping
            bound on a joint speed); sample: 0-based index; time_s: its time, s.
    """

    def __init__(self, *, quantity: str, axis: int, how: str, value: float, limit: float,
                 unit: str, sample: int, time_s: float, detail: str = "") -> None:  # fmt: skip
        self.quantity, self.where = quantity, CONSTRAINT_AXES[quantity][axis]
        self.how, self.value, self.limit, self.sample = how, value, limit, sample
        super().__init__(
            f"{quantity} at the {self.where} ({how}) {value:.6g} {unit} exceeds the safety "
            f"limit {limit:.6g} {unit}{detail} at sample {sample} (t = {time_s:.3f} s); "
            "skipping this check takes force=True (--force)",
            constraint=quantity, axis=axis, ratio=value / limit if limit else math.inf,
            time_s=time_s,
        )  # fmt: skip


@dataclass(frozen=True)
class _Worst:
    ratio: float = -math.inf
    value: float = 0.0
    sample: int = -1


def _points_and_speeds(
    arm: RobotModel, q: FloatArray, qd: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Positions (S, 3, 3) and speeds from ``qd`` (S, 3) of the TCP, flange and elbow."""
    frames = frame_chain(arm, q)
    jac = jacobian_from_frames(frames)
    twist = np.einsum("sij,sj->si", jac, qd)
    p_tcp = frames[:, 6, :3, 3]
    tcp = arm.tcp_in_flange
    p_flange = p_tcp + frames[:, 6, :3, :3] @ (-tcp[:3, :3].T @ tcp[:3, 3])
    v_flange = twist[:, :3] + np.cross(twist[:, 3:], p_flange - p_tcp)
    p_elbow, v_elbow = elbow_position_velocity(arm.d, arm.a, arm.alpha, arm.theta_offset, q, qd)
    points = np.stack([p_tcp, p_flange, p_elbow], axis=1)
    speeds = np.linalg.norm(np.stack([twist[:, :3], v_flange, v_elbow], axis=1), axis=-1)
    return points, speeds


def check_safety(
    q_rad: FloatArray, qd_rad_s: FloatArray, t_s: FloatArray, sample_period_s: float,
    arm: RobotModel, safety: SafetyLimits, joint_acceleration_rad_s2: FloatArray,
    tolerance: float,
) -> None:  # fmt: skip
    """Raise :class:`SafetyLimitExceeded` for the worst sample of the first failing check
    (TCP/flange speed, elbow speed, stopping bound; the ``qd`` columns before the finite
    differences), beyond ``1 + tolerance`` times the limit.

    ``q_rad``, ``qd_rad_s`` (N, 6); ``t_s`` (N,); ``arm`` the arm as planned (calibrated table
    and TCP); ``joint_acceleration_rad_s2`` (6,) the limits the stop decelerates at.
    """
    n = q_rad.shape[0]
    speed_limits = {"tcp_speed": safety.tcp_speed_m_s, "elbow_speed": safety.elbow_speed_m_s}
    # (quantity, how, axis) -> worst; the speed columns: 0 TCP, 1 flange, 2 elbow
    worst: dict[tuple[str, str, int], _Worst] = {}

    def keep(key: tuple[str, str, int], ratio: FloatArray, value: FloatArray, start: int) -> None:
        k = int(np.argmax(ratio))
        if ratio[k] > worst.get(key, _Worst()).ratio:
            worst[key] = _Worst(float(ratio[k]), float(value[k]), start + k)

    columns = (("tcp_speed", 0, 0), ("tcp_speed", 1, 1), ("elbow_speed", 0, 2))
    previous: FloatArray | None = None
    for start in range(0, n, CHUNK_SAMPLES):
        stop = min(start + CHUNK_SAMPLES, n)
        points, speeds = _points_and_speeds(arm, q_rad[start:stop], qd_rad_s[start:stop])
        # the first step of this chunk starts at the previous chunk's last sample
        chained = points if previous is None else np.concatenate([previous, points])
        step = np.linalg.norm(np.diff(chained, axis=0), axis=-1) / sample_period_s
        first = start if previous is None else start - 1  # sample index of step[0]'s start
        previous = points[-1:]
        for quantity, axis, col in columns:
            limit = speed_limits[quantity]
            if limit is None:
                continue
            keep((quantity, "velocity", axis), speeds[:, col] / limit, speeds[:, col], start)
            if step.shape[0]:
                keep((quantity, "finite difference", axis), step[:, col] / limit, step[:, col],
                     first + 1)  # fmt: skip
    if safety.stopping_time_s is not None:
        bound = np.asarray(joint_acceleration_rad_s2, dtype=float) * safety.stopping_time_s
        fd = np.diff(q_rad, axis=0) / sample_period_s
        for how, values, shift in (("velocity", qd_rad_s, 0), ("finite difference", fd, 1)):
            for j in range(6):
                if values.shape[0]:
                    keep(("stopping_time", how, j), np.abs(values[:, j]) / bound[j],
                         values[:, j], shift)  # fmt: skip
    for (quantity, how, axis), w in worst.items():
        if w.ratio <= 1.0 + tolerance:
            continue
        if quantity == "stopping_time":
            bound_j = float(joint_acceleration_rad_s2[axis]) * (safety.stopping_time_s or 0.0)
            raise SafetyLimitExceeded(
                quantity=quantity, axis=axis, how=how, value=abs(w.value), limit=bound_j,
                unit="rad/s", sample=w.sample, time_s=float(t_s[w.sample]),
                detail=f" (a stop at {float(joint_acceleration_rad_s2[axis]):.6g} rad/s^2 "
                f"within {safety.stopping_time_s:g} s)",
            )  # fmt: skip
        limit = speed_limits[quantity] or 0.0
        raise SafetyLimitExceeded(quantity=quantity, axis=axis, how=how, value=w.value,
                                  limit=limit, unit="m/s", sample=w.sample,
                                  time_s=float(t_s[w.sample]))  # fmt: skip
