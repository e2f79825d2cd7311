"""Motion generators of the simulated robot: what sets ``target_q`` on each control tick.

Each generator is sampled once per tick by :class:`mocks.controller.Controller` and returns the
new joint target (rad, shape (6,)); joint velocities and accelerations are finite differences
taken by the controller. Profiles:

* :class:`JointMove` (``movej``): all joints synchronised on one trapezoidal (or triangular)
  profile of the path parameter, limited by the leading joint's speed ``v`` (rad/s) and
  acceleration ``a`` (rad/s^2), as UR's ``movej`` does.
* :class:`LinearMove` (``movel``): TCP position on a straight line and orientation by slerp,
  one trapezoidal profile over the translation (``v`` m/s, ``a`` m/s^2), or over the rotation
  angle when the translation is negligible; joints from inverse kinematics every tick.
* :class:`CircularMove` (``movec``): TCP position on the circle through start, via and goal,
  one trapezoidal profile over the arc length; orientation interpolated to the goal's
  (mode 0) or turned with the circle's tangent (mode 1, "fixed" relative to the path).
* ``movep`` (process move) is a :class:`LinearMove` in this mock: constant tool speed ``v`` on
  the straight segment with trapezoidal ends; the blend radius is not modelled (each segment
  starts and ends at rest), an approximation documented in the script host.
* :class:`ServoTarget` (``servoj``): the latest commanded target, held until the next one.
* :class:`SpeedMove` (``speedj``): joint velocities ramp towards a target with ``a``.
* :class:`Stop` (``stopj``/``servoStop``/``speedStop``): decelerate every joint with ``a``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from planner.so3 import matrix_to_rotvec, rotvec_to_matrix

FloatArray = NDArray[np.float64]

IkSolver = Callable[[FloatArray, FloatArray], FloatArray]
"""``ik(pose_rotvec (6,), q_ref (6,)) -> q (6,)``; raises on an unreachable pose."""


def trapezoid_fraction(t_s: float, distance: float, v: float, a: float) -> tuple[float, bool]:
    """Fraction in [0, 1] of ``distance`` covered at ``t_s`` on a rest-to-rest trapezoid.

    Returns ``(fraction, finished)``; ``v`` and ``a`` are the peak speed and acceleration in
    the distance's unit per second (squared).
    """
    if distance <= 0.0:
        return 1.0, True
    t_acc = v / a
    d_acc = 0.5 * a * t_acc**2
    if 2 * d_acc > distance:  # triangular
        t_acc = math.sqrt(distance / a)
        v = a * t_acc
        d_acc = 0.5 * distance
    t_flat = (distance - 2 * d_acc) / v
    total = 2 * t_acc + t_flat
    if t_s >= total:
        return 1.0, True
    if t_s < t_acc:
        s = 0.5 * a * t_s**2
    elif t_s < t_acc + t_flat:
        s = d_acc + v * (t_s - t_acc)
    else:
        rem = total - t_s
        s = distance - 0.5 * a * rem**2
    return s / distance, False


def triangle_for_duration(distance: float, duration_s: float) -> tuple[float, float]:
    """``(v, a)`` of the rest-to-rest triangular profile covering ``distance`` in
    ``duration_s`` s (UR: a given move time overrides ``a`` and ``v``)."""
    return 2.0 * distance / duration_s, 4.0 * distance / duration_s**2


def _check_speed(v: float, a: float, what: str) -> tuple[float, float]:
    if not (math.isfinite(v) and math.isfinite(a) and v > 0 and a > 0):
        raise ValueError(f"{what} needs finite v > 0 and a > 0, got v={v}, a={a}")
    return v, a


class JointMove:
    """``movej`` from ``q_start`` to ``q_goal`` (rad, (6,)) with leading-joint ``v``, ``a``."""

    def __init__(
        self, q_start: FloatArray, q_goal: FloatArray, v_rad_s: float, a_rad_s2: float
    ) -> None:
        self.v, self.a = _check_speed(v_rad_s, a_rad_s2, "movej")
        self.q_start = np.array(q_start, dtype=float)
        self.q_goal = np.array(q_goal, dtype=float)
        self._delta = self.q_goal - self.q_start
        self._distance = float(np.max(np.abs(self._delta)))
        self._t_s = 0.0
        self.finished = False

    def step(self, dt_s: float, q_now: FloatArray) -> FloatArray:
        self._t_s += dt_s
        frac, self.finished = trapezoid_fraction(self._t_s, self._distance, self.v, self.a)
        return self.q_start + frac * self._delta


class LinearMove:
    """``movel`` to ``pose_goal`` ([x, y, z, rx, ry, rz], m/rad) using ``ik`` per tick."""

    def __init__(
        self, pose_start: FloatArray, pose_goal: FloatArray, v_m_s: float, a_m_s2: float,
        ik: IkSolver,
    ) -> None:  # fmt: skip
        self.v, self.a = _check_speed(v_m_s, a_m_s2, "movel")
        self._p0 = np.array(pose_start[:3], dtype=float)
        self._dp = np.asarray(pose_goal[:3], dtype=float) - self._p0
        self._r0 = rotvec_to_matrix(np.asarray(pose_start[3:], dtype=float))
        r1 = rotvec_to_matrix(np.asarray(pose_goal[3:], dtype=float))
        self._drot = matrix_to_rotvec(self._r0.T @ r1)  # rotation from start to goal, in start
        translation = float(np.linalg.norm(self._dp))
        angle = float(np.linalg.norm(self._drot))
        # UR: the tool speed v applies to the translation; pure rotations use v as rad/s.
        self._distance = translation if translation > 1e-6 else angle
        self._ik = ik
        self._t_s = 0.0
        self.finished = False

    @property
    def distance(self) -> float:
        """Length of the profile: translation in m, or rotation angle in rad if negligible."""
        return self._distance

    def retime(self, duration_s: float) -> None:
        """Replace ``v``/``a`` by the triangular profile lasting ``duration_s`` s."""
        if self._distance > 0 and duration_s > 0:
            self.v, self.a = triangle_for_duration(self._distance, duration_s)

    def pose_at(self, frac: float) -> FloatArray:
        rot = self._r0 @ rotvec_to_matrix(frac * self._drot)
        return np.concatenate([self._p0 + frac * self._dp, matrix_to_rotvec(rot)])

    def step(self, dt_s: float, q_now: FloatArray) -> FloatArray:
        self._t_s += dt_s
        frac, self.finished = trapezoid_fraction(self._t_s, self._distance, self.v, self.a)
        return self._ik(self.pose_at(frac), q_now)


class CircularMove:
    """``movec`` from ``pose_start`` through ``pose_via`` to ``pose_goal`` (m, rad, (6,)),
    tool speed ``v`` m/s and acceleration ``a`` m/s^2 along the arc, ``ik`` per tick.

    ``mode`` 0: the orientation is interpolated (slerp) from the start's to the goal's;
    1: the start orientation turns with the arc about the circle's normal ("fixed").
    Raises ValueError when the three positions do not define a circle (collinear or equal).
    """

    def __init__(
        self, pose_start: FloatArray, pose_via: FloatArray, pose_goal: FloatArray,
        v_m_s: float, a_m_s2: float, mode: int, ik: IkSolver,
    ) -> None:  # fmt: skip
        self.v, self.a = _check_speed(v_m_s, a_m_s2, "movec")
        p0, p1, p2 = (np.asarray(p[:3], dtype=float) for p in (pose_start, pose_via, pose_goal))
        u, w = p1 - p0, p2 - p0
        normal = np.cross(u, w)
        n2 = float(normal @ normal)
        if n2 < 1e-12:
            raise ValueError("movec: start, via and goal positions do not define a circle")
        # circumcentre of the triangle p0, p1, p2
        center = p0 + (np.cross(normal, u) * float(w @ w) + np.cross(w, normal) * float(u @ u)) / (
            2.0 * n2
        )
        self._center = center
        self._normal = normal / math.sqrt(n2)
        self._r0_vec = p0 - center
        self.radius_m = float(np.linalg.norm(self._r0_vec))
        to_goal = p2 - center
        angle = math.atan2(float(self._normal @ np.cross(self._r0_vec, to_goal)),
                           float(self._r0_vec @ to_goal))  # fmt: skip
        self.angle_rad = angle if angle > 0 else angle + 2.0 * math.pi  # p0 -> p1 -> p2
        self._rot0 = rotvec_to_matrix(np.asarray(pose_start[3:], dtype=float))
        rot_goal = rotvec_to_matrix(np.asarray(pose_goal[3:], dtype=float))
        self._drot = matrix_to_rotvec(self._rot0.T @ rot_goal)
        self.mode = mode
        self._distance = self.radius_m * self.angle_rad
        self._ik = ik
        self._t_s = 0.0
        self.finished = False

    def pose_at(self, frac: float) -> FloatArray:
        turn = rotvec_to_matrix(self._normal * (frac * self.angle_rad))
        position = self._center + turn @ self._r0_vec
        if self.mode == 1:
            rot = turn @ self._rot0
        else:
            rot = self._rot0 @ rotvec_to_matrix(frac * self._drot)
        return np.concatenate([position, matrix_to_rotvec(rot)])

    def step(self, dt_s: float, q_now: FloatArray) -> FloatArray:
        self._t_s += dt_s
        frac, self.finished = trapezoid_fraction(self._t_s, self._distance, self.v, self.a)
        return self._ik(self.pose_at(frac), q_now)


class ServoTarget:
    """``servoj``: the latest commanded joint target, held until replaced."""

    finished = False

    def __init__(self, q_target: FloatArray) -> None:
        self.q_target = np.array(q_target, dtype=float)

    def step(self, dt_s: float, q_now: FloatArray) -> FloatArray:
        return self.q_target


class SpeedMove:
    """``speedj``: ramp joint velocity (rad/s, (6,)) to ``qd_target`` with ``a`` rad/s^2.

    ``a`` is the acceleration of the leading axis (the script manual's wording): the joint with
    the largest velocity change accelerates at ``a``, the others proportionally, so every joint
    reaches its target speed on the same tick and the joint-space direction is kept.
    """

    finished = False

    def __init__(self, qd_now: FloatArray, qd_target: FloatArray, a_rad_s2: float) -> None:
        self.qd = np.array(qd_now, dtype=float)
        self.qd_target = np.array(qd_target, dtype=float)
        self.a = a_rad_s2 if math.isfinite(a_rad_s2) and a_rad_s2 > 0 else 1.4

    def step(self, dt_s: float, q_now: FloatArray) -> FloatArray:
        dv = self.qd_target - self.qd
        lead = float(np.max(np.abs(dv)))
        if lead > self.a * dt_s:
            dv = dv * (self.a * dt_s / lead)
        self.qd = self.qd + dv
        return q_now + self.qd * dt_s


PoseOfJoints = Callable[[FloatArray], FloatArray]
"""``pose(q (6,)) -> [x, y, z, rx, ry, rz]`` (m, rad): the active TCP's pose at joints ``q``."""


class ToolSpeedMove:
    """``speedl``: ramp the TCP twist ``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s, base frame)
    to ``xd_target``, then hold it, integrated at the control period.

    Each tick the twist moves toward the target by at most ``a * dt`` (m/s, the norm of the
    translational change) and ``a_rot * dt`` (rad/s, the rotational change; URScript's
    ``aRot`` defaults to ``a``); the TCP pose advances by the twist over ``dt`` (position plus
    ``v dt``; orientation turned by ``exp(w dt)`` about base axes) and ``ik`` gives the joints
    nearest the current ones. Like ``speedj`` it runs until replaced (``speedStop``, another
    command); the joint targets pass the controller's safety check as every motion's do, so a
    twist the arm cannot follow (a singularity, a joint limit) ends in a protective stop.
    """

    finished = False

    def __init__(
        self, xd_now: FloatArray, xd_target: FloatArray, a_m_s2: float, pose_of: PoseOfJoints,
        ik: IkSolver, a_rot_rad_s2: float | None = None,
    ) -> None:  # fmt: skip
        self.xd = np.array(xd_now, dtype=float)
        self.xd_target = np.array(xd_target, dtype=float)
        self.set_acceleration(a_m_s2, a_rot_rad_s2)
        self._pose_of = pose_of
        self._ik = ik

    def set_acceleration(self, a_m_s2: float, a_rot_rad_s2: float | None = None) -> None:
        """Tool acceleration ``a`` (m/s^2) and ``aRot`` (rad/s^2, default ``a``); a value that
        is not finite and positive gives URScript's default 1.2."""
        self.a = a_m_s2 if math.isfinite(a_m_s2) and a_m_s2 > 0 else 1.2
        a_rot = self.a if a_rot_rad_s2 is None else a_rot_rad_s2
        self.a_rot = a_rot if math.isfinite(a_rot) and a_rot > 0 else self.a

    def step(self, dt_s: float, q_now: FloatArray) -> FloatArray:
        change = self.xd_target - self.xd
        for part, limit in ((slice(0, 3), self.a * dt_s), (slice(3, 6), self.a_rot * dt_s)):
            norm = float(np.linalg.norm(change[part]))
            if norm > limit:
                change[part] *= limit / norm
        self.xd = self.xd + change
        pose = self._pose_of(q_now)
        position = pose[:3] + self.xd[:3] * dt_s
        rotation = rotvec_to_matrix(self.xd[3:] * dt_s) @ rotvec_to_matrix(pose[3:])
        return self._ik(np.concatenate([position, matrix_to_rotvec(rotation)]), q_now)


class Stop:
    """Decelerate each joint from ``qd_now`` (rad/s, (6,)) to rest with ``a`` rad/s^2."""

    def __init__(self, qd_now: FloatArray, a_rad_s2: float) -> None:
        self.qd = np.array(qd_now, dtype=float)
        self.a = a_rad_s2 if math.isfinite(a_rad_s2) and a_rad_s2 > 0 else 2.0
        self.finished = not np.any(self.qd)

    def step(self, dt_s: float, q_now: FloatArray) -> FloatArray:
        dv = np.clip(-self.qd, -self.a * dt_s, self.a * dt_s)
        self.qd = self.qd + dv
        self.finished = not np.any(self.qd)
        return q_now + self.qd * dt_s
