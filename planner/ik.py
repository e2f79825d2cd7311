"""Analytic inverse kinematics of UR arms: all eight branches, vectorized over poses.

The closed form follows the geometry of the UR wrist (joint axes 2, 3 and 4 parallel):
joint 1 from the wrist-centre projection, joint 5 from the flange position, joint 6 from the
orientation, joints 2-4 from the planar three-link problem. A branch is named by three flags:

* ``shoulder``: +1 / -1, the sign of the ``acos`` in joint 1 ("left"/"right" arm);
* ``wrist``: +1 / -1, the sign of joint 5 ("wrist up"/"down");
* ``elbow``: +1 / -1, the sign of joint 3 ("elbow up"/"down").

``branch index = 4 * (shoulder < 0) + 2 * (wrist < 0) + (elbow < 0)``, 0..7.

Unreachable poses yield NaN rows; :func:`ik_nearest` raises instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import UnreachablePoseError
from .kinematics import dh_transform, forward_kinematics, frame_chain, jacobian_from_frames
from .robot import RobotModel
from .so3 import matrix_to_rotvec, pose_rotvec_to_matrix

FloatArray = NDArray[np.float64]

#: |sin(q5)| below this is treated as the wrist singularity (joint 6 undetermined).
WRIST_SINGULARITY_SIN = 1e-6
#: Gauss-Newton steps of :func:`refine` at most (deltas of mm/mrad converge in 3-4).
REFINE_ITERATIONS = 8
#: Largest flange pose error (m, rad) a refined IK solution may keep; above it the row is NaN.
REFINE_TOLERANCE = 1e-9
#: Damping of the Gauss-Newton step (m, rad scale): negligible against a regular Jacobian,
#: keeps the step bounded at a singularity.
REFINE_DAMPING = 1e-6
#: Cartesian compensation steps before :func:`refine` on a calibrated arm (see :func:`ik_flags`).
COMPENSATION_STEPS = 3
#: How far beyond 1 a cosine of the approximate closed form may be for a refinement start: a
#: pose within reach of the calibrated arm may be just out of reach of its nominal structure.
REFINE_START_SLACK = 0.05


@dataclass(frozen=True)
class Branch:
    """One of the eight IK branches (each flag +1 or -1)."""

    shoulder: int
    wrist: int
    elbow: int

    def __post_init__(self) -> None:
        for name in ("shoulder", "wrist", "elbow"):
            if getattr(self, name) not in (1, -1):
                raise ValueError(f"Branch.{name} must be +1 or -1, got {getattr(self, name)!r}")

    @property
    def index(self) -> int:
        """Branch index 0..7 as documented in the module docstring."""
        return 4 * (self.shoulder < 0) + 2 * (self.wrist < 0) + (self.elbow < 0)

    @classmethod
    def from_index(cls, index: int) -> Branch:
        """Inverse of :attr:`index`."""
        if not 0 <= index <= 7:
            raise ValueError(f"IK branch index must be 0..7, got {index}")
        return cls(
            shoulder=-1 if index & 4 else 1,
            wrist=-1 if index & 2 else 1,
            elbow=-1 if index & 1 else 1,
        )

    @property
    def label(self) -> str:
        """Short text such as ``shoulder+ wrist- elbow+``."""
        sign = {1: "+", -1: "-"}
        return f"shoulder{sign[self.shoulder]} wrist{sign[self.wrist]} elbow{sign[self.elbow]}"


ALL_BRANCHES: tuple[Branch, ...] = tuple(Branch.from_index(i) for i in range(8))


def _wrap(angle: FloatArray) -> FloatArray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def inverse_kinematics(robot: RobotModel, flange_in_base: ArrayLike) -> FloatArray:
    """All eight IK solutions for flange poses (..., 4, 4) -> joints (..., 8, 6), radians.

    Row ``b`` of the branch axis is branch index ``b``; angles are wrapped to (-pi, pi].
    Poses out of reach give NaN in the affected branches. At the wrist singularity
    (sin q5 ~ 0) joint 6 is set to 0 (it is not determined by the pose).
    """
    return np.stack([ik_branch(robot, flange_in_base, b) for b in ALL_BRANCHES], axis=-2)


def ik_branch(robot: RobotModel, flange_in_base: ArrayLike, branch: Branch) -> FloatArray:
    """The IK solution of one branch for flange poses (..., 4, 4) -> joints (..., 6), radians.

    Angles are wrapped to (-pi, pi]; unreachable poses give NaN rows.
    """
    return ik_flags(robot, flange_in_base, branch.shoulder, branch.wrist, branch.elbow)


def ik_flags(
    robot: RobotModel,
    flange_in_base: ArrayLike,
    shoulder: ArrayLike,
    wrist: ArrayLike,
    elbow: ArrayLike,
) -> FloatArray:
    """IK with branch flags (+1/-1) given per pose: flags broadcast against poses (..., 4, 4).

    ``shoulder``, ``wrist`` and ``elbow`` are scalars or arrays of the poses' leading shape, so
    several branches are solved in one vectorized call. Returns joints (..., 6), radians.

    On a table without the nominal UR structure (a calibrated arm,
    :attr:`RobotModel.has_ur_structure` false) the closed form of :meth:`RobotModel.ur_structure`
    starts :func:`refine` on the arm's own FK; a row that does not converge is NaN.
    """
    if robot.has_ur_structure:
        return _ik_closed_form(robot, flange_in_base, shoulder, wrist, elbow)
    structure = robot.ur_structure()
    target = np.asarray(flange_in_base, dtype=float)
    start = _ik_closed_form(structure, target, shoulder, wrist, elbow, slack=REFINE_START_SLACK)
    # Compensate the target in Cartesian space, keeping the branch flags: find the command
    # the nominal structure must reach so that the calibrated arm, at the same joints, reaches
    # the target; ``cmd = FK_nominal(q) FK_calibrated(q)^-1 target`` converges linearly with
    # the (mm-small) difference of the two models and stays on the branch.
    for _ in range(COMPENSATION_STEPS):
        q0 = np.where(np.isfinite(start), start, 0.0)
        cmd = forward_kinematics(structure, q0) @ _inverse_transform(
            forward_kinematics(robot, q0)) @ target  # fmt: skip
        nxt = _ik_closed_form(structure, cmd, shoulder, wrist, elbow, slack=REFINE_START_SLACK)
        start = np.where(np.all(np.isfinite(nxt), axis=-1, keepdims=True), nxt, start)
    return refine(robot, target, start)


def refine(
    robot: RobotModel, flange_in_base: ArrayLike, q_start: ArrayLike,
    iterations: int = REFINE_ITERATIONS,
) -> FloatArray:  # fmt: skip
    """Gauss-Newton on ``robot``'s FK from ``q_start`` (..., 6) rad towards flange poses
    (..., 4, 4), vectorized over every pose: ``dq = J^+ [p* - p; log(R* R^T)]`` with the
    geometric Jacobian (rows [v; w], base frame), damped by :data:`REFINE_DAMPING`.

    Returns joints (..., 6), radians, wrapped to (-pi, pi]; rows whose pose error is still above
    :data:`REFINE_TOLERANCE` (m, rad) after ``iterations`` steps, or that started as NaN, are NaN.
    """
    q_in = np.array(q_start, dtype=float)
    shape = q_in.shape
    target = np.broadcast_to(np.asarray(flange_in_base, dtype=float), shape[:-1] + (4, 4))
    target = target.reshape(-1, 4, 4)
    q = q_in.reshape(-1, 6)
    finite = np.all(np.isfinite(q), axis=-1)
    q = np.where(finite[:, None], q, 0.0)
    err = np.full(q.shape[0], np.inf)
    # every row iterates until its own error is at rounding level, then leaves the active set
    active = np.flatnonzero(finite)
    for _ in range(iterations):
        if active.size == 0:
            break
        frames = frame_chain(robot, q[active])
        residual = _pose_residual(target[active], frames[:, 6, :, :])
        err[active] = np.max(np.abs(residual), axis=-1)
        going = err[active] >= REFINE_TOLERANCE * 1e-3
        active, frames, residual = active[going], frames[going], residual[going]
        if active.size == 0:
            break
        jac = jacobian_from_frames(frames)
        # damped least squares, J^T (J J^T + mu^2 I)^-1 e: J^+ e away from singularities
        gram = jac @ np.swapaxes(jac, -1, -2) + REFINE_DAMPING**2 * np.eye(6)
        q[active] += np.einsum(
            "...ji,...j->...i", jac, np.linalg.solve(gram, residual[..., None])[..., 0]
        )
    if active.size:  # the rows still moving: their error after the last step
        last = forward_kinematics(robot, q[active])
        err[active] = np.max(np.abs(_pose_residual(target[active], last)), axis=-1)
    ok = finite & (err < REFINE_TOLERANCE)
    return np.where(ok[:, None], _wrap(q), np.nan).reshape(shape)


def _pose_residual(target: FloatArray, current: FloatArray) -> FloatArray:
    """``[p* - p; log(R* R^T)]`` (..., 6), m and rad, both in the base frame."""
    dp = target[..., :3, 3] - current[..., :3, 3]
    dr = matrix_to_rotvec(target[..., :3, :3] @ np.swapaxes(current[..., :3, :3], -1, -2))
    return np.concatenate([dp, dr], axis=-1)


def _ik_closed_form(
    robot: RobotModel,
    flange_in_base: ArrayLike,
    shoulder: ArrayLike,
    wrist: ArrayLike,
    elbow: ArrayLike,
    slack: float = 1e-9,
) -> FloatArray:
    """The closed form on a table with the nominal UR structure; see :func:`ik_flags`.
    ``flange_in_base`` is the TCP pose of ``robot`` (the flange = TCP pose * inv(TCP)).

    ``slack``: how far beyond 1 a cosine may be and still be taken as 1 (the pose at the edge
    of reach); a start for :func:`refine` takes :data:`REFINE_START_SLACK`."""
    t = np.asarray(flange_in_base, dtype=float)
    if robot.has_tcp:
        t = t @ _inverse_transform(robot.tcp_in_flange)
    shoulder_s = np.asarray(shoulder, dtype=float)
    wrist_s = np.asarray(wrist, dtype=float)
    elbow_s = np.asarray(elbow, dtype=float)
    d4, d6 = robot.d[3], robot.d[5]
    a2, a3 = robot.a[1], robot.a[2]
    r = t[..., :3, :3]
    p = t[..., :3, 3]
    # joint 1 from the wrist centre (origin of frame 5)
    p05 = p - d6 * r[..., :, 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.hypot(p05[..., 0], p05[..., 1])
        ratio = d4 / rho
        ratio = np.where(np.abs(ratio) > 1.0 + slack, np.nan, np.clip(ratio, -1.0, 1.0))
        q1 = np.arctan2(p05[..., 1], p05[..., 0]) + shoulder_s * np.arccos(ratio) + np.pi / 2.0
    s1, c1 = np.sin(q1), np.cos(q1)
    # joint 5 from the flange position
    c5 = (p[..., 0] * s1 - p[..., 1] * c1 - d4) / d6
    with np.errstate(invalid="ignore"):
        q5 = wrist_s * np.where(np.abs(c5) > 1.0 + slack, np.nan, np.arccos(np.clip(c5, -1.0, 1.0)))
    s5 = np.sin(q5)
    # joint 6 from the rows of R06 (axes of the base expressed in the flange frame)
    sign5 = np.where(s5 < 0.0, -1.0, 1.0)
    num = (-r[..., 0, 1] * s1 + r[..., 1, 1] * c1) * sign5
    den = (r[..., 0, 0] * s1 - r[..., 1, 0] * c1) * sign5
    q6 = np.where(np.abs(s5) < WRIST_SINGULARITY_SIN, 0.0, np.arctan2(num, den))
    # T14 = inv(T01) T06 inv(T45 T56); frame-1 z is the joint-2 axis, so the planar
    # three-link problem lives in frame 1's x-y plane
    t14 = (
        _inverse_transform(_dh(robot, 0, q1))
        @ t
        @ _inverse_transform(_tail_transform(robot, q5, q6))
    )
    x14, y14 = t14[..., 0, 3], t14[..., 1, 3]
    c3 = (x14 * x14 + y14 * y14 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    with np.errstate(invalid="ignore"):
        q3 = elbow_s * np.where(np.abs(c3) > 1.0 + slack, np.nan, np.arccos(np.clip(c3, -1.0, 1.0)))
    q2 = np.arctan2(y14, x14) - np.arctan2(a3 * np.sin(q3), a2 + a3 * np.cos(q3))
    t34 = _inverse_transform(_dh(robot, 1, q2) @ _dh(robot, 2, q3)) @ t14
    q4 = np.arctan2(t34[..., 1, 0], t34[..., 0, 0])
    sol = np.stack([q1, q2, q3, q4, q5, q6], axis=-1)
    bad = ~np.all(np.isfinite(sol), axis=-1, keepdims=True)
    return np.where(bad, np.nan, _wrap(sol))


def _inverse_transform(t: FloatArray) -> FloatArray:
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def _dh(robot: RobotModel, i: int, q: FloatArray) -> FloatArray:
    return dh_transform(q, robot.d[i], robot.a[i], robot.alpha[i])


def _tail_transform(robot: RobotModel, q5: FloatArray, q6: FloatArray) -> FloatArray:
    return _dh(robot, 4, q5) @ _dh(robot, 5, q6)


def ik_nearest(robot: RobotModel, pose_rotvec: ArrayLike, q_ref: ArrayLike) -> FloatArray:
    """The IK solution of one UR pose (6,) closest to ``q_ref`` (6,), radians, shape (6,).

    Each joint is shifted by multiples of 2 pi towards ``q_ref`` within the robot's joint range.
    Raises :class:`UnreachablePoseError` when no branch reaches the pose.
    """
    q_ref = np.asarray(q_ref, dtype=float)
    target = pose_rotvec_to_matrix(pose_rotvec)
    sols = inverse_kinematics(robot, target)
    ok = np.all(np.isfinite(sols), axis=-1)
    if not np.any(ok):
        raise UnreachablePoseError(
            f"pose {np.asarray(pose_rotvec).tolist()} (m, rad) is out of reach"
        )
    cand = sols[ok]
    cand = cand + 2.0 * np.pi * np.round((q_ref - cand) / (2.0 * np.pi))
    cand = np.clip(cand, robot.joint_min, robot.joint_max)
    err = np.abs(forward_kinematics(robot, cand) - target).max(axis=(-2, -1))
    cand = cand[err < 1e-6]
    if cand.shape[0] == 0:
        raise UnreachablePoseError(
            f"pose {np.asarray(pose_rotvec).tolist()} (m, rad) is out of reach"
        )
    return cand[int(np.argmin(np.linalg.norm(cand - q_ref, axis=-1)))]
