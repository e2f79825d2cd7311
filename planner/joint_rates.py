"""Joint rates of a flange motion, fused for many samples: the path kernel's hot loop.

For joints ``q`` and the TCP's twist ``V = [v; w]`` and twist rate ``A`` (base frame) at N
samples, ``q' = J^-1 V`` and ``q'' = J^-1 (A - J' q')`` with the geometric Jacobian ``J`` of
the TCP (:func:`planner.kinematics.jacobian`). This is what :func:`planner.kinematics.frame_chain`,
:func:`~planner.kinematics.jacobian_from_frames` and
:func:`~planner.kinematics.jacobian_and_dot` give, computed in one pass that builds only what
the two solves need:

* the DH chain keeps each frame's axes and origin as component rows (3, N), no 4x4 products;
* the columns of ``J`` are written straight into one (6, 6, N) block whose per-sample view is
  what LAPACK solves;
* ``J' q'`` is computed as a vector (the bias acceleration of the TCP at ``q'' = 0``),
  never as the matrix ``J'``: with ``u_i = z_i q'_i``, ``w_i = sum_{j<i} u_j`` (the angular
  velocity before joint i), ``arm_i = p_TCP - p_i`` and ``c_i = u_i x arm_i`` (joint i's
  share of the TCP velocity, column i of ``J`` times ``q'_i``), the derivative of
  ``sum_i c_i`` is ``sum_i (w_i x u_i) x arm_i + u_i x (v_TCP - v_i)`` with
  ``v_TCP - v_i = sum_{j>=i} c_j + w_i x arm_i``; by the Jacobi identity and reordering the
  double sum this is ``J' q' = [sum_i (2 w_i + u_i) x c_i; sum_i w_i x u_i]``;
* cross products are written out per component on contiguous rows (``np.cross`` on small
  trailing axes copies and moves axes on every call).

On a table with the nominal UR structure (every nominal UR arm) the three steps have their
closed forms: the chain on the plane of joints 2-4 from the joints' cosines and sines, which
the closed-form IK hands over (:func:`ur_chain`), ``J^-1`` applied without forming ``J``
(:class:`_UrSolver`) and ``J' q'`` with the parallel axes put in (:func:`_ur_bias`); the same
rates to rounding (tested against the generic chain, LAPACK, pinocchio and central
differences). Calibrated tables take the generic chain and LAPACK.

Layout: every per-sample quantity is component-major, (components, ..., N), so each numpy
call works on long contiguous rows. Singular Jacobians give ``inf`` rows (as
the path kernel always did), never an exception.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .robot import RobotModel

FloatArray = NDArray[np.float64]


def cross_rows(a: FloatArray, b: FloatArray, out: FloatArray | None = None) -> FloatArray:
    """Cross products of component-major vectors: ``a``, ``b`` (3, ...) -> (3, ...)."""
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    tmp = np.empty(out.shape[1:])
    for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        np.multiply(a[i], b[j], out=out[k])
        np.multiply(a[j], b[i], out=tmp)
        out[k] -= tmp
    return out


def chain_axes_origins(robot: RobotModel, q_rows: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Joint axes, origins and the TCP position of joints ``q_rows`` (6, N) rad.

    Returns ``jt`` (6, 6, N), whose rows 3-5 hold the joint axes ``z_0 .. z_5`` (component,
    joint, sample) and rows 0-2 are left for the Jacobian's linear part, and ``origins``
    (3, 7, N): the joint origins ``p_0 .. p_5`` and the TCP ``p_6`` (metres, base frame), the
    same frames as :func:`planner.kinematics.frame_chain`.
    """
    n = q_rows.shape[1]
    theta = q_rows + robot.theta_offset[:, None] if any(robot.theta_offset_rad) else q_rows
    ct, st = np.cos(theta), np.sin(theta)
    jt = np.empty((6, 6, n))
    origins = np.empty((3, 7, n))
    jt[3:, 0] = ((0.0,), (0.0,), (1.0,))
    origins[:, 0] = 0.0
    x = y = z = p = np.empty(0)
    for i, (d, a, alpha) in enumerate(zip(robot.d_m, robot.a_m, robot.alpha_rad, strict=True)):
        c, s = ct[i], st[i]
        ca, sa = math.cos(alpha), math.sin(alpha)
        # F_{i+1} = F_i Rz(theta) Tz(d) Tx(a) Rx(alpha), column by column (kinematics._chain);
        # terms with an exact 0 or 1 factor are left out (the same floats)
        if i == 0:  # F_0 = I: x' = (c, s, 0), perp = (-s, c, 0)
            zero = np.zeros(n)
            x_new, perp = np.stack([c, s, zero]), np.stack([-s, c, zero])
            z_old = np.array([[0.0], [0.0], [1.0]])
        else:
            x_new = c * x + s * y
            perp = c * y - s * x
            z_old = z
        y_new = perp if sa == 0.0 and ca == 1.0 else ca * perp + sa * z_old
        z_new = z_old if sa == 0.0 and ca == 1.0 else ca * z_old - sa * perp
        p_new = origins[:, i + 1] if i < 5 else np.empty((3, n))
        if i == 0:
            p_new[:] = 0.0
        else:
            p_new[:] = p
        if a != 0.0:
            p_new += a * x_new
        if d != 0.0:
            p_new += d * z_old
        x, y, z, p = x_new, y_new, z_new, p_new
        if i < 5:
            jt[3:, i + 1] = z
    if robot.has_tcp:  # the TCP is rigid on the flange: p_TCP = p + R_flange t
        t = robot.tcp_in_flange[:3, 3]
        p = p + t[0] * x + t[1] * y + t[2] * z
    origins[:, 6] = p
    return jt, origins


