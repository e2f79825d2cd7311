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

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .joint_rates import cross_rows
from .kinematics import frame_chain, jacobian_from_frames
from .orientation import angular_rate_matrix, angular_rate_matrix_ddot, angular_rate_matrix_dot
from .robot import RobotModel

FloatArray = NDArray[np.float64]


def _mv(m: FloatArray, v: FloatArray) -> FloatArray:
    return np.einsum("...ij,...j->...i", m, v)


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
    jet = twist_jet(rotation, pose, pose_d, pose_dd, pose_ddd)
    return jet.twist, jet.acc, jet.jerk


@dataclass(frozen=True)
class TwistJet:
    """The flange twist and its first two derivatives (..., 6) of a pose jet, with the
    orientation maps ``E``, ``E'`` and ``E''`` (..., 3, 3) they were made with."""

    twist: FloatArray
    acc: FloatArray
    jerk: FloatArray
    e: FloatArray
    e_d: FloatArray
    e_dd: FloatArray


def twist_jet(
    rotation: str,
    pose: FloatArray,
    pose_d: FloatArray,
    pose_dd: FloatArray,
    pose_ddd: FloatArray,
    *,
    same_maps: TwistJet | None = None,
    moved_order: int = 0,
) -> TwistJet:
    """:func:`pose_twist_jet` with its maps. ``same_maps``: the jet of a pose jet that differs
    from this one in its order ``moved_order`` (0-2) only, whose maps of lower orders are
    this one's (``E`` depends on the pose, ``E'`` on the pose and pose', ``E''`` on the pose
    to pose''): they are taken over (broadcast), not computed again."""
    phi, pd, pdd, pddd = pose[..., 3:], pose_d[..., 3:], pose_dd[..., 3:], pose_ddd[..., 3:]
    known = same_maps
    if known is not None and moved_order > 0:
        e = known.e
    else:
        e = angular_rate_matrix(rotation, phi)
    if known is not None and moved_order > 1:
        e_d = known.e_d
    else:
        e_d = angular_rate_matrix_dot(rotation, phi, pd)
    e_dd = angular_rate_matrix_ddot(rotation, phi, pd, pdd)
    twist = np.concatenate([pose_d[..., :3], _mv(e, pd)], axis=-1)
    acc = np.concatenate([pose_dd[..., :3], _mv(e, pdd) + _mv(e_d, pd)], axis=-1)
    jerk = np.concatenate(
        [pose_ddd[..., :3], _mv(e, pddd) + 2.0 * _mv(e_d, pdd) + _mv(e_dd, pd)], axis=-1
    )
    return TwistJet(twist, acc, jerk, e, e_d, e_dd)


def running_sum(a: FloatArray, axis: int, *, inclusive: bool) -> FloatArray:
    """Running sums of ``a`` over its joint axis ``axis`` (negative, of length 6): up to each
    joint with it (``inclusive``) or of the joints before it. One addition per joint on the
    slices (``np.cumsum`` over an axis of six is a reduction loop per element; the same sums
    in the same order)."""
    out = np.empty_like(a)
    o, x = np.moveaxis(out, axis, 0), np.moveaxis(a, axis, 0)  # views: joint first
    if inclusive:
        o[0] = x[0]
        for i in range(1, x.shape[0]):
            np.add(o[i - 1], x[i], out=o[i])
    else:
        o[0] = 0.0
        o[1] = x[0]
        for i in range(2, x.shape[0]):
            np.add(o[i - 1], x[i - 1], out=o[i])
    return out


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
    return ChainTerms.of_frames(frames, q_d).jerk_bias(q_dd)


