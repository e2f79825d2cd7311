"""Obstacle avoidance: bend the spline through the same key poses until it clears the world.

When the time-optimal spline through the key poses comes closer to an obstacle (or to the
arm itself) than the clearance, :func:`clear_spline` frees the control points between the
key poses (a spline with extra knots per interval, fitted to the colliding one) and moves
them by sequential linear programming, in the style of TrajOpt's sequential convex
optimization: at every step the distances of the pairs near or below the clearance are
linearized at their witness points on a dense grid,

    d(P + dP) ~ d + (n . dp/dq) M(u) N(u) dP

with ``n`` the witness normal, ``dp/dq`` the analytic point Jacobian of the witness on its
link (:meth:`planner.collision.CollisionModel.gradient`), ``M = J^-1 diag(I, E)`` the map from
pose-space to joint displacements (:func:`planner.smooth_terms.quantities`) and ``N(u)`` the
B-spline basis row. One LP (HiGHS) finds the smallest L1 move of the control points that
lifts every linearized distance to the clearance plus :data:`TARGET_MARGIN_M` (with a cost
on the moves' second differences, :data:`BEND_COST`, so it bends rather than kinks), in a trust
region, with the key poses and end conditions as equalities (``A dP = 0``) and an elastic
slack per row (a large cost) so the LP is always feasible. A step is kept when the total
violation on the grid drops; otherwise the trust region shrinks.

The interval ratios are kept; the caller then time-scales the new spline to its least
feasible duration under every other limit and certifies it at every control sample
(:func:`planner.collision.certify_clearance`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

from .collision import CollisionModel
from .errors import InfeasibleTrajectoryError, ScenarioError
from .ik import Branch, ik_branch
from .path import PathProblem
from .smooth_terms import fit_control_points, quantities
from .so3 import pose_rotvec_to_matrix

FloatArray = NDArray[np.float64]

SAMPLES_PER_SPAN = 24
"""Grid samples per knot span on which the distances are linearized."""
TARGET_MARGIN_M = 0.006
"""The optimizer aims this far above the clearance: room for the motion between the control
samples of the certificate (its between-sample bound) and for the grid's own gaps."""
ACTIVE_BAND_M = 0.03
"""Pairs within this distance above the target enter the LP as rows."""
MAX_ITERATIONS = 60
INITIAL_TRUST = 0.03
"""First trust radius on every control-point coordinate, m or rad."""
MIN_TRUST = 1e-5
SLACK_COST = 1e3
BEND_COST = 20.0
"""Cost of the second differences of the control-point moves relative to the moves: the LP
bends the spline over several control points instead of kinking one."""


class KeyPoseCollision(ScenarioError):
    """A key pose itself is closer to an obstacle (or the arm to itself) than the clearance
    (bad input: exit 2).

    Attributes:
        pose: the key pose's name. pair: the pair. distance_m: the distance, m (negative:
        penetration). clearance_m: the pair's clearance, m.
    """

    def __init__(
        self,
        pose: str,
        pair: str,
        distance_m: float,
        clearance_m: float,
        branch: str,
        *,
        source: str = "",
        index: int = 0,
    ) -> None:
        self.pose, self.pair, self.distance_m, self.clearance_m = (
            pose,
            pair,
            distance_m,
            clearance_m,
        )
        what = (
            f"penetrates {-distance_m * 1e3:.1f} mm"
            if distance_m < 0
            else f"is {distance_m * 1e3:.1f} mm apart"
        )
        super().__init__(
            f"key pose {pose} collides: {pair} {what}, the clearance is "
            f"{clearance_m * 1e3:g} mm (IK branch {branch}; no branch is clear)",
            source=source,
            key=f"path.key_pose[{index}].pose",
        )


class CollisionUnavoidable(InfeasibleTrajectoryError):
    """No collision-free spline through the key poses was found (exit 3).

    Attributes:
        pair: the pair. time_s: when. depth_mm: how far below the clearance the certified
        distance stays there (mm). segment: the key poses it lies between.
    """

    def __init__(
        self, pair: str, time_s: float, depth_mm: float, segment: str, distance_mm: float
    ) -> None:
        self.pair, self.segment, self.depth_mm, self.distance_mm = (
            pair,
            segment,
            depth_mm,
            distance_mm,
        )
        super().__init__(
            f"no collision-free path found: {pair} at t = {time_s:.3f} s ({segment}), "
            + (
                f"penetration {-distance_mm:.1f} mm"
                if distance_mm < 0
                else f"{distance_mm:.1f} mm apart"
            )
            + f", {depth_mm:.1f} mm inside the clearance",
            constraint="collision",
            time_s=time_s,
        )


