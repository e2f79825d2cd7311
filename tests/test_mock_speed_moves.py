"""The mock's speed motions in-process: ``speedj``'s leading-axis ramp and ``speedl``'s twist
integration (the joints come from the planner's IK; the poses are checked with its FK)."""

from __future__ import annotations

import numpy as np

from mocks.controller import HOME_Q_RAD
from mocks.motion import SpeedMove, ToolSpeedMove
from planner.ik import ik_nearest
from planner.kinematics import tcp_pose_rotvec
from planner.robot import UR5E
from planner.so3 import rotvec_to_matrix

DT_S = 0.002


def test_speedj_accelerates_the_leading_axis_at_a_and_keeps_the_direction() -> None:
    target = np.array([0.6, -0.3, 0.15, 0.0, 0.0, 0.0])
    move = SpeedMove(np.zeros(6), target, 1.5)
    q = np.zeros(6)
    speeds = []
    for _ in range(250):
        q = move.step(DT_S, q)
        speeds.append(move.qd)
    qd = np.array(speeds)
    np.testing.assert_allclose(qd[0], target * (1.5 * DT_S / 0.6), rtol=1e-12)
    np.testing.assert_allclose(np.cross(qd[:, :3], target[:3]), 0.0, atol=1e-12)  # one direction
    reached = np.flatnonzero(np.all(np.isclose(qd, target, rtol=0, atol=1e-12), axis=1))
    assert reached[0] == 199  # 0.6 rad/s at 1.5 rad/s^2: 0.4 s = 200 ticks, all joints at once


def test_speedl_integrates_the_twist_with_the_acceleration_limits() -> None:
    """Translation and rotation ramp separately (``a`` m/s^2, ``aRot`` rad/s^2), then hold; the
    pose after n ticks is the integral of the twist (checked with the planner's FK)."""
    q0 = np.array(HOME_Q_RAD) + np.array([0.2, 0.3, -0.4, 0.1, 0.2, 0.3])

    def pose_of(q: np.ndarray) -> np.ndarray:
        return tcp_pose_rotvec(UR5E, q)

    twist = np.array([0.05, 0.0, -0.03, 0.0, 0.0, 0.2])
    move = ToolSpeedMove(np.zeros(6), twist, 0.5, pose_of, lambda p, q: ik_nearest(UR5E, p, q),
                         a_rot_rad_s2=2.0)  # fmt: skip
    q, xds = q0, []
    for _ in range(100):
        q = move.step(DT_S, q)
        xds.append(move.xd.copy())
    xd = np.array(xds)
    v_lin = np.linalg.norm(twist[:3])
    np.testing.assert_allclose(np.linalg.norm(xd[0, :3]), 0.5 * DT_S, rtol=1e-12)
    np.testing.assert_allclose(xd[0, 5], 2.0 * DT_S, rtol=1e-12)
    lin_ticks = int(np.ceil(v_lin / (0.5 * DT_S)))  # 0.1166 s of ramp
    rot_ticks = int(np.ceil(0.2 / (2.0 * DT_S)))  # 0.05 s
    np.testing.assert_allclose(xd[lin_ticks - 1 :] - twist, 0.0, atol=1e-12)
    assert not np.allclose(xd[lin_ticks - 2], twist)
    np.testing.assert_allclose(xd[rot_ticks - 1 :, 3:] - twist[3:], 0.0, atol=1e-12)
    # the pose is the twist integrated per tick: position sum(v dt), rotation exp(w dt) products
    start, end = pose_of(q0), pose_of(q)
    np.testing.assert_allclose(end[:3] - start[:3], xd[:, :3].sum(axis=0) * DT_S, atol=1e-9)
    rotation = rotvec_to_matrix(start[3:])
    for w in xd[:, 3:]:
        rotation = rotvec_to_matrix(w * DT_S) @ rotation
    np.testing.assert_allclose(rotvec_to_matrix(end[3:]), rotation, atol=1e-9)
