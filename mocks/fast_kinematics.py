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


Frame = tuple[float, float, float, float, float, float, float, float, float, float, float, float]
"""A rigid transform in floats: ``(r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz)``,
the rotation row by row, then the translation (m)."""
IDENTITY_FRAME: Frame = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
_TCP_FRAMES: dict[int, tuple[RobotModel, Frame]] = {}


def frame_of_matrix(matrix: FloatArray) -> Frame:
    """The :data:`Frame` of a homogeneous transform (4, 4)."""
    (r00, r01, r02, px), (r10, r11, r12, py), (r20, r21, r22, pz) = matrix[:3].tolist()
    return (r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz)


def matrix_of_frame(frame: Frame) -> FloatArray:
    """The homogeneous transform (4, 4) of a :data:`Frame`."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = frame
    return np.array([[r00, r01, r02, px], [r10, r11, r12, py], [r20, r21, r22, pz],
                     [0.0, 0.0, 0.0, 1.0]])  # fmt: skip


def compose(a: Frame, b: Frame) -> Frame:
    """``a @ b`` of two :data:`Frame` s (the rotation's and translation's dot products in
    index order, as a matrix product)."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22, ax, ay, az = a
    b00, b01, b02, b10, b11, b12, b20, b21, b22, bx, by, bz = b
    return (
        a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21,
        a00 * b02 + a01 * b12 + a02 * b22,
        a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21,
        a10 * b02 + a11 * b12 + a12 * b22,
        a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21,
        a20 * b02 + a21 * b12 + a22 * b22,
        a00 * bx + a01 * by + a02 * bz + ax, a10 * bx + a11 * by + a12 * bz + ay,
        a20 * bx + a21 * by + a22 * bz + az,
    )  # fmt: skip


def _model_tcp_frame(robot: RobotModel) -> Frame:
    """The model's own TCP (``robot.tcp_in_flange``) as a :data:`Frame`, cached per model."""
    known = _TCP_FRAMES.get(id(robot))
    if known is not None and known[0] is robot:
        return known[1]
    frame = frame_of_matrix(robot.tcp_in_flange)
    _TCP_FRAMES[id(robot)] = (robot, frame)
    return frame


def frame_and_elbow(
    robot: RobotModel, q_rad: Sequence[float], tcp: Frame | None = None
) -> tuple[Frame, tuple[float, float, float]]:
    """Frame 6 in the base frame (the flange, times the model's TCP if it has one, as
    ``frame_chain(robot, q)[6]``), times ``tcp`` when given (the TCP set by ``setTcp``), and
    the origin of frame 2 (m), for joints ``q_rad`` (6 floats, rad): all in floats, no numpy
    (the mock's per-tick forward kinematics)."""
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
    frame: Frame = (r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz)
    if robot.has_tcp:
        frame = compose(frame, _model_tcp_frame(robot))
    if tcp is not None:
        frame = compose(frame, tcp)
    return frame, elbow


def flange_and_elbow(robot: RobotModel, q_rad: Sequence[float]) -> tuple[FloatArray, FloatArray]:
    """Frame 6 (4, 4) in the base frame (the flange, times the model's TCP if it has one, as
    ``frame_chain(robot, q)[6]``) and the origin of frame 2 (3,), m, for joints ``q_rad`` (6,):
    :func:`frame_and_elbow` as arrays."""
    frame, elbow = frame_and_elbow(robot, q_rad)
    return matrix_of_frame(frame), np.array(elbow)


def rotvec_of_frame(frame: Frame) -> tuple[float, float, float]:
    """The rotation vector (rad) of a :data:`Frame`'s rotation: the planner's logarithm
    (:func:`planner.so3.matrix_to_rotvec` of one matrix, its scalar path) with the same
    operations in floats, so bit for bit its result (tested), near 0 and near a half turn
    (the sign the planner's convention picks) included."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = frame[:9]
    vx, vy, vz = m21 - m12, m02 - m20, m10 - m01
    cos_t = min(1.0, max(-1.0, (m00 + m11 + m22 - 1.0) / 2.0))
    theta = math.atan2(0.5 * math.sqrt(vx * vx + vy * vy + vz * vz), cos_t)
    if theta < 1e-6:
        k = 0.5 * (1.0 + theta * theta / 6.0)
        return (k * vx, k * vy, k * vz)
    if theta <= math.pi - 1e-3:
        k = theta / (2.0 * math.sin(theta))
        return (k * vx, k * vy, k * vz)
    # near pi: n n^T from the symmetric part, the largest diagonal's row, the sign from the
    # antisymmetric part (the planner's construction)
    c = math.cos(theta)
    one_c = 1.0 - c
    d0, d1, d2 = (m00 - c) / one_c, (m11 - c) / one_c, (m22 - c) / one_c
    if d0 >= d1 and d0 >= d2:  # the first of equal maxima, as np.argmax and max()
        n = (d0, 0.5 * (m01 + m10) / one_c, 0.5 * (m02 + m20) / one_c)
    elif d1 >= d2:
        n = (0.5 * (m10 + m01) / one_c, d1, 0.5 * (m12 + m21) / one_c)
    else:
        n = (0.5 * (m20 + m02) / one_c, 0.5 * (m21 + m12) / one_c, d2)
    norm = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    sign = -1.0 if n[0] * vx + n[1] * vy + n[2] * vz < 0.0 else 1.0
    k = sign * theta / norm
    return (k * n[0], k * n[1], k * n[2])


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