def clear_branches(
    key_poses: FloatArray,
    names: tuple[str, ...],
    model: CollisionModel,
    branches: list[Branch],
    source: str = "",
) -> list[Branch]:
    """The branches whose key-pose configurations all keep the clearance.

    Raises:
        KeyPoseCollision: when no branch is clear: a key pose that collides on every branch
            (else the first branch's worst), with its worst pair on the first such branch.
    """
    tf = pose_rotvec_to_matrix(key_poses)
    clear: list[Branch] = []
    worst: list[tuple[Branch, FloatArray, FloatArray]] = []  # branch, (n, P) margins
    for b in branches:
        q = ik_branch(model.robot, tf, b)
        if not np.all(np.isfinite(q)):
            clear.append(b)  # unreachable on this branch: the branch check names it
            continue
        margin = model.distances(q).distance_m - model.clearance_m
        if np.all(margin >= 0.0):
            clear.append(b)
        else:
            worst.append((b, margin, np.min(margin, axis=1)))
    if clear or not worst:
        return clear
    everywhere = np.all(np.stack([w[2] < 0.0 for w in worst]), axis=0)  # (n,)
    pose = int(np.argmax(everywhere)) if np.any(everywhere) else int(np.argmin(worst[0][2]))
    b, margin, _ = next(w for w in worst if w[2][pose] < 0.0)
    p = int(np.argmin(margin[pose]))
    d = float(margin[pose, p] + model.clearance_m[p])
    raise KeyPoseCollision(
        names[pose],
        model.pair_names[p],
        d,
        float(model.clearance_m[p]),
        b.label,
        source=source,
        index=pose,
    )


@dataclass(frozen=True)
class ClearSpline:
    """A spline through the key poses that keeps the clearance on the optimizer's grid.

    Attributes:
        problem: its path problem (degree, extra knots). knots: (m,). control_points:
        (n_ctrl, 6). min_margin_m: least distance minus clearance on the grid, m.
        iterations: LP steps taken. q_grid: (S, 6) joints on the grid, rad.
    """

    problem: PathProblem
    knots: FloatArray
    control_points: FloatArray
    min_margin_m: float
    iterations: int
    q_grid: FloatArray


TAPER_FRACTION = 0.2
"""The target margin grows from 0 at a key pose to full at this fraction of its interval: a
key pose is fixed, so its own distances (at least the clearance, checked first) cannot grow."""


def _taper(fraction: FloatArray) -> FloatArray:
    """Weight (S,) of the target margin at grid fractions (S,) of their intervals."""
    out: FloatArray = np.clip(np.minimum(fraction, 1.0 - fraction) / TAPER_FRACTION, 0.0, 1.0)
    return out


def _grid(problem: PathProblem, n_int: int) -> tuple[NDArray[np.int_], FloatArray]:
    per = (problem.extra_knots + 1) * SAMPLES_PER_SPAN
    interval = np.concatenate([np.repeat(np.arange(n_int), per), [n_int - 1]])
    fraction = np.concatenate([np.tile(np.arange(per) / per, n_int), [1.0]])
    return interval, fraction


