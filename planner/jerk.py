"""Third derivatives along the path: pose-space twist jerk and joint jerk.

With the geometric Jacobian ``J(q)`` the flange twist is ``V = J q'``; differentiating twice,

    V'' = J q''' + 2 J' q'' + J'' q'    so    q''' = J^-1 (V'' - 2 J' q'' - J'' q').

The bias ``2 J' q'' + J'' q'`` is the flange jerk of the motion with ``q''' = 0``; it is
computed exactly by propagating angular velocity, acceleration and jerk (and the linear
velocity, acceleration and jerk of each frame origin) along the chain, so ``J''`` is never
formed. In pose space ``V = [p'; E phi']``, so

    V'' = [p'''; E phi''' + 2 E' phi'' + E'' phi'].

Every function broadcasts over leading sample axes; ``'`` is d/du at unit time.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .kinematics import cross3, frame_chain, jacobian_and_dot, jacobian_from_frames
from .orientation import angular_rate_matrix, angular_rate_matrix_ddot, angular_rate_matrix_dot
from .robot import RobotModel

FloatArray = NDArray[np.float64]


def _mv(m: FloatArray, v: FloatArray) -> FloatArray:
    return np.einsum("...ij,...j->...i", m, v)


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """``np.cross`` over a last axis of size 3, without its axis shuffling (hot path)."""
    return cross3(a, b)


def pose_twist_jet(
    rotation: str,
    pose: FloatArray,
    pose_d: FloatArray,
    pose_dd: FloatArray,
    pose_ddd: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Flange twist ``[v; w]`` and its first two derivatives (..., 6) from the pose jet.

    Args:
        rotation: orientation coordinates of the pose space.
        pose, pose_d, pose_dd, pose_ddd: pose-space point and derivatives (..., 6).
    """
    phi, pd, pdd, pddd = pose[..., 3:], pose_d[..., 3:], pose_dd[..., 3:], pose_ddd[..., 3:]
    e = angular_rate_matrix(rotation, phi)
    e_d = angular_rate_matrix_dot(rotation, phi, pd)
    e_dd = angular_rate_matrix_ddot(rotation, phi, pd, pdd)
    twist = np.concatenate([pose_d[..., :3], _mv(e, pd)], axis=-1)
    acc = np.concatenate([pose_dd[..., :3], _mv(e, pdd) + _mv(e_d, pd)], axis=-1)
    jerk = np.concatenate(
        [pose_ddd[..., :3], _mv(e, pddd) + 2.0 * _mv(e_d, pdd) + _mv(e_dd, pd)], axis=-1
    )
    return twist, acc, jerk


def _exclusive_cumsum(a: FloatArray) -> FloatArray:
    """Running sums over the last (joint) axis of the joints before each one, (3, ..., 6)."""
    out = np.zeros_like(a)
    np.cumsum(a[..., :-1], axis=-1, out=out[..., 1:])
    return out


