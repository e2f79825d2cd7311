"""The mock's per-tick forward kinematics: the planner's DH chain in plain floats.

:func:`planner.kinematics.frame_chain` is vectorized for many joint vectors; the mock needs one
joint vector every control tick, where numpy's per-call overhead dominates (about 60 us for the
7 frames). :func:`flange_and_elbow` multiplies the same standard DH transforms
``Rz(q_i + theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` in the same order with Python floats (about
10 us) and returns the two frames the mock publishes. It agrees with ``frame_chain`` to within
a few ulps (``tests/test_mock_fast_kinematics.py``: 1e-15 m/rad on every model, with a TCP).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from planner.kinematics import frame_chain, jacobian_from_frames
from planner.robot import RobotModel
from planner.so3 import matrix_to_rotvec, rotvec_to_matrix

FloatArray = NDArray[np.float64]

_Params = tuple[tuple[float, float, float, float, float], ...]
_PARAMS: dict[int, tuple[RobotModel, _Params]] = {}


def _params(robot: RobotModel) -> _Params:
    """``(theta_i, d_i, a_i, cos alpha_i, sin alpha_i)`` per joint, cached per model object."""
    known = _PARAMS.get(id(robot))
    if known is not None and known[0] is robot:
        return known[1]
    params = tuple(
        (float(t), float(d), float(a), math.cos(al), math.sin(al))
        for t, d, a, al in zip(robot.theta_offset_rad, robot.d_m, robot.a_m, robot.alpha_rad,
                               strict=True)
    )  # fmt: skip
    _PARAMS[id(robot)] = (robot, params)
    return params


def flange_and_elbow(robot: RobotModel, q_rad: Sequence[float]) -> tuple[FloatArray, FloatArray]:
    """Frame 6 (4, 4) in the base frame (the flange, times the model's TCP if it has one, as
    ``frame_chain(robot, q)[6]``) and the origin of frame 2 (3,), m, for joints ``q_rad`` (6,)."""
    r00 = r11 = r22 = 1.0
    r01 = r02 = r10 = r12 = r20 = r21 = 0.0
    px = py = pz = 0.0
    elbow = (0.0, 0.0, 0.0)
    for i, (q, (offset, d, a, ca, sa)) in enumerate(zip(q_rad, _params(robot), strict=True)):
        theta = float(q) + offset
        ct, st = math.cos(theta), math.sin(theta)
        # link i: [[ct, -st ca, st sa, a ct], [st, ct ca, -ct sa, a st], [0, sa, ca, d]]
        a01, a02, a11, a12 = -st * ca, st * sa, ct * ca, -ct * sa
        ax, ay = a * ct, a * st
        px, py, pz = (px + (r00 * ax + r01 * ay + r02 * d), py + (r10 * ax + r11 * ay + r12 * d),
                      pz + (r20 * ax + r21 * ay + r22 * d))  # fmt: skip
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            r00 * ct + r01 * st, r00 * a01 + r01 * a11 + r02 * sa, r00 * a02 + r01 * a12 + r02 * ca,
            r10 * ct + r11 * st, r10 * a01 + r11 * a11 + r12 * sa, r10 * a02 + r11 * a12 + r12 * ca,
            r20 * ct + r21 * st, r20 * a01 + r21 * a11 + r22 * sa, r20 * a02 + r21 * a12 + r22 * ca,
        )  # fmt: skip
        if i == 1:
            elbow = (px, py, pz)
    flange = np.array([[r00, r01, r02, px], [r10, r11, r12, py], [r20, r21, r22, pz],
                       [0.0, 0.0, 0.0, 1.0]])  # fmt: skip
    if robot.has_tcp:
        flange = flange @ robot.tcp_in_flange
    return flange, np.array(elbow)


TRACK_TOLERANCE = 1e-12
"""Position (m) and rotation (rad) residual at which :func:`track_ik` accepts its solution."""
TRACK_ITERATIONS = 4


def track_ik(
    robot: RobotModel, tcp_in_flange: FloatArray, pose_goal: FloatArray, q_ref: FloatArray,
    joint_min: FloatArray, joint_max: FloatArray,
) -> FloatArray | None:  # fmt: skip
    """Joints (6,) putting the TCP (``tcp_in_flange``, (4, 4)) at ``pose_goal`` (6,: m, rad),
    by Newton steps from ``q_ref`` (6,) on the geometric Jacobian, or None.

    For the small pose change of one control tick (speedl, and every tick of movel, movep,
    movec and a path's movel segments) it converges in one or two steps to
    the solution on ``q_ref``'s branch, the one :func:`planner.ik.ik_nearest` picks, at a
    fraction of its cost (all 8 closed-form branches, about 10 ms). None when it does not reach
    :data:`TRACK_TOLERANCE` in :data:`TRACK_ITERATIONS` steps, leaves the joint range, or meets a
    singular Jacobian: the caller then uses ``ik_nearest``.
    """
    goal_r = rotvec_to_matrix(np.asarray(pose_goal[3:], dtype=float))
    goal_p = np.asarray(pose_goal[:3], dtype=float)
    offset = tcp_in_flange[:3, 3]
    q = np.array(q_ref, dtype=float)
    for _ in range(TRACK_ITERATIONS + 1):
        flange, _ = flange_and_elbow(robot, q.tolist())
        tcp = flange @ tcp_in_flange
        dp = goal_p - tcp[:3, 3]
        dw = matrix_to_rotvec(goal_r @ tcp[:3, :3].T)
        if max(float(np.abs(dp).max()), float(np.abs(dw).max())) < TRACK_TOLERANCE:
            inside = np.all(q >= joint_min) and np.all(q <= joint_max)
            return q if inside and np.all(np.isfinite(q)) else None
        jac = jacobian_from_frames(frame_chain(robot, q))
        lever = flange[:3, :3] @ offset  # the TCP's point on the flange, base frame
        jac[:3] += np.cross(jac[3:].T, lever).T  # v_tcp = v_frame6 + w x lever
        try:
            q = q + np.linalg.solve(jac, np.concatenate([dp, dw]))
        except np.linalg.LinAlgError:
            return None
    return None