def clear_spline(
    reference: PathProblem,
    problem: PathProblem,
    ratios: FloatArray,
    branch: Branch,
    model: CollisionModel,
    q_reference: FloatArray | None,
    *,
    target_margin_m: float = TARGET_MARGIN_M,
    ctrl0: FloatArray | None = None,
) -> ClearSpline:
    """Move the free control points of ``problem``'s spline (started at ``ctrl0``, or the
    fit to ``reference``'s interpolant for ``ratios``) until every pair keeps its clearance
    plus ``target_margin_m`` on the grid (see the module docstring).

    The result may still be inside the clearance when the steps stall: the caller's
    certificate decides (and names the pair, time and depth).
    """
    x = np.log(ratios[1:] / ratios[0])[None]
    knots, key_u, _ = problem.knots_and_keys(ratios[None])
    a_eq, _ = problem.interpolation_system(knots, key_u)
    a_eq = a_eq[0]
    ctrl = fit_control_points(reference, problem, ratios) if ctrl0 is None else ctrl0.copy()
    interval, fraction = _grid(problem, ratios.size)
    need = model.clearance_m + target_margin_m * _taper(fraction)[:, None]  # (S, P)
    q_hint = _hint(problem, branch, x, ctrl, interval, fraction, q_reference)

    def measure(ctrl: FloatArray, q_hint: FloatArray):  # type: ignore[no-untyped-def]
        qty = quantities(problem, branch, x, ctrl, interval, fraction, q_hint, False)
        q = qty.joint_jet[0][0]
        if not np.all(np.isfinite(q)):
            return None
        pd = model.distances(q)
        short = need - pd.distance_m
        return qty, pd, float(np.sum(np.maximum(short, 0.0))), float(np.max(short))

    cur = measure(ctrl, q_hint)
    if cur is None:
        raise InfeasibleTrajectoryError("the spline to bend around the obstacles is invalid")
    trust = INITIAL_TRUST
    n_ctrl = ctrl.shape[0]
    nc = ctrl.size
    eq = np.kron(a_eq, np.eye(6))
    second = np.diff(np.eye(n_ctrl), n=2, axis=0)  # (n_ctrl - 2, n_ctrl)
    d2 = np.kron(second, np.eye(6))
    iterations = 0
    while iterations < MAX_ITERATIONS:
        qty, pd, violation, worst = cur
        if worst <= 0.0:
            break
        iterations += 1
        rows_s, rows_p = np.nonzero(pd.distance_m < need + ACTIVE_BAND_M)
        g_q = model.gradient(pd, rows_s, rows_p)  # (R, 6)
        m = qty.m[0][rows_s]  # (R, 6, 6): dq = M dpose
        g_pose = np.einsum("rj,rjk->rk", g_q, m)  # (R, 6)
        basis = qty.basis[0][0][rows_s]  # (R, n_ctrl)
        g_ctrl = (basis[:, :, None] * g_pose[:, None, :]).reshape(rows_s.size, nc)
        r = rows_s.size
        d = pd.distance_m[rows_s, rows_p]
        # variables: dP+ (nc), dP- (nc), slack (r);  -g.(dP+ - dP-) - slack <= d - need
        # variables: dP+, dP- (nc each), slack (r), bend+, bend- (nb each) with
        # bend = D2 dP the second differences of the moves (a smooth bend, not a kink)
        nb = d2.shape[0]
        a_ub = np.hstack([-g_ctrl, g_ctrl, -np.eye(r), np.zeros((r, 2 * nb))])
        b_ub = d - need[rows_s, rows_p]
        a_eq_full = np.vstack(
            [
                np.hstack([eq, -eq, np.zeros((eq.shape[0], r + 2 * nb))]),
                np.hstack([d2, -d2, np.zeros((nb, r)), -np.eye(nb), np.eye(nb)]),
            ]
        )
        cost = np.concatenate([np.ones(2 * nc), np.full(r, SLACK_COST), np.full(2 * nb, BEND_COST)])
        bounds = [(0.0, trust)] * (2 * nc) + [(0.0, None)] * (r + 2 * nb)
        res = linprog(
            cost,
            A_ub=a_ub,
            b_ub=b_ub,
            A_eq=a_eq_full,
            b_eq=np.zeros(a_eq_full.shape[0]),
            bounds=bounds,
            method="highs",
        )
        if res.status != 0 or res.x is None:
            trust *= 0.5
        else:
            step = (res.x[:nc] - res.x[nc : 2 * nc]).reshape(n_ctrl, 6)
            trial = measure(ctrl + step, qty.joint_jet[0][0])
            if trial is not None and trial[2] < violation:
                ctrl = ctrl + step
                cur = trial
                trust = min(trust * 1.5, 4 * INITIAL_TRUST)
            else:
                trust *= 0.4
        if trust < MIN_TRUST:
            break
    pd = cur[1]
    margin = pd.distance_m - model.clearance_m
    return ClearSpline(
        problem, knots[0], ctrl, float(np.min(margin)), iterations, cur[0].joint_jet[0][0]
    )