class ChainTerms:
    """The velocity terms of the chain recursion at one joint velocity, component first
    (3, ...) with the joints on axis :attr:`axis`: joint axes ``z``, link vectors ``r``, the
    angular velocity before (``w_in``) and after (``w``) each joint, and the axes' rates
    ``zd = w_in x z``. Both biases, ``J' q'`` (acceleration) and ``2 J' q'' + J'' q'``
    (jerk), are sums over the joints of these.

    Args:
        z, r: joint axes and link vectors ``p_{i+1} - p_i``, (3, ...) with 6 joints on ``axis``.
        q_d: joint velocity, broadcasting against ``z[0]``.
        axis: the joint axis of ``z`` and ``r`` (negative): -1 for (3, ..., 6)
            (:meth:`of_frames`), -2 for component-major rows (3, 6, N)
            (:func:`planner.jerk_rows.joint_jerk_rows`).
    """

    def __init__(self, z: FloatArray, r: FloatArray, q_d: FloatArray, axis: int) -> None:
        self.z, self.r, self.q_d, self.axis = z, r, q_d, axis
        zq = z * q_d
        self.w_in = running_sum(zq, axis, inclusive=False)  # w before joint i
        self.zd = cross_rows(self.w_in, z)
        self.w = self.w_in + zq  # w after joint i
        self.wr = cross_rows(self.w, r)

    @classmethod
    def of_frames(cls, frames: FloatArray, q_d: FloatArray) -> ChainTerms:
        """The chain of a :func:`~planner.kinematics.frame_chain` (..., 7, 4, 4) at joint
        velocity ``q_d`` (..., 6), held (3, ..., 6)."""
        z = np.moveaxis(frames[..., :6, :3, 2], -1, 0)  # (3, ..., 6) joint axes
        p = np.moveaxis(frames[..., :7, :3, 3], -1, 0)
        return cls(np.ascontiguousarray(z), p[..., 1:] - p[..., :-1], q_d, -1)

    def directions(self) -> ChainTerms:
        """The same terms with an axis for several joint accelerations after the component
        axis, (3, 1, ...): :meth:`jerk_bias` of ``q_dd`` (k, ..., 6) gives (k, ..., 6)."""
        out = object.__new__(ChainTerms)
        out.r, out.z, out.w_in = self.r[:, None], self.z[:, None], self.w_in[:, None]
        out.zd, out.w, out.wr = self.zd[:, None], self.w[:, None], self.wr[:, None]
        out.q_d, out.axis = self.q_d, self.axis
        return out

    def acceleration_bias(self) -> FloatArray:
        """``J' q'`` (..., 6): the flange twist rate ``[a; alpha]`` when ``q'' = 0``, with
        ``alpha_k`` the angular acceleration after joint k: ``alpha = alpha_5`` and
        ``a = sum_k alpha_k x r_k + w_k x (w_k x r_k)`` (the layout of :meth:`of_frames`)."""
        al = running_sum(self.zd * self.q_d, self.axis, inclusive=True)
        terms = cross_rows(al, self.r) + cross_rows(self.w, self.wr)
        return self._vector(np.sum(terms, axis=self.axis), np.take(al, 5, axis=self.axis))

    def jerk_bias_parts(self, q_dd: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``2 J' q'' + J'' q'`` at joint acceleration ``q_dd`` (broadcasting against
        ``z[0]``): its linear and angular parts, (3, ...) each, the joint axis summed."""
        z, zd, w_in, w, r, wr, q_d = self.z, self.zd, self.w_in, self.w, self.r, self.wr, self.q_d
        dal = zd * q_d + z * q_dd
        al_in = running_sum(dal, self.axis, inclusive=False)
        zdd = cross_rows(al_in, z) + cross_rows(w_in, zd)
        al = al_in + dal
        ze = running_sum(zdd * q_d + 2.0 * zd * q_dd, self.axis, inclusive=True)
        terms = cross_rows(ze, r) + 2.0 * cross_rows(al, wr) + cross_rows(w, cross_rows(al, r))
        terms = terms + cross_rows(w, cross_rows(w, wr))
        return np.sum(terms, axis=self.axis), np.take(ze, 5, axis=self.axis)

    def jerk_bias(self, q_dd: FloatArray) -> FloatArray:
        """``2 J' q'' + J'' q'`` (..., 6) at joint acceleration ``q_dd`` (..., 6) (the
        layout of :meth:`of_frames`)."""
        return self._vector(*self.jerk_bias_parts(q_dd))

    @staticmethod
    def _vector(linear: FloatArray, angular: FloatArray) -> FloatArray:
        """``[linear; angular]`` (..., 6) of two component-first (3, ...) parts."""
        return np.concatenate([np.moveaxis(linear, 0, -1), np.moveaxis(angular, 0, -1)], axis=-1)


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
    *,
    twist: TwistJet | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Joint velocity, acceleration and jerk (..., 6), ``M = J^-1 diag(I, E)`` (..., 6, 6),
    the frame chain (..., 7, 4, 4) and ``J^-1`` (..., 6, 6).

    ``q`` (..., 6) is the IK solution at ``pose``; the pose jet is (..., 6) each. ``M`` is the
    exact derivative of ``q`` and of each joint derivative with respect to the pose-space
    derivative of the same order (the highest order enters linearly). ``frames``, ``jac_inv``
    and the pose jet's :func:`twist_jet` may be passed when already known.
    """
    fr: FloatArray = frame_chain(robot, q) if frames is None else frames
    if jac_inv is None:
        with np.errstate(all="ignore"):
            jac_inv = np.asarray(np.linalg.inv(jacobian_from_frames(fr)), dtype=np.float64)
    ji: FloatArray = jac_inv
    tw = twist_jet(rotation, pose, pose_d, pose_dd, pose_ddd) if twist is None else twist
    m = np.concatenate([ji[..., :3], ji[..., 3:] @ tw.e], axis=-1)
    q_d, q_dd, q_ddd = _rates(robot, q, fr, ji, tw.twist, tw.acc, tw.jerk)
    return q_d, q_dd, q_ddd, np.asarray(m, dtype=np.float64), fr, ji


def _rates(
    robot: RobotModel,
    q: FloatArray,
    frames: FloatArray,
    jac_inv: FloatArray,
    twist: FloatArray,
    acc: FloatArray,
    jerk: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``q'``, ``q''`` and ``q'''`` (..., 6) from the flange twist and its two derivatives
    (..., 6) at ``q``, its frame chain and ``J^-1`` given: ``q'' = J^-1 (V' - J' q')`` and
    ``q''' = J^-1 (V'' - 2 J' q'' - J'' q')``, both biases from one chain recursion
    (:class:`ChainTerms`; ``J'`` itself is never formed)."""
    with np.errstate(all="ignore"):
        q_d = _mv(jac_inv, twist)
        chain = ChainTerms.of_frames(frames, q_d)
        q_dd = _mv(jac_inv, acc - chain.acceleration_bias())
        q_ddd = _mv(jac_inv, jerk - chain.jerk_bias(q_dd))
    return q_d, q_dd, q_ddd


def joint_jet_partials(
    robot: RobotModel,
    rotation: str,
    q: FloatArray,
    jet: list[FloatArray],
    m: FloatArray,
    base: tuple[FloatArray, FloatArray, FloatArray],
    frames: FloatArray,
    jac_inv: FloatArray,
    step: float,
    twist: TwistJet | None = None,
) -> dict[int, dict[int, FloatArray]]:
    """``d q^(k) / d jet_j`` (S, 6 joints, 6 pose axes) for 1 <= k <= 3 and j < k: forward
    differences of step ``step`` in the 18 lower-order pose-jet directions.

    ``q`` (S, 6) is the IK solution at the pose jet ``jet`` (4 arrays (S, 6)), ``m`` its
    :func:`joint_jet` map (S, 6, 6), ``base`` its joint velocity, acceleration and jerk (S, 6)
    each, ``frames`` and ``jac_inv`` its frame chain and ``J^-1``. The 6 pose directions move
    q (to first order ``q + M h e_d``) and need new frames; the 12 rate directions keep q, its
    frames and ``J^-1``, and a pose'' direction keeps the joint velocity and its chain terms.
    A position direction leaves the orientation maps as they are: only the 3 orientation
    directions of each order pass through them again, and only through the maps of that
    order and above. ``twist``: the pose jet's :func:`twist_jet`, when known.
    """
    n_s = q.shape[0]
    eye = np.eye(6) * step
    trans = eye[:3, None, :]  # the position directions, (3, 1, 6)
    base_jet = twist_jet(rotation, jet[0], jet[1], jet[2], jet[3]) if twist is None else twist
    tw = (base_jet.twist, base_jet.acc, base_jet.jerk)  # at the base, (S, 6) each

    def rot_moved(order: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        moved = [np.broadcast_to(j, (3,) + j.shape) for j in jet]
        moved[order] = jet[order][None] + eye[3:, None, :]
        out = twist_jet(
            rotation, moved[0], moved[1], moved[2], moved[3], same_maps=base_jet, moved_order=order
        )
        return out.twist, out.acc, out.jerk

    def stack(same: FloatArray, moved: FloatArray) -> FloatArray:
        return np.concatenate([np.broadcast_to(same, (3,) + same.shape), moved])

    def six(a: FloatArray) -> FloatArray:
        return np.broadcast_to(a, (6,) + a.shape)

    # the pose directions: q moves, new frames and J^-1
    q_pose = q[None] + np.einsum("sij,dj->dsi", m, eye)
    fr_pose = frame_chain(robot, q_pose)
    with np.errstate(all="ignore"):
        ji_pose = np.asarray(np.linalg.inv(jacobian_from_frames(fr_pose)), dtype=np.float64)
    rot0 = rot_moved(0)
    outs0 = _rates(
        robot, q_pose, fr_pose, ji_pose, *(stack(t, r) for t, r in zip(tw, rot0, strict=True))
    )
    # the pose' directions at the same q
    rot1 = rot_moved(1)
    outs1 = _rates(
        robot, six(q), six(frames), six(jac_inv), np.concatenate([tw[0][None] + trans, rot1[0]]),
        stack(tw[1], rot1[1]), stack(tw[2], rot1[2]),
    )  # fmt: skip
    # the pose'' directions: the joint velocity and J' stay
    rot2 = rot_moved(2)
    q_d = base[0]
    with np.errstate(all="ignore"):
        chain = ChainTerms.of_frames(frames, q_d)
        acc2 = np.concatenate([tw[1][None] + trans, rot2[1]])
        q_dd2 = _mv(jac_inv, acc2 - chain.acceleration_bias())
        bias2 = chain.directions().jerk_bias(q_dd2)
        q_ddd2 = _mv(jac_inv, stack(tw[2], rot2[2]) - bias2)
    moved = {0: outs0, 1: outs1, 2: (q_ddd2, q_ddd2, q_ddd2)}  # pose'': only q''' is read
    partials: dict[int, dict[int, FloatArray]] = {}
    for k in (1, 2, 3):
        partials[k] = {}
        for j in range(k):
            diff = (moved[j][k - 1] - base[k - 1][None]) / step  # (direction, S, joint)
            partials[k][j] = np.transpose(diff, (1, 2, 0)).reshape(n_s, 6, 6)
    return partials