def _cross_c(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross products of vectors stored component first, (3, ...) each."""
    return np.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def flange_jerk_bias(frames: FloatArray, q_d: FloatArray, q_dd: FloatArray) -> FloatArray:
    """``2 J' q'' + J'' q'`` (..., 6): the flange twist jerk ``[j; zeta]`` when ``q''' = 0``.

    The chain recursion (angular velocity ``w``, acceleration ``al`` and jerk ``ze`` summed
    joint by joint, each axis ``z_i`` turning with the ``w`` of the joints before it) runs on
    all six joints at once: every running sum is a cumulative sum over the joint axis, and
    the vectors are held component first, (3, ..., 6), so that each product is contiguous.

    Args:
        frames: :func:`planner.kinematics.frame_chain` of ``q``, (..., 7, 4, 4).
        q_d, q_dd: joint velocity and acceleration (..., 6).
    """
    z = np.moveaxis(frames[..., :6, :3, 2], -1, 0)  # (3, ..., 6) joint axes
    p = np.moveaxis(frames[..., :7, :3, 3], -1, 0)
    r = p[..., 1:] - p[..., :-1]  # (3, ..., 6) link vectors
    z = np.ascontiguousarray(z)
    zq = z * q_d
    w_in = _exclusive_cumsum(zq)  # w before joint i
    zd = _cross_c(w_in, z)
    dal = zd * q_d + z * q_dd
    al_in = _exclusive_cumsum(dal)
    zdd = _cross_c(al_in, z) + _cross_c(w_in, zd)
    w = w_in + zq  # w after joint i
    al = al_in + dal
    ze = np.cumsum(zdd * q_d + 2.0 * zd * q_dd, axis=-1)
    wr = _cross_c(w, r)
    terms = _cross_c(ze, r) + 2.0 * _cross_c(al, wr) + _cross_c(w, _cross_c(al, r))
    terms = terms + _cross_c(w, _cross_c(w, wr))
    return np.concatenate(
        [np.moveaxis(np.sum(terms, axis=-1), 0, -1), np.moveaxis(ze[..., 5], 0, -1)], axis=-1
    )


def joint_jerk(
    jac: FloatArray,
    frames: FloatArray,
    q_d: FloatArray,
    q_dd: FloatArray,
    twist_jerk: FloatArray,
) -> FloatArray:
    """``q''' = J^-1 (V'' - 2 J' q'' - J'' q')`` (..., 6); singular J gives inf/NaN rows.

    Args:
        jac: geometric Jacobian (..., 6, 6) at ``q``.
        frames: frame chain (..., 7, 4, 4) at ``q``.
        q_d, q_dd: joint velocity and acceleration (..., 6).
        twist_jerk: second derivative of the flange twist (..., 6).
    """
    rhs = twist_jerk - flange_jerk_bias(frames, q_d, q_dd)
    with np.errstate(all="ignore"):
        try:
            return np.asarray(np.linalg.solve(jac, rhs[..., None])[..., 0], dtype=np.float64)
        except np.linalg.LinAlgError:
            out = np.full(rhs.shape, np.inf)
            ok = np.abs(np.linalg.det(jac)) > 1e-300
            out[ok] = np.linalg.solve(jac[ok], rhs[ok][..., None])[..., 0]
            return out


def joint_jet(
    robot: RobotModel,
    rotation: str,
    q: FloatArray,
    pose: FloatArray,
    pose_d: FloatArray,
    pose_dd: FloatArray,
    pose_ddd: FloatArray,
    frames: FloatArray | None = None,
    jac_inv: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Joint velocity, acceleration and jerk (..., 6), ``M = J^-1 diag(I, E)`` (..., 6, 6),
    the frame chain (..., 7, 4, 4) and ``J^-1`` (..., 6, 6).

    ``q`` (..., 6) is the IK solution at ``pose``; the pose jet is (..., 6) each. ``M`` is the
    exact derivative of ``q`` and of each joint derivative with respect to the pose-space
    derivative of the same order (the highest order enters linearly). ``frames`` and
    ``jac_inv`` may be passed when already known.
    """
    fr: FloatArray = frame_chain(robot, q) if frames is None else frames
    if jac_inv is None:
        with np.errstate(all="ignore"):
            jac_inv = np.asarray(np.linalg.inv(jacobian_from_frames(fr)), dtype=np.float64)
    ji: FloatArray = jac_inv
    twist, acc, jerk = pose_twist_jet(rotation, pose, pose_d, pose_dd, pose_ddd)
    m = np.concatenate(
        [ji[..., :3], ji[..., 3:] @ angular_rate_matrix(rotation, pose[..., 3:])], axis=-1
    )
    with np.errstate(all="ignore"):
        q_d = _mv(ji, twist)
        _, jd = jacobian_and_dot(robot, q, q_d, fr)
        q_dd = _mv(ji, acc - _mv(jd, q_d))
        q_ddd = _mv(ji, jerk - flange_jerk_bias(fr, q_d, q_dd))
    return q_d, q_dd, q_ddd, np.asarray(m, dtype=np.float64), fr, ji
