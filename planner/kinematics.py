"""Vectorized forward kinematics and geometric Jacobian of a DH-described UR arm (numpy).

Conventions:
    * joint arrays ``q`` have shape (..., 6), radians;
    * poses are homogeneous transforms of the TCP (:attr:`RobotModel.tcp_in_flange`; the tool
      flange when none is set) in the robot's base frame, shape (..., 4, 4), metres;
    * ``tcp_pose_rotvec`` returns UR's ``p[x, y, z, rx, ry, rz]`` (metres, rotation vector in
      radians) with shape (..., 6);
    * the geometric Jacobian maps joint rates to ``[v; w]`` of the flange origin expressed in the
      base frame (m/s, rad/s), shape (..., 6, 6).

The pinocchio model in :mod:`planner.pin_model` is the independent reference these functions
are tested against.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .robot import RobotModel
from .so3 import matrix_to_rotvec

FloatArray = NDArray[np.float64]


def _joints(q: ArrayLike) -> FloatArray:
    arr = np.asarray(q, dtype=float)
    if arr.shape[-1:] != (6,):
        raise ValueError(f"joint array must have shape (..., 6), got {arr.shape}")
    return arr


def dh_transform(theta: ArrayLike, d: ArrayLike, a: ArrayLike, alpha: ArrayLike) -> FloatArray:
    """Standard DH transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``, broadcast over all inputs.

    Angles in radians, lengths in metres; returns shape ``broadcast(...) + (4, 4)``.
    """
    theta, d, a, alpha = np.broadcast_arrays(
        np.asarray(theta, dtype=float), np.asarray(d, dtype=float),
        np.asarray(a, dtype=float), np.asarray(alpha, dtype=float),
    )  # fmt: skip
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = np.zeros(theta.shape + (4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st * ca
    out[..., 0, 2] = st * sa
    out[..., 0, 3] = a * ct
    out[..., 1, 0] = st
    out[..., 1, 1] = ct * ca
    out[..., 1, 2] = -ct * sa
    out[..., 1, 3] = a * st
    out[..., 2, 1] = sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


def link_transforms(robot: RobotModel, q: ArrayLike) -> FloatArray:
    """Per-joint DH transforms ``A_i(q_i)`` (with the joint-zero offsets), (..., 6, 4, 4)."""
    return dh_transform(_joints(q) + robot.theta_offset, robot.d, robot.a, robot.alpha)


def frame_chain(robot: RobotModel, q: ArrayLike) -> FloatArray:
    """Transforms of frames 0..6 in the base frame, shape (..., 7, 4, 4); frame 0 is identity.

    Frame 6 is the TCP (the flange times :attr:`RobotModel.tcp_in_flange`; the flange itself
    on a model without TCP). The TCP is rigid on link 6, so every Jacobian built from these
    frames is the TCP's."""
    links = link_transforms(robot, q)
    lead = links.shape[:-3]
    # the products run on contiguous (..., 4, 4) stacks (matmul on strided views is ~2x slower)
    chain = [np.broadcast_to(np.eye(4), lead + (4, 4)), np.ascontiguousarray(links[..., 0, :, :])]
    for i in range(1, 6):
        chain.append(chain[-1] @ links[..., i, :, :])
    if robot.has_tcp:
        chain[6] = chain[6] @ robot.tcp_in_flange
    return np.stack(chain, axis=-3)


def forward_kinematics(robot: RobotModel, q: ArrayLike) -> FloatArray:
    """TCP pose (the flange's on a model without TCP) in the base frame for joints ``q``
    (..., 6) rad -> (..., 4, 4), metres."""
    return frame_chain(robot, q)[..., 6, :, :]


def tcp_pose_rotvec(robot: RobotModel, q: ArrayLike) -> FloatArray:
    """UR pose ``[x, y, z, rx, ry, rz]`` (m, rad; rotation-vector norm in [0, pi]), (..., 6)."""
    t = forward_kinematics(robot, q)
    return np.concatenate([t[..., :3, 3], matrix_to_rotvec(t[..., :3, :3])], axis=-1)


def jacobian(robot: RobotModel, q: ArrayLike) -> FloatArray:
    """Geometric Jacobian of the flange in the base frame, (..., 6, 6): rows ``[v; w]``."""
    return jacobian_from_frames(frame_chain(robot, q))


def jacobian_from_frames(frames: FloatArray) -> FloatArray:
    """Jacobian (..., 6, 6) from a precomputed :func:`frame_chain` (..., 7, 4, 4)."""
    z = frames[..., :6, :3, 2]  # (..., 6, 3) joint axes z_{i-1}
    p = frames[..., :6, :3, 3]  # (..., 6, 3) joint origins
    lin = np.cross(z, frames[..., 6:7, :3, 3] - p)
    return np.swapaxes(np.concatenate([lin, z], axis=-1), -1, -2)


def jacobian_dot(robot: RobotModel, q: ArrayLike, qd: ArrayLike) -> FloatArray:
    """Time derivative of :func:`jacobian` along joint rates ``qd`` (..., 6) rad/s, (..., 6, 6)."""
    return jacobian_and_dot(robot, q, qd)[1]


def jacobian_and_dot(
    robot: RobotModel, q: ArrayLike, qd: ArrayLike, frames: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """Jacobian and its time derivative along ``qd``, both (..., 6, 6), from one FK pass.

    Closed form for revolute chains: with ``w_i`` the angular velocity of frame i,
    ``dz_i/dt = w_i x z_i`` and ``d(p_6 - p_i)/dt = v_6 - v_i``, with
    ``v_6 - v_i = sum_{j >= i} z_j x (p_6 - p_j) qd_j + w_i x (p_6 - p_i)``.
    ``frames`` may pass a precomputed :func:`frame_chain` of ``q``.
    """
    if frames is None:
        frames = frame_chain(robot, _joints(q))
    qd = np.asarray(qd, dtype=float)
    jac = jacobian_from_frames(frames)
    z = frames[..., :6, :3, 2]
    p = frames[..., :7, :3, 3]
    contrib = z * qd[..., :, None]  # (..., 6, 3)
    w = np.cumsum(contrib, axis=-2) - contrib  # angular velocity of frame i (before joint i)
    lin = np.swapaxes(jac[..., :3, :], -1, -2) * qd[..., :, None]  # z_j x (p6 - p_j) qd_j
    # v_6 - v_i = sum_{j >= i} z_j x (p_6 - p_j) qd_j + w_i x (p_6 - p_i)
    arm = p[..., 6:7, :] - p[..., :6, :]
    rel = np.flip(np.cumsum(np.flip(lin, axis=-2), axis=-2), axis=-2) + np.cross(w, arm)
    zd = np.cross(w, z)
    lin_d = np.cross(zd, arm) + np.cross(z, rel)
    jd = np.swapaxes(np.concatenate([lin_d, zd], axis=-1), -1, -2)
    return jac, jd