def joint_rates(
    robot: RobotModel, q: FloatArray, twist: FloatArray, twist_rate: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``q'`` and ``q''`` (N, 6) for joints ``q`` (N, 6) rad (finite), the TCP's twist
    ``[v; w]`` (N, 6) (m/s, rad/s; or per unit of any parameter) and its rate (N, 6).

    Rows where the Jacobian is singular are ``inf`` (the solve has no answer there); nearly
    singular rows are large, as LAPACK gives them.
    """
    q_d, q_dd = joint_rates_rows(
        robot, np.ascontiguousarray(q.T), np.ascontiguousarray(twist.T),
        np.ascontiguousarray(twist_rate.T),
    )  # fmt: skip
    return np.ascontiguousarray(q_d.T), np.ascontiguousarray(q_dd.T)


def joint_rates_rows(
    robot: RobotModel,
    q_rows: FloatArray,
    twist_rows: FloatArray,
    rate_rows: FloatArray,
    trig: tuple[FloatArray, FloatArray] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """:func:`joint_rates` in component-major layout: ``q_rows``, ``twist_rows``,
    ``rate_rows`` (6, N) -> ``q'``, ``q''`` (6, N). ``trig``: the cosines and sines (6, N) of
    ``q_rows`` when the caller has them (the closed-form IK computes them on its way)."""
    if robot.has_ur_structure:
        cos_q, sin_q = (np.cos(q_rows), np.sin(q_rows)) if trig is None else trig
        jt, origins = ur_chain(robot, cos_q, sin_q)
        size = 1.0 + sum(abs(v) for v in robot.a_m + robot.d_m)  # m
        solver = _UrSolver(jt, origins, size)
        qd_rows = solver.solve(twist_rows)
        qd_safe = np.where(np.isfinite(qd_rows), qd_rows, 0.0)  # (nan_to_num of q' in J')
        bias = _ur_bias(jt, origins, qd_safe)
        np.subtract(rate_rows, bias, out=bias)
        return qd_rows, solver.solve(bias)
    jt, origins = chain_axes_origins(robot, q_rows)
    z = jt[3:]
    arm = origins[:, 6:7] - origins[:, :6]  # (3, 6, N) p_TCP - p_i
    cross_rows(z, arm, out=jt[:3])  # linear part: z_i x (p_TCP - p_i)
    jac = np.moveaxis(jt, -1, 0)  # (N, 6, 6) view: rows [v; w], columns the joints

    def solve(b_rows: FloatArray) -> FloatArray:
        return np.ascontiguousarray(_solve(jac, b_rows.T).T)

    qd_rows = solve(twist_rows)
    qd_safe = np.where(np.isfinite(qd_rows), qd_rows, 0.0)  # (nan_to_num of q' in J')
    u = z * qd_safe  # (3, 6, N) u_i = z_i q'_i
    w = np.empty_like(u)  # angular velocity before joint i
    w[:, 0] = 0.0
    for i in range(1, 6):  # (a running sum over 6 joints; np.cumsum on a middle axis is slow)
        np.add(w[:, i - 1], u[:, i - 1], out=w[:, i])
    vel = jt[:3] * qd_safe  # u_i x arm_i: joint i's share of the TCP velocity
    g = cross_rows(w, u)  # w_i x u_i = (dz_i/dt) q'_i
    w += w
    w += u  # w_i + w_{i+1}
    lin = cross_rows(w, vel)
    bias = np.empty_like(rate_rows)
    bias[:3] = lin.sum(axis=1)
    bias[3:] = g.sum(axis=1)
    np.subtract(rate_rows, bias, out=bias)
    return qd_rows, solve(bias)


def ur_chain(
    robot: RobotModel, cos_q: FloatArray, sin_q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """:func:`chain_axes_origins` of a table with the nominal UR structure
    (:attr:`RobotModel.has_ur_structure`) from the cosines and sines (6, N) of its joints.

    Joints 2-4 turn about one axis ``n = (s1, -c1, 0)``, so their frames are planar in the
    plane of frame 1's x axis ``(c1, s1, 0)`` and the base z: the chain is written on the
    plane's two coordinates (the angles' sums by their addition formulas) and lifted to the
    base frame once, and the twists' cosines of +-pi/2 are exact zeros (the generic chain
    multiplies by cos(pi/2) = 6e-17). The same frames to rounding."""
    n = cos_q.shape[1]
    c1, c2, c3, c4, c5, c6 = cos_q
    s1, s2, s3, s4, s5, s6 = sin_q
    d1, d4, d5, d6 = robot.d_m[0], robot.d_m[3], robot.d_m[4], robot.d_m[5]
    a2, a3 = robot.a_m[1], robot.a_m[2]
    jt = np.empty((6, 6, n))
    origins = np.empty((3, 7, n))
    # planar angles of joints 2-4: x_2 = (c2, s2), x_3 = (c23, s23), x_4 = (c234, s234)
    c23 = c2 * c3 - s2 * s3
    s23 = s2 * c3 + c2 * s3
    c234 = c23 * c4 - s23 * s4
    s234 = s23 * c4 + c23 * s4
    jt[3:, 0] = ((0.0,), (0.0,), (1.0,))
    jt[3, 1:4], jt[4, 1:4], jt[5, 1:4] = s1, -c1, 0.0  # z_1 = z_2 = z_3 = n
    z4 = jt[3:, 4]  # (s234 c1, s234 s1, -c234)
    np.multiply(s234, c1, out=z4[0])
    np.multiply(s234, s1, out=z4[1])
    np.negative(c234, out=z4[2])
    # z_5 = c5 y_4 - s5 x_4, y_4 = n, x_4 = (c234 c1, c234 s1, s234)
    sc = s5 * c234
    z5 = jt[3:, 5]
    np.subtract(c5 * s1, sc * c1, out=z5[0])
    np.subtract(-c5 * c1, sc * s1, out=z5[1])
    np.multiply(-s5, s234, out=z5[2])
    # origins: radial distance along (c1, s1, 0) and height of frames 2, 3 and 5
    r2, h2 = a2 * c2, d1 + a2 * s2
    r3, h3 = r2 + a3 * c23, h2 + a3 * s23
    r5 = r3 + d5 * s234
    origins[:, 0] = 0.0
    origins[:2, 1], origins[2, 1] = 0.0, d1
    for i, (r, h) in enumerate(((r2, h2), (r3, h3)), start=2):
        np.multiply(r, c1, out=origins[0, i])
        np.multiply(r, s1, out=origins[1, i])
        origins[2, i] = h
    origins[0, 4] = origins[0, 3] + d4 * s1  # p_4 = p_3 + d4 n
    origins[1, 4] = origins[1, 3] - d4 * c1
    origins[2, 4] = h3
    origins[0, 5] = r5 * c1 + d4 * s1  # p_5 = p_4 + d5 z_4
    origins[1, 5] = r5 * s1 - d4 * c1
    origins[2, 5] = h3 - d5 * c234
    p6 = origins[:, 6]
    np.multiply(z5, d6, out=p6)
    p6 += origins[:, 5]
    if robot.has_tcp:  # p_TCP = p_6 + R_6 t: x_6 = c6 x_5 + s6 y_5, y_6 = c6 y_5 - s6 x_5
        t = robot.tcp_in_flange[:3, 3]
        x4 = np.stack([c234 * c1, c234 * s1, s234])
        y4 = jt[3:, 1]
        x5 = c5 * x4 + s5 * y4
        y5 = -z4
        p6 += t[0] * (c6 * x5 + s6 * y5) + t[1] * (c6 * y5 - s6 * x5) + t[2] * z5
    return jt, origins


def _ur_bias(jt: FloatArray, origins: FloatArray, qd: FloatArray) -> FloatArray:
    """``J' q'`` (6, N) of the nominal UR structure from the frames of :func:`ur_chain` and
    finite ``q'`` (6, N): the general ``[sum_i (2 w_i + u_i) x c_i; sum_i w_i x u_i]`` (module
    docstring) with the chain's structure put in. ``z_0 = e_z`` at ``p_0 = 0``, and joints 1-3
    (0-based) turn about one axis ``n``, so ``u_1 .. u_3`` are parallel: the angular part is
    ``q'_0 S e_z x n + w_4 x u_4 + w_5 x u_5`` (``S = q'_1 + q'_2 + q'_3``, ``w_4 = u_0 + n S``)
    and the three joints' linear terms ``2 u_0 x C + n x D`` with ``C = sum c_i`` and
    ``D = sum sigma_i c_i``, ``2 w_i + u_i = 2 u_0 + sigma_i n``."""
    nx, ny = jt[3, 1], jt[4, 1]
    q0, q1, q2, q3 = qd[0], qd[1], qd[2], qd[3]
    tcp = origins[:, 6]
    bias = np.empty((6, qd.shape[1]))
    # joints 4 and 5 (0-based): u_i = z_i q'_i, w_5 = w_4 + u_4, c_i = u_i x (p_TCP - p_i)
    s = q1 + q2 + q3
    u45 = jt[3:, 4:6] * qd[4:6]  # (3, 2, N)
    w45 = np.empty(u45.shape)
    np.multiply(nx, s, out=w45[0, 0])
    np.multiply(ny, s, out=w45[1, 0])
    w45[2, 0] = q0
    np.add(w45[:, 0], u45[:, 0], out=w45[:, 1])
    ang = cross_rows(w45, u45).sum(axis=1)
    qs = q0 * s
    ang[0] -= ny * qs
    ang[1] += nx * qs
    bias[3:] = ang
    c45 = cross_rows(u45, tcp[:, None] - origins[:, 4:6])
    w45 += w45
    w45 += u45
    lin = cross_rows(w45, c45).sum(axis=1)
    # joint 0: u_0 x (u_0 x p_TCP) = -q'_0^2 (x, y, 0) of p_TCP
    q00 = q0 * q0
    lin[0] -= q00 * tcp[0]
    lin[1] -= q00 * tcp[1]
    # joints 1-3: c_i = q'_i n x (p_TCP - p_i), n x a = (n_y a_z, -n_x a_z, n_x a_y - n_y a_x)
    arm = tcp[:, None] - origins[:, 1:4]  # (3, 3, N)
    c = np.empty(arm.shape)
    np.multiply(ny, arm[2], out=c[0])
    np.multiply(-nx, arm[2], out=c[1])
    np.subtract(nx * arm[1], ny * arm[0], out=c[2])
    c *= qd[1:4]
    big_c = c.sum(axis=1)
    sigma = np.empty((3, qd.shape[1]))
    np.copyto(sigma[0], q1)
    np.add(q1 + q1, q2, out=sigma[1])
    np.add(sigma[1] + q2, q3, out=sigma[2])
    c *= sigma
    big_d = c.sum(axis=1)
    two_q0 = q0 + q0  # 2 u_0 x C = 2 q'_0 (-C_y, C_x, 0)
    lin[0] -= two_q0 * big_c[1]
    lin[1] += two_q0 * big_c[0]
    lin += _n_cross(nx, ny, big_d)
    bias[:3] = lin
    return bias


#: Determinants of the closed-form inverse (:class:`_UrSolver`; unit vectors, lengths scaled
#: by the arm's size) at most this are exactly singular in floating point: the rates are inf.
SINGULAR_TOLERANCE = 1e-14


class _UrSolver:
    """``J^-1 b`` of an arm with the nominal UR structure in closed form, from the frames of
    :func:`ur_chain` (``jt`` (6, 6, N), ``origins`` (3, 7, N)); ``size`` (m) scales the
    tolerance of the determinants with lengths. Samples where ``J`` is exactly singular
    (:data:`SINGULAR_TOLERANCE`) give inf columns, as LAPACK's zero pivot did.

    The axes of joints 2-4 are one direction ``n = (n_x, n_y, 0)`` and the axes of joints 5
    and 6 meet at ``P = p_5``, so at ``P`` (``v_P = v + w x (P - p_TCP)``; ``z_0 = e_z``,
    ``p_0 = 0``):

    * ``n . v_P = n . (z_0 x P) q'_1`` (joints 2-6 move P normal to ``n`` or not at all):
      ``q'_1``, zero at the shoulder singularity;
    * ``w - z_0 q'_1 = n s + z_4 q'_5 + z_5 q'_6`` with ``s = q'_2 + q'_3 + q'_4``: a 3x3
      system by Cramer's rule, ``D = n . (z_4 x z_5)`` zero at the wrist singularity;
    * ``v_P - z_0 x P q'_1 - n x (P - p_3) s = n x (A q'_2 + B q'_3)`` with
      ``A = p_3 - p_1``, ``B = p_3 - p_2`` normal to ``n``: the planar 2x2 system,
      ``E = n . (A x B)`` zero at the elbow singularity; ``q'_4 = s - q'_2 - q'_3``.

    Every unknown is a linear functional of ``[v; w]``: the constructor computes the
    functionals' vectors once, :meth:`solve` applies them to a right-hand side."""

    def __init__(self, jt: FloatArray, origins: FloatArray, size: float) -> None:
        nx, ny = jt[3, 1], jt[4, 1]
        ax, ay, az = jt[3:, 4]
        bx, by, bz = jt[3:, 5]
        p3, pw = origins[:, 3], origins[:, 5]
        self.n, self.pw = (nx, ny), (pw[0], pw[1])
        den1 = ny * pw[0] - nx * pw[1]  # n . (z_0 x P)
        wrist = np.empty((3, 3, nx.shape[0]))  # rows z_4 x z_5, z_5 x n, n x z_4
        np.subtract(ay * bz, az * by, out=wrist[0, 0])
        np.subtract(az * bx, ax * bz, out=wrist[0, 1])
        np.subtract(ax * by, ay * bx, out=wrist[0, 2])
        wrist[1, 0], wrist[1, 1], wrist[1, 2] = -bz * ny, bz * nx, bx * ny - by * nx
        wrist[2, 0], wrist[2, 1], wrist[2, 2] = ny * az, -nx * az, nx * ay - ny * ax
        det_w = nx * wrist[0, 0] + ny * wrist[0, 1]
        a_vec, b_vec = p3 - origins[:, 1], p3 - origins[:, 2]
        nb, na, k3 = (_n_cross(nx, ny, v) for v in (b_vec, a_vec, pw - p3))
        det_e = -_dot_rows(a_vec, nb)  # n . (A x B) = A . (B x n)
        # singular within rounding (LAPACK's exact zero pivot): no answer, inf rows
        self.singular = ((np.abs(den1) <= SINGULAR_TOLERANCE * size)
                         | (np.abs(det_w) <= SINGULAR_TOLERANCE)
                         | (np.abs(det_e) <= SINGULAR_TOLERANCE * size * size))  # fmt: skip
        planar = np.empty((2,) + nb.shape)  # n x (n x B), n x (n x A)
        _n_cross(nx, ny, nb, out=planar[0])
        _n_cross(nx, ny, na, out=planar[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            self.inv_den1 = 1.0 / den1
            wrist *= 1.0 / det_w
            planar[0] *= -1.0 / det_e  # h_1 = n x (B x n) / E
            planar[1] *= 1.0 / det_e  # h_2 = n x (n x A) / E
        self.wrist, self.planar, self.k3 = wrist, planar, k3
        self.r = pw - origins[:, 6]  # P - p_TCP

    def solve(self, b_rows: FloatArray) -> FloatArray:
        """``J^-1 b`` (6, N) for ``b = [v; w]`` (6, N)."""
        out = np.empty(b_rows.shape)
        w = b_rows[3:]
        v_p = cross_rows(w, self.r)
        v_p += b_rows[:3]
        nx, ny = self.n
        q1 = out[0]
        np.multiply(nx, v_p[0], out=q1)
        q1 += ny * v_p[1]
        q1 *= self.inv_den1
        w_z = w[2] - q1  # w - z_0 q'_1
        wrist = self.wrist
        s5_6 = wrist[:, 0] * w[0]  # (s, q'_5, q'_6)
        s5_6 += wrist[:, 1] * w[1]
        s5_6 += wrist[:, 2] * w_z
        s = s5_6[0]
        out[4:] = s5_6[1:]
        # v_P - z_0 x P q'_1 - k3 s, z_0 x P = (-P_y, P_x, 0)
        v_p -= self.k3 * s
        v_p[0] += self.pw[1] * q1
        v_p[1] -= self.pw[0] * q1
        planar = self.planar
        q23 = planar[:, 0] * v_p[0]
        q23 += planar[:, 1] * v_p[1]
        q23 += planar[:, 2] * v_p[2]
        out[1:3] = q23
        np.subtract(s, q23[0], out=out[3])
        out[3] -= q23[1]
        if np.any(self.singular):
            out[:, self.singular] = np.inf
        return out


def _n_cross(
    nx: FloatArray, ny: FloatArray, v: FloatArray, out: FloatArray | None = None
) -> FloatArray:
    """``n x v`` (3, N) for ``n = (n_x, n_y, 0)`` and ``v`` (3, N)."""
    if out is None:
        out = np.empty(v.shape)
    np.multiply(ny, v[2], out=out[0])
    np.multiply(nx, v[2], out=out[1])
    np.negative(out[1], out=out[1])
    np.subtract(nx * v[1], ny * v[0], out=out[2])
    return out


def _dot_rows(a: FloatArray, b: FloatArray) -> FloatArray:
    """Dot products of component-major vectors (3, ...) -> (...)."""
    out: FloatArray = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    return out


def _solve(a: FloatArray, b: FloatArray) -> FloatArray:
    """Batched ``a^-1 b`` for a (N, 6, 6), b (N, 6); singular matrices give inf rows."""
    try:
        solved: FloatArray = np.asarray(np.linalg.solve(a, b[..., None])[..., 0], dtype=np.float64)
        return solved
    except np.linalg.LinAlgError:
        out = np.full(b.shape, np.inf, dtype=np.float64)
        ok = np.abs(np.linalg.det(a)) > 1e-300
        out[ok] = np.linalg.solve(a[ok], b[ok][..., None])[..., 0]
        return out
