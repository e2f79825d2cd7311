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


def cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross products over a last axis of size 3, broadcast: ``np.cross``'s arithmetic
    (``a1 b2 - a2 b1``, ...), the same floats, without its axis moves and copies."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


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


def frame_chain(robot: RobotModel, q: ArrayLike) -> FloatArray:
    """Transforms of frames 0..6 in the base frame, shape (..., 7, 4, 4); frame 0 is identity.

    Frame 6 is the TCP (the flange times :attr:`RobotModel.tcp_in_flange`; the flange itself
    on a model without TCP). The TCP is rigid on link 6, so every Jacobian built from these
    frames is the TCP's."""
    frames = _chain(robot, q, every_frame=True)
    if robot.has_tcp:
        frames[..., 6, :, :] = frames[..., 6, :, :] @ robot.tcp_in_flange
    return frames


def _chain(robot: RobotModel, q: ArrayLike, *, every_frame: bool) -> FloatArray:
    """Frames 0..6 (..., 7, 4, 4) of the DH chain (frame 6 the flange), or with
    ``every_frame=False`` the flange alone (..., 4, 4)."""
    theta = _joints(q) + robot.theta_offset
    ct, st = np.cos(theta), np.sin(theta)
    lead = theta.shape[:-1]
    frames = np.zeros(lead + ((7, 4, 4) if every_frame else (4, 4)))
    frames[..., 3, 3] = 1.0
    # F_{i+1} = F_i A_i column by column, A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha): with R's
    # columns x, y, z, the new columns are x' = c x + s y, y' = cos(alpha) (-s x + c y) +
    # sin(alpha) z, z' = sin(alpha) (s x - c y) + cos(alpha) z, and p' = p + a x' + d z
    # (no 4x4 products; the constant bottom row is never multiplied)
    eye = np.eye(3)
    x, y, z = (np.broadcast_to(eye[:, k], lead + (3,)) for k in range(3))
    p = np.zeros(lead + (3,))
    if every_frame:
        frames[..., 0, :3, :3] = eye
    for i, (d, a, alpha) in enumerate(zip(robot.d, robot.a, robot.alpha, strict=True)):
        c, s = ct[..., i, None], st[..., i, None]
        ca, sa = float(np.cos(alpha)), float(np.sin(alpha))
        x_new = c * x + s * y
        perp = c * y - s * x
        y_new = ca * perp + sa * z
        z_new = ca * z - sa * perp
        p = p + a * x_new + d * z
        x, y, z = x_new, y_new, z_new
        if every_frame:
            out = frames[..., i + 1, :3, :]
            out[..., 0], out[..., 1], out[..., 2], out[..., 3] = x, y, z, p
    if not every_frame:
        out = frames[..., :3, :]
        out[..., 0], out[..., 1], out[..., 2], out[..., 3] = x, y, z, p
    return frames


def forward_kinematics(robot: RobotModel, q: ArrayLike) -> FloatArray:
    """TCP pose (the flange's on a model without TCP) in the base frame for joints ``q``
    (..., 6) rad -> (..., 4, 4), metres."""
    flange = _chain(robot, q, every_frame=False)
    return flange @ robot.tcp_in_flange if robot.has_tcp else flange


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
    lin = cross3(z, frames[..., 6:7, :3, 3] - p)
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
    rel = np.flip(np.cumsum(np.flip(lin, axis=-2), axis=-2), axis=-2) + cross3(w, arm)
    zd = cross3(w, z)
    lin_d = cross3(zd, arm) + cross3(z, rel)
    jd = np.swapaxes(np.concatenate([lin_d, zd], axis=-1), -1, -2)
    return jac, jd
