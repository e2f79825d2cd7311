"""Clamped B-splines: basis, interpolation through key points, derivative control points.

A spline of degree ``p`` on the clamped knot vector ``U`` (length ``n_ctrl + p + 1``) is
``C(s) = sum_i N_{i,p}(s) P_i`` with control points ``P`` of shape (n_ctrl, dim). The parameter
``s`` is time in seconds when the knots are cumulative key-pose times (the paper's eq. 5 up to
the normalisation by the total duration), so derivatives are time derivatives.

Derivative control points follow de Boor's recursion (the paper's eq. 8):
``P'_i = p (P_{i+1} - P_i) / (U_{i+p+1} - U_{i+1})`` on the knot vector ``U[1:-1]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def clamped_knots(breakpoints: ArrayLike, degree: int) -> FloatArray:
    """Clamped knot vector from increasing breakpoints (first = start, last = end), (m,)."""
    b = np.asarray(breakpoints, dtype=float)
    if b.ndim != 1 or b.size < 2 or np.any(np.diff(b) <= 0.0):
        raise ValueError(f"breakpoints must be strictly increasing, got {b.tolist()}")
    return np.concatenate([np.full(degree, b[0]), b, np.full(degree, b[-1])])


def basis_matrix(knots: ArrayLike, degree: int, s: ArrayLike, order: int = 0) -> FloatArray:
    """Values of all basis functions (or their ``order``-th derivatives) at ``s``.

    Batched: ``knots`` may have shape (..., m) with ``s`` of shape (..., N) (one knot vector
    per batch entry), or ``knots`` (m,) with ``s`` (N,).

    Args:
        knots: clamped knot vector(s), shape (..., m).
        degree: spline degree p.
        s: parameters, shape (..., N), inside [knots[0], knots[-1]] (the end is included).
        order: derivative order >= 0 (orders above p give zeros).

    Returns:
        Matrix (..., N, m - p - 1) so that ``basis_matrix(...) @ P`` evaluates the spline.
    """
    u = np.asarray(knots, dtype=float)
    x = np.asarray(s, dtype=float)
    if x.ndim == 0:
        x = x[None]
    m = u.shape[-1]
    n_ctrl = m - degree - 1
    lead = np.broadcast_shapes(u.shape[:-1], x.shape[:-1])
    u = np.broadcast_to(u, lead + (m,))
    x = np.broadcast_to(x, lead + x.shape[-1:])
    if order > degree:
        return np.zeros(x.shape + (n_ctrl,))
    q = degree - order
    # span index k with u[k] <= x < u[k+1]; the last span is closed at the end
    k = np.sum(u[..., None, :] <= x[..., :, None], axis=-1) - 1
    k = np.clip(k, degree, n_ctrl - 1)
    # Cox-de Boor, vectorized: vals[..., j] is N_{k-r+j, r}; knots gathered by flat index
    flat_u = np.ascontiguousarray(u).reshape(-1)
    k_flat = k + (np.arange(flat_u.size // m) * m).reshape(lead + (1,))
    vals = np.ones(x.shape + (1,))
    xj = x[..., None]
    for r in range(1, q + 1):  # the r terms of a degree at once: the same sums, fewer calls
        i = (k_flat - r + 1)[..., None] + np.arange(r)
        ui = np.take(flat_u, i)
        uir = np.take(flat_u, i + r)
        den = uir - ui
        w = np.where(den > 0, (xj - ui) / np.where(den > 0, den, 1.0), 0.0)
        new = np.zeros(x.shape + (r + 1,))
        new[..., 1:] = w * vals
        new[..., :-1] += (1.0 - w) * vals
        vals = new
    n_q = m - q - 1
    full = np.zeros(x.shape + (n_q,))
    cols = (k - q)[..., None] + np.arange(q + 1)
    np.put_along_axis(full, cols, vals, axis=-1)
    # differentiate: N'_{i,r} = r/(u_{i+r}-u_i) N_{i,r-1} - r/(u_{i+r+1}-u_{i+1}) N_{i+1,r-1}
    for r in range(q + 1, degree + 1):
        n_r = m - r - 1
        d0 = (u[..., r : r + n_r] - u[..., :n_r])[..., None, :]
        d1 = (u[..., r + 1 : r + 1 + n_r] - u[..., 1 : 1 + n_r])[..., None, :]
        c0 = np.where(d0 > 0, r / np.where(d0 > 0, d0, 1.0), 0.0)
        c1 = np.where(d1 > 0, r / np.where(d1 > 0, d1, 1.0), 0.0)
        full = c0 * full[..., :n_r] - c1 * full[..., 1 : n_r + 1]
    return full


@dataclass(frozen=True)
class BSpline:
    """A clamped B-spline curve.

    Attributes:
        knots: knot vector, shape (n_ctrl + degree + 1,).
        control_points: shape (n_ctrl, dim).
        degree: polynomial degree p >= 0.
    """

    knots: FloatArray
    control_points: FloatArray
    degree: int

    def __post_init__(self) -> None:
        if self.control_points.ndim != 2:
            raise ValueError("control_points must have shape (n_ctrl, dim)")
        if self.knots.shape != (self.control_points.shape[0] + self.degree + 1,):
            raise ValueError(
                f"{self.knots.size} knots do not fit {self.control_points.shape[0]} control points"
                f" of degree {self.degree}"
            )
        if np.any(np.diff(self.knots) < 0):
            raise ValueError("knots must be non-decreasing")

    @property
    def start(self) -> float:
        """First parameter value."""
        return float(self.knots[0])

    @property
    def end(self) -> float:
        """Last parameter value."""
        return float(self.knots[-1])

    def derivative(self) -> BSpline:
        """The derivative curve: degree p - 1, de Boor derivative control points."""
        p = self.degree
        if p == 0:
            return BSpline(self.knots[1:-1], np.zeros_like(self.control_points[:-1]), 0)
        u = self.knots
        pts = self.control_points
        den = u[p + 1 : p + pts.shape[0]] - u[1 : pts.shape[0]]
        safe = np.where(den > 0, den, 1.0)[:, None]
        d = np.where(den[:, None] > 0, p * (pts[1:] - pts[:-1]) / safe, 0.0)
        return BSpline(u[1:-1].copy(), d, p - 1)

    def __call__(self, s: ArrayLike, order: int = 0) -> FloatArray:
        """Evaluate the ``order``-th derivative at parameters ``s`` (N,) -> (N, dim)."""
        return basis_matrix(self.knots, self.degree, s, order) @ self.control_points


def interpolation_matrix(
    knots: ArrayLike, degree: int, key_s: ArrayLike, end_orders: tuple[int, ...]
) -> FloatArray:
    """Rows of the square interpolation system for key parameters and end derivatives.

    Batched like :func:`basis_matrix`: knots (..., m), key_s (..., n) -> (..., rows, n_ctrl).

    The first ``len(key_s)`` rows evaluate the curve at ``key_s``; then for each ``order`` in
    ``end_orders`` one row at the start and one at the end evaluate that derivative.
    """
    key_s = np.asarray(key_s, dtype=float)
    rows = [basis_matrix(knots, degree, key_s, 0)]
    ends = np.stack([key_s[..., 0], key_s[..., -1]], axis=-1)
    for order in end_orders:
        rows.append(basis_matrix(knots, degree, ends, order))
    return np.concatenate(rows, axis=-2)


def interpolate(
    key_s: ArrayLike,
    key_points: ArrayLike,
    knots: ArrayLike,
    degree: int,
    end_orders: tuple[int, ...],
) -> BSpline:
    """Spline through ``key_points`` (n, dim) at ``key_s`` (n,) with zero end derivatives.

    ``end_orders`` lists derivative orders forced to zero at both ends: ``(1,)`` for rest,
    ``(1, 2)`` for rest-smooth. The system must be square: n + 2 len(end_orders) = n_ctrl.
    """
    pts = np.asarray(key_points, dtype=float)
    u = np.asarray(knots, dtype=float)
    return BSpline(u, interpolation_control_points(key_s, pts, u, degree, end_orders), degree)


def interpolation_control_points(
    key_s: ArrayLike,
    key_points: ArrayLike,
    knots: ArrayLike,
    degree: int,
    end_orders: tuple[int, ...],
) -> FloatArray:
    """Control points (..., n_ctrl, dim) of :func:`interpolate`, batched over knot vectors."""
    pts = np.asarray(key_points, dtype=float)
    a = interpolation_matrix(knots, degree, key_s, end_orders)
    if a.shape[-2] != a.shape[-1]:
        raise ValueError(f"{a.shape[-2]} interpolation conditions for {a.shape[-1]} control points")
    zeros = np.zeros(pts.shape[:-2] + (2 * len(end_orders), pts.shape[-1]))
    rhs = np.concatenate([pts, zeros], axis=-2)
    rhs = np.broadcast_to(rhs, a.shape[:-2] + rhs.shape[-2:])
    if a.shape[-1] >= BANDED_FROM:
        return solve_banded_rows(a, rhs)
    return np.linalg.solve(a, rhs)


#: Interpolation systems of at least this many control points are solved as banded systems.
BANDED_FROM = 40


def solve_banded_rows(a: FloatArray, rhs: FloatArray) -> FloatArray:
    """``a^-1 rhs`` for square systems (..., n, n) whose rows, ordered by their first nonzero
    column, form a band (B-spline collocation: each row has at most degree + 1 nonzeros).

    LAPACK's banded solver with partial pivoting (``scipy.linalg.solve_banded``, imported here
    only), O(n band**2) per system instead of the dense O(n**3), which also stays clear of the
    threaded dense BLAS kernels (on a busy machine their threads cost more than the work).
    """
    from scipy.linalg import solve_banded

    n = a.shape[-1]
    flat_a = a.reshape(-1, n, n)
    flat_b = rhs.reshape(-1, n, rhs.shape[-1])
    nz = np.any(flat_a != 0.0, axis=0)
    order = np.argsort(np.argmax(nz, axis=1), kind="stable")
    nz = nz[order]
    rows = np.arange(n)
    first, last = np.argmax(nz, axis=1), n - 1 - np.argmax(nz[:, ::-1], axis=1)
    lower, upper = int(np.max(rows - first)), int(np.max(last - rows))
    out = np.empty(flat_b.shape)
    for k in range(flat_a.shape[0]):
        ap = flat_a[k, order]
        ab = np.zeros((lower + upper + 1, n))
        for off in range(-upper, lower + 1):  # ab[upper + i - j, j] = a[i, j]
            diag = np.diagonal(ap, offset=-off)
            if off >= 0:
                ab[upper + off, : n - off] = diag
            else:
                ab[upper + off, -off:] = diag
        out[k] = solve_banded((lower, upper), ab, flat_b[k, order])
    return out.reshape(rhs.shape)


def derivative_control_points(
    knots: ArrayLike, ctrl: ArrayLike, degree: int, order: int
) -> FloatArray:
    """Control points of the ``order``-th derivative (de Boor, paper eq. 8), batched.

    ``knots`` (..., m), ``ctrl`` (..., n, dim) -> (..., n - order, dim); the derivative curve
    has degree ``degree - order`` on the knots ``knots[..., order:m - order]``.
    """
    u = np.asarray(knots, dtype=float)
    d = np.asarray(ctrl, dtype=float)
    m = u.shape[-1]
    for c in range(1, order + 1):
        p = degree - c + 1  # degree of the curve being differentiated
        n = d.shape[-2]
        uc = u[..., c - 1 : m - c + 1]
        den = uc[..., p + 1 : p + n] - uc[..., 1:n]
        safe = np.where(den > 0, den, 1.0)[..., None]
        d = np.where(den[..., None] > 0, p * (d[..., 1:, :] - d[..., :-1, :]) / safe, 0.0)
    return d


def evaluate_derivatives(
    knots: ArrayLike, ctrl: ArrayLike, degree: int, s: ArrayLike, max_order: int
) -> list[FloatArray]:
    """Curve and derivatives up to ``max_order`` at ``s`` in one Cox-de Boor pass, batched.

    ``knots`` (..., m), ``ctrl`` (..., n, dim), ``s`` (..., N) -> list of (..., N, dim), one per
    order 0..max_order. Derivatives use the de Boor derivative control points, so each order
    costs one weighted sum over the ``degree - order + 1`` active basis functions.
    """
    u = np.asarray(knots, dtype=float)
    x = np.asarray(s, dtype=float)
    pts = np.asarray(ctrl, dtype=float)
    m = u.shape[-1]
    n_ctrl = m - degree - 1
    k = np.sum(u[..., None, :] <= x[..., :, None], axis=-1) - 1
    k = np.clip(k, degree, n_ctrl - 1)
    lead = k.shape[:-1]
    # gathers by flat index (np.take): fancy indexing with a batch index array is slower
    flat_u = np.ascontiguousarray(u).reshape(-1)
    u_offset = (np.arange(flat_u.size // m) * m).reshape(lead + (1,)) if u.ndim > 1 else 0

    def knot(i: NDArray[np.int_]) -> FloatArray:
        return np.take(flat_u, i + u_offset)

    vals_by_degree: dict[int, FloatArray] = {0: np.ones(x.shape + (1,))}
    vals = vals_by_degree[0]
    for r in range(1, degree + 1):
        new = np.zeros(x.shape + (r + 1,))
        for j in range(r):
            i = k - r + j + 1
            ui, uir = knot(i), knot(i + r)
            den = uir - ui
            w = np.where(den > 0, (x - ui) / np.where(den > 0, den, 1.0), 0.0)
            new[..., j + 1] += w * vals[..., j]
            new[..., j] += (1.0 - w) * vals[..., j]
        vals = new
        vals_by_degree[r] = vals
    out = []
    for c in range(max_order + 1):
        q = degree - c
        if q < 0:
            out.append(np.zeros(x.shape + pts.shape[-1:]))
            continue
        d = derivative_control_points(u, pts, degree, c)
        v = vals_by_degree[q]
        idx = (k - q - c)[..., None] + np.arange(q + 1)  # indices into d
        if pts.ndim > 2:
            n_d = d.shape[-2]
            rows_d = np.ascontiguousarray(d).reshape(-1, d.shape[-1])
            offset = (np.arange(rows_d.shape[0] // n_d) * n_d).reshape(tuple(lead) + (1, 1))
            gathered = np.take(rows_d, idx + offset, axis=0)
        else:
            gathered = d[idx]
        out.append(np.einsum("...j,...jd->...d", v, gathered))
    return out


def constrained_least_squares(
    gram: ArrayLike, target: ArrayLike, a: ArrayLike, rhs: ArrayLike
) -> FloatArray:
    """Control points minimising ``1/2 P^T G P - H^T P`` subject to ``A P = R``, batched.

    Null-space method (robust to the very different scales of G and A): ``P = P0 + N Z`` with
    ``P0`` the least-norm solution of the constraints and ``N`` an orthonormal basis of the
    null space of ``A`` (full row rank assumed).

    Args:
        gram: G (..., n, n), symmetric positive semi-definite (definite on the null space).
        target: H (..., n, dim).
        a: constraint rows A (..., r, n), r <= n.
        rhs: R (..., r, dim).

    Returns:
        P (..., n, dim).
    """
    g = np.asarray(gram, dtype=float)
    a_ = np.asarray(a, dtype=float)
    rows = a_.shape[-2]
    _, _, vt = np.linalg.svd(a_, full_matrices=True)
    p0 = np.linalg.pinv(a_) @ np.asarray(rhs, dtype=float)
    if vt.shape[-1] == rows:
        return np.asarray(p0, dtype=np.float64)
    null = np.swapaxes(vt[..., rows:, :], -1, -2)  # (..., n, n - r)
    nt = np.swapaxes(null, -1, -2)
    reduced = nt @ g @ null
    z = np.linalg.solve(reduced, nt @ (np.asarray(target, dtype=float) - g @ p0))
    return np.asarray(p0 + null @ z, dtype=np.float64)


def derivative_energy_gram(knots: ArrayLike, degree: int, order: int) -> FloatArray:
    """``G_ij = integral of N_i^(order) N_j^(order) du`` over the knot range, batched (..., n, n).

    Gauss-Legendre with 4 nodes per knot span (exact for degree - order <= 3).
    """
    u = np.asarray(knots, dtype=float)
    nodes, weights = np.polynomial.legendre.leggauss(4)
    lo, hi = u[..., :-1, None], u[..., 1:, None]
    half = 0.5 * (hi - lo)
    s = (lo + half * (nodes + 1.0)).reshape(u.shape[:-1] + (-1,))
    w = (half * weights).reshape(u.shape[:-1] + (-1,))
    s = np.clip(s, u[..., :1], u[..., -1:])
    b = basis_matrix(u, degree, s, order)
    return np.asarray(np.einsum("...s,...si,...sj->...ij", w, b, b), dtype=np.float64)