def _hint(
    problem: PathProblem,
    branch: Branch,
    x: FloatArray,
    ctrl: FloatArray,
    interval: NDArray[np.int_],
    fraction: FloatArray,
    q_reference: FloatArray | None,
) -> FloatArray:
    """Joint values on the grid with continuous 2 pi offsets (from the start configuration)."""
    s = problem.evaluate(
        *_knots_ctrl(problem, x, ctrl), _u(problem, x, interval, fraction), [branch], q_reference
    )
    if not s.valid[0]:
        raise InfeasibleTrajectoryError(f"the spline to bend is invalid: {s.reason[0]}")
    out: FloatArray = s.q[0]
    return out


def _knots_ctrl(
    problem: PathProblem, x: FloatArray, ctrl: FloatArray
) -> tuple[FloatArray, FloatArray]:
    from .optimize import ratios_from_log

    return problem.knots_and_keys(ratios_from_log(x))[0], ctrl[None]


def _u(
    problem: PathProblem, x: FloatArray, interval: NDArray[np.int_], fraction: FloatArray
) -> FloatArray:
    from .smooth_terms import sample_parameters_of

    return sample_parameters_of(problem, x, interval, fraction)[1]


#: Step of the forward differences of the distances in the log interval ratios.
RATIO_STEP = 1e-5


class CollisionRows:
    """The clearance as constraints of the smooth optimizer
    (:class:`planner.smooth.ExtraRows`): it accepts a dense grid whose every pair keeps its
    clearance plus ``accept_margin_m``, and linearizes the pairs within
    :data:`ACTIVE_BAND_M` of ``clearance + target_margin_m`` on its own grid (control
    points: witness gradients; log ratios: forward differences, the knots move)."""

    def __init__(
        self,
        model: CollisionModel,
        problem: PathProblem,
        branch: Branch,
        n_intervals: int,
        q_hint: FloatArray,
        *,
        target_margin_m: float,
        accept_margin_m: float,
    ) -> None:
        self.model, self.problem, self.branch = model, problem, branch
        self.interval, self.fraction = _grid(problem, n_intervals)
        self.need = model.clearance_m + target_margin_m * _taper(self.fraction)[:, None]
        self.accept = model.clearance_m + accept_margin_m
        self.q_hint = q_hint
        self.evaluations = 0

    def accepts(self, q_rad: FloatArray) -> bool:
        """Whether every pair keeps its clearance plus the accept margin at q (S, 6)."""
        self.evaluations += 1
        d = self.model.distances(q_rad).distance_m
        return bool(np.all(d >= self.accept))

    def _distances(self, x: FloatArray, ctrl: FloatArray):  # type: ignore[no-untyped-def]
        qty = quantities(
            self.problem, self.branch, x, ctrl, self.interval, self.fraction, self.q_hint, False
        )
        return qty

    def rows(self, x: FloatArray, ctrl: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Rows ``gx dx + gp dP <= b`` of ``-d`` linearized at (x, ctrl)."""
        nf = x.size
        xs = np.vstack([x, x + RATIO_STEP * np.eye(nf)])
        qty = self._distances(xs, ctrl)
        q = qty.joint_jet[0]  # (nf + 1, S, 6)
        nc = ctrl.size
        if not np.all(np.isfinite(q[0])):
            return np.zeros((0, nf)), np.zeros((0, nc)), np.zeros(0)
        self.q_hint = q[0]
        self.evaluations += 1
        pd = self.model.distances(q[0])
        rows_s, rows_p = np.nonzero(pd.distance_m < self.need + ACTIVE_BAND_M)
        if rows_s.size == 0:
            return np.zeros((0, nf)), np.zeros((0, nc)), np.zeros(0)
        g_q = self.model.gradient(pd, rows_s, rows_p)
        g_pose = np.einsum("rj,rjk->rk", g_q, qty.m[0][rows_s])
        basis = qty.basis[0][0][rows_s]
        g_ctrl = (basis[:, :, None] * g_pose[:, None, :]).reshape(rows_s.size, nc)
        d0 = pd.distance_m[rows_s, rows_p]
        # log ratios: the knots move, so each sample's joints move: dq/dx by forward
        # differences of the batch, then the same witness gradient (chain rule)
        dq_dx = (q[1:, rows_s] - q[0, rows_s]) / RATIO_STEP  # (nf, R, 6)
        gx = np.where(np.isfinite(dq_dx), dq_dx, 0.0)
        gx = np.einsum("rj,frj->rf", g_q, gx)
        # d + gx dx + g_ctrl dP >= need   <=>   -gx dx - g_ctrl dP <= d - need
        return -gx, -g_ctrl, d0 - self.need[rows_s, rows_p]
