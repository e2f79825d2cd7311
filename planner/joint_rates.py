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
    robot: RobotModel, q_rows: FloatArray, twist_rows: FloatArray, rate_rows: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """:func:`joint_rates` in component-major layout: ``q_rows``, ``twist_rows``,
    ``rate_rows`` (6, N) -> ``q'``, ``q''`` (6, N)."""
    jt, origins = chain_axes_origins(robot, q_rows)
    z = jt[3:]
    arm = origins[:, 6:7] - origins[:, :6]  # (3, 6, N) p_TCP - p_i
    cross_rows(z, arm, out=jt[:3])  # linear part: z_i x (p_TCP - p_i)
    jac = np.moveaxis(jt, -1, 0)  # (N, 6, 6) view: rows [v; w], columns the joints
    size = 1.0 + sum(abs(v) for v in robot.a_m + robot.d_m)  # m
    inverse = _ur_inverse(jt, origins, size) if robot.has_ur_structure else None
    if inverse is None:
        qd_rows = np.ascontiguousarray(_solve(jac, twist_rows.T).T)  # (6, N)
    else:
        qd_rows = _apply(inverse, twist_rows)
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
    if inverse is None:
        qdd_rows = _solve(jac, (rate_rows - bias).T).T
    else:
        qdd_rows = _apply(inverse, rate_rows - bias)
    return qd_rows, qdd_rows


#: Determinants of the closed-form inverse (:func:`_ur_inverse`; unit vectors, lengths scaled
#: by the arm's size) at most this are exactly singular in floating point: the rates are inf.
SINGULAR_TOLERANCE = 1e-14


def _dot_rows(a: FloatArray, b: FloatArray) -> FloatArray:
    """Dot products of component-major vectors (3, ...) -> (...)."""
    out: FloatArray = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    return out


def _ur_inverse(
    jt: FloatArray, origins: FloatArray, size: float
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """``J^-1`` (6, 6, N) of an arm with the nominal UR structure in closed form, and a mask
    (N,) of the samples where it does not exist (exactly singular: their rows become inf);
    ``size`` (m) scales the tolerance of the determinants with lengths.

    The axes of joints 2-4 are one direction ``n`` and the axes of joints 5 and 6 meet at
    ``P = p_5``, so at ``P`` (``v_P = v + w x (P - p_TCP)``):

    * ``n . v_P = n . (z_0 x (P - p_0)) q'_1`` (joints 2-6 move P normal to ``n`` or not at
      all): ``q'_1``, zero at the shoulder singularity;
    * ``w - z_0 q'_1 = n s + z_4 q'_5 + z_5 q'_6`` with ``s = q'_2 + q'_3 + q'_4``: a 3x3
      system by Cramer's rule, ``D = n . (z_4 x z_5)`` zero at the wrist singularity;
    * ``v_P - z_0 x (P - p_0) q'_1 - n x (P - p_3) s = n x (A q'_2 + B q'_3)`` with
      ``A = p_3 - p_1``, ``B = p_3 - p_2`` normal to ``n``: the planar 2x2 system,
      ``E = n . (A x B)`` zero at the elbow singularity; ``q'_4 = s - q'_2 - q'_3``.

    Every unknown is a linear functional of ``[v; w]``; the rows of ``J^-1`` are those."""
    z0, n, z4, z5 = jt[3:, 0], jt[3:, 1], jt[3:, 4], jt[3:, 5]
    p0, p1, p2, p3, pw, tcp = (origins[:, i] for i in range(7) if i != 4)
    a_vec, b_vec = p3 - p1, p3 - p2
    lhs = np.stack([z0, z4, z5, n, n, n, n], axis=1)
    rhs = np.stack([pw - p0, z5, n, z4, b_vec, a_vec, pw - p3], axis=1)
    c0, z45, z5n, nz4, nb, na, k3 = np.moveaxis(cross_rows(lhs, rhs), 1, 0)
    den1 = _dot_rows(n, c0)
    det_w = _dot_rows(n, z45)
    det_e = -_dot_rows(a_vec, nb)  # n . (A x B) = A . (B x n)
    # singular within rounding (LAPACK's exact zero pivot): no answer, inf rows
    singular = ((np.abs(den1) <= SINGULAR_TOLERANCE * size)
                | (np.abs(det_w) <= SINGULAR_TOLERANCE)
                | (np.abs(det_e) <= SINGULAR_TOLERANCE * size * size))  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):
        g0 = n / den1
        m_s, m_4, m_5 = z45 / det_w, z5n / det_w, nz4 / det_w
        h1, h2 = (
            np.moveaxis(cross_rows(np.stack([n, n], axis=1), np.stack([-nb, na], axis=1)), 1, 0)
            / det_e
        )  # n x (B x n) / E, n x (n x A) / E
    r = pw - tcp
    rg0, rh1, rh2 = np.moveaxis(cross_rows(r[:, None], np.stack([g0, h1, h2], axis=1)), 1, 0)
    inv = np.empty((6, 6) + n.shape[1:])
    inv[0, :3], inv[0, 3:] = g0, rg0  # q'_1 = v_P . g0
    # w' . m = w . m - (z0 . m) q'_1, for s, q'_5, q'_6
    rows_w = []
    for m in (m_s, m_4, m_5):
        c = _dot_rows(z0, m)
        row = np.empty_like(inv[0])
        np.multiply(-c, inv[0], out=row)
        row[3:] += m
        rows_w.append(row)
    row_s = rows_w[0]
    inv[4], inv[5] = rows_w[1], rows_w[2]
    # v' . h = v_P . h - (c0 . h) q'_1 - (k3 . h) s, for q'_2 and q'_3
    for i, (h, rh) in enumerate(((h1, rh1), (h2, rh2)), start=1):
        inv[i, :3], inv[i, 3:] = h, rh
        inv[i] -= _dot_rows(c0, h) * inv[0] + _dot_rows(k3, h) * row_s
    inv[3] = row_s - inv[1] - inv[2]
    return inv, singular


def _apply(inverse: tuple[FloatArray, NDArray[np.bool_]], b_rows: FloatArray) -> FloatArray:
    """``J^-1 b`` (6, N) for ``b`` (6, N); exactly singular samples inf (as :func:`_solve`)."""
    inv, singular = inverse
    out: FloatArray = np.einsum("ijn,jn->in", inv, b_rows)
    if np.any(singular):
        out[:, singular] = np.inf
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
