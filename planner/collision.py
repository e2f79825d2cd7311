"""Distances between the arm and its world at many joint samples at once, and the certificate.

:class:`CollisionModel` compiles a :class:`~planner.geometry.World` for one robot model into
pair tables: every (robot capsule, obstacle) pair and every checked self pair. For joints
``q`` (N, 6) :meth:`CollisionModel.distances` places the capsules with one
:func:`~planner.kinematics.frame_chain` call and evaluates every pair, vectorized over
samples and pairs: a bounding-sphere broad phase first (a pair whose lower bound is beyond
:data:`CULL_DISTANCE_M` above its clearance keeps that bound), the exact signed distance of
:mod:`planner.distance` for the rest.

**Between samples (no tunnelling).** A point ``p`` rigid on DH frame ``i`` moves at
``|v| <= sum_{j < i} |qd_j| |p - o_j|`` (``o_j`` the origin of joint j's frame), and along the
chain ``|p - o_j| <= sum_{m=j}^{i-1} |o_{m+1} - o_m| + |p - o_i|`` with
``|o_{m+1} - o_m| = hypot(a_m, d_m)``: a constant ``L[k, j]`` per capsule k (its farthest
surface point) and joint j, whatever the configuration. Over one period ``dt`` between samples
k and k+1, ``|qd_j| <= (|qd_j(t_k)| + |qd_j(t_k+1)| + a_j dt) / 2`` with ``a_j`` the joint
acceleration limit, so every point moves at most ``V = sum_j qd_bar_j L[k, j]`` and a distance
to a fixed obstacle changes at most at rate V (at ``V_a + V_b`` for a self pair). The
distance is then at least ``(d_k + d_k+1 - V dt) / 2`` over the whole period (the meeting
point of the two cones ``d_k - V s`` and ``d_k+1 - V (dt - s)``). The certificate requires
that bound, not only the sampled distances, to stay at or above the clearance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .distance import (
    box_value,
    capsule_box,
    capsule_capsule,
    capsule_cylinder,
    capsule_halfspace,
    capsule_sphere,
    cylinder_value,
)
from .errors import InfeasibleTrajectoryError
from .geometry import World
from .kinematics import frame_chain
from .robot import RobotModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int_]

CULL_DISTANCE_M = 0.08
"""Broad phase: a pair whose bounding-sphere lower bound exceeds its clearance by more than
this is not evaluated exactly (its bound stands in, and it cannot bind). Above the farthest
avoidance target plus its active band (:mod:`planner.avoid`), so every linearized row is exact."""


CONTACT_PIECES = 16
"""The mock's contact check bounds every capsule segment in this many pieces, each by the
body's signed distance at its midpoint minus its half length (exact only when one is <= 0)."""


@dataclass(frozen=True)
class PairDistances:
    """Distances of every pair at N samples.

    Attributes:
        distance_m: (N, P) signed distances, m (negative: penetration depth); a culled pair
            holds its broad-phase lower bound.
        witness_m: (N, P, 3) the point on the robot capsule's axis where it is attained.
        normal: (N, P, 3) unit direction that moving the witness along increases the distance.
        other_witness_m: (N, P, 3) for a self pair, the point on the second capsule's axis.
        frames: (N, 7, 4, 4) the DH frames of the samples.
    """

    distance_m: FloatArray
    witness_m: FloatArray
    normal: FloatArray
    other_witness_m: FloatArray
    frames: FloatArray


class CollisionModel:
    """A world compiled for one robot (see the module docstring)."""

    def __init__(self, world: World, robot: RobotModel) -> None:
        self.world = world
        self.robot = robot
        caps = world.capsules()
        self.caps = caps
        pairs_a: list[int] = []
        pairs_b: list[int] = []  # obstacle index, or -1 - capsule index for a self pair
        for k in range(len(caps.names)):
            for o, obs in enumerate(world.obstacles):
                if obs.shape == "plane" and obs.mounting and caps.link[k] <= 1:
                    continue  # the mounting plate against base and shoulder
                pairs_a.append(k)
                pairs_b.append(o)
        for i, j in caps.self_pairs:
            pairs_a.append(int(i))
            pairs_b.append(-1 - int(j))
        self.pair_a = np.asarray(pairs_a, dtype=int)
        self.pair_b = np.asarray(pairs_b, dtype=int)
        self.is_self = self.pair_b < 0
        self.clearance_m = np.where(self.is_self, world.self_clearance_m, world.clearance_m)
        self.pair_names = tuple(
            f"{caps.names[a]} / {caps.names[-1 - b]}"
            if b < 0
            else f"{caps.names[a]} / {world.obstacles[b].name}"
            for a, b in zip(pairs_a, pairs_b, strict=True)
        )
        self._groups = {
            shape: np.flatnonzero(
                (~self.is_self)
                & np.array(
                    [world.obstacles[b].shape == shape if b >= 0 else False for b in pairs_b],
                    dtype=bool,
                )
            )
            for shape in ("box", "cylinder", "sphere", "plane")
        }
        self.reach_m = self._reach()
        self.pair_reach_m = self._pair_reach()
        # the mock's per-tick contact check: the broad phase of each shape's obstacle pairs
        self._contact_groups = {
            shape: (
                idx, self.pair_a[idx],
                np.array([world.obstacles[b].centre for b in self.pair_b[idx]]),
                np.array([world.obstacles[b].rotation for b in self.pair_b[idx]]),
                np.array([world.obstacles[b].half for b in self.pair_b[idx]]),
            )
            for shape, idx in self._groups.items()
            if idx.size
        }  # fmt: skip

    @property
    def n_pairs(self) -> int:
        """Number of pairs P."""
        return int(self.pair_a.size)

    def _reach(self) -> FloatArray:
        """``L[k, j]`` (K, 6): bound on the distance of capsule k's points from joint j's
        axis origin over all configurations, m (0 where joint j does not move capsule k)."""
        r = self.robot
        links = np.hypot(np.asarray(r.a_m), np.asarray(r.d_m))  # |o_{m+1} - o_m|, (6,)
        links = links.copy()
        links[5] += float(np.linalg.norm(r.tcp_in_flange_m_rad[:3]))  # frame 6 is the TCP
        caps = self.caps
        own = np.maximum(np.linalg.norm(caps.p0, axis=-1), np.linalg.norm(caps.p1, axis=-1))
        own = own + caps.radius
        out = np.zeros((len(caps.names), 6))
        for k, i in enumerate(caps.frames):
            for j in range(int(i)):
                out[k, j] = float(np.sum(links[j:i])) + own[k]
        return out

    def _pair_reach(self) -> FloatArray:
        """(P, 6): how fast each pair's distance can change per rad/s of each joint, m. An
        obstacle pair: its capsule's reach. A self pair: only the joints between the two
        capsules' frames move one relative to the other (a common motion keeps the
        distance), so the reach of the farther capsule from those joints."""
        out = self.reach_m[self.pair_a].copy()
        for p in np.flatnonzero(self.is_self):
            a, b = int(self.pair_a[p]), int(-1 - self.pair_b[p])
            fa, fb = int(self.caps.frames[a]), int(self.caps.frames[b])
            if fa > fb:
                a, b, fa, fb = b, a, fb, fa
            row = self.reach_m[b].copy()
            row[:fa] = 0.0
            out[p] = row
        return out

    def capsule_ends(self, frames: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Capsule segment ends (N, K, 3) in the base frame for DH frames (N, 7, 4, 4)."""
        f = frames[:, self.caps.frames]  # (N, K, 4, 4)
        p0 = np.einsum("nkij,kj->nki", f[..., :3, :3], self.caps.p0) + f[..., :3, 3]
        p1 = np.einsum("nkij,kj->nki", f[..., :3, :3], self.caps.p1) + f[..., :3, 3]
        return p0, p1

    def distances(
        self, q_rad: FloatArray, *, cull: bool = True, exact_below_m: float | None = None
    ) -> PairDistances:
        """Every pair's distance at joints (N, 6) rad (see :class:`PairDistances`).

        ``exact_below_m``: evaluate exactly only the pairs whose broad-phase lower bound is
        below this distance (m) instead of the clearance plus :data:`CULL_DISTANCE_M`."""
        q = np.asarray(q_rad, dtype=float).reshape(-1, 6)
        frames = frame_chain(self.robot, q)
        p0, p1 = self.capsule_ends(frames)
        n, npairs = q.shape[0], self.n_pairs
        dist = np.empty((n, npairs))
        wit = np.empty((n, npairs, 3))
        nor = np.empty((n, npairs, 3))
        other = np.zeros((n, npairs, 3))
        rad = self.caps.radius
        obs = self.world.obstacles
        for shape, idx in self._groups.items():
            if idx.size == 0:
                continue
            a = self.pair_a[idx]
            b = self.pair_b[idx]
            a0, a1 = p0[:, a], p1[:, a]  # (N, G, 3)
            centre = np.stack([obs[o].centre for o in b])  # (G, 3)
            rot = np.stack([obs[o].rotation for o in b])
            half = np.stack([obs[o].half for o in b])
            mid = 0.5 * (a0 + a1)
            if shape == "plane":
                d, w, g = capsule_halfspace(a0, a1, rad[a], centre, rot[:, :, 2])
                dist[:, idx], wit[:, idx], nor[:, idx] = d, w, g
                continue
            seg_half = 0.5 * np.linalg.norm(a1 - a0, axis=-1)
            gap = mid - centre
            # a signed distance is 1-Lipschitz: along the segment it is at least its value at
            # the midpoint minus the half length (a tight bound, one evaluation)
            lower = _midpoint_value(shape, mid, centre, rot, half) - seg_half - rad[a]
            threshold = (
                self.clearance_m[idx] + CULL_DISTANCE_M if exact_below_m is None else exact_below_m
            )
            exact = (lower < threshold) | (not cull)
            d = lower.copy()
            w = mid.copy()
            g = gap / np.maximum(np.linalg.norm(gap, axis=-1, keepdims=True), 1e-15)
            if np.any(exact):
                s, c = np.nonzero(exact)
                if shape == "box":
                    de, we, ge = capsule_box(
                        a0[s, c], a1[s, c], rad[a][c], centre[c], rot[c], half[c]
                    )
                elif shape == "cylinder":
                    de, we, ge = capsule_cylinder(
                        a0[s, c], a1[s, c], rad[a][c], centre[c], rot[c], half[c, 0], half[c, 2]
                    )
                else:
                    de, we, ge = capsule_sphere(
                        a0[s, c], a1[s, c], rad[a][c], centre[c], half[c, 0]
                    )
                d[s, c], w[s, c], g[s, c] = de, we, ge
            dist[:, idx], wit[:, idx], nor[:, idx] = d, w, g
        sp = np.flatnonzero(self.is_self)
        if sp.size:
            a = self.pair_a[sp]
            b = -1 - self.pair_b[sp]
            d, wa, wb, g = capsule_capsule(p0[:, a], p1[:, a], rad[a], p0[:, b], p1[:, b], rad[b])
            dist[:, sp], wit[:, sp], nor[:, sp], other[:, sp] = d, wa, g, wb
        return PairDistances(dist, wit, nor, other, frames)

    def contact(self, q_rad: FloatArray) -> tuple[str, float] | None:
        """The deepest obstacle contact (pair name, distance m <= 0) of one configuration
        (6,) rad, or None when no capsule touches an obstacle (the mock's safety check)."""
        q = np.asarray(q_rad, dtype=float)[None]
        p0, p1 = self.capsule_ends(frame_chain(self.robot, q))
        for shape, (_pairs, a, centre, rot, half) in self._contact_groups.items():
            e0, e1 = p0[:, a], p1[:, a]
            if shape == "plane":
                s0 = np.sum((e0 - centre) * rot[:, :, 2], axis=-1)
                s1 = np.sum((e1 - centre) * rot[:, :, 2], axis=-1)
                lower = np.minimum(s0, s1) - self.caps.radius[a]
            else:  # CONTACT_PIECES pieces of every segment, each bounded at its midpoint
                f = (np.arange(CONTACT_PIECES) + 0.5) / CONTACT_PIECES
                mid = e0[..., None, :] + f[:, None] * (e1 - e0)[..., None, :]  # (1, G, k, 3)
                value = _midpoint_value(shape, mid[0].swapaxes(0, 1), centre, rot, half)  # (k, G)
                seg = 0.5 * np.linalg.norm(e1 - e0, axis=-1)[0] / CONTACT_PIECES
                lower = np.min(value, axis=0) - seg - self.caps.radius[a]
            if np.any(lower <= 0.0):
                break
        else:
            return None  # the broad phase alone: nothing touches (the common case)
        d = self.distances(q, exact_below_m=0.0).distance_m[0]
        d = np.where(self.is_self, np.inf, d)
        p = int(np.argmin(d))
        if d[p] > 0.0:
            return None
        return self.pair_names[p], float(d[p])

    def gradient(self, pd: PairDistances, samples: IntArray, pairs: IntArray) -> FloatArray:
        """d distance / d q (R, 6) of rows (sample, pair): ``n . dp/dq`` of the witness on the
        first capsule, minus that of the second's witness for a self pair (``dp/dq_j =
        z_j x (p - o_j)`` for the joints before the capsule's frame)."""
        frames = pd.frames[samples]  # (R, 7, 4, 4)
        z = frames[:, :6, :3, 2]
        o = frames[:, :6, :3, 3]
        n = pd.normal[samples, pairs]

        def point_jac(p: FloatArray, frame: IntArray) -> FloatArray:
            jac = np.cross(z, p[:, None, :] - o)  # (R, 6, 3)
            moving = np.arange(6)[None, :] < frame[:, None]
            out: FloatArray = np.where(moving[..., None], jac, 0.0)
            return out

        fa = self.caps.frames[self.pair_a[pairs]]
        grad = np.einsum("rjc,rc->rj", point_jac(pd.witness_m[samples, pairs], fa), n)
        self_rows = self.is_self[pairs]
        if np.any(self_rows):
            fb = self.caps.frames[np.where(self_rows, -1 - self.pair_b[pairs], 0)]
            jb = point_jac(pd.other_witness_m[samples, pairs], fb)
            grad = grad - np.where(self_rows[:, None], np.einsum("rjc,rc->rj", jb, n), 0.0)
        out: FloatArray = grad
        return out

    def speed_bound(
        self, qd_rad_s: FloatArray, dt_s: FloatArray, accel_rad_s2: FloatArray
    ) -> FloatArray:
        """Largest rate of change of every pair's distance between consecutive samples,
        (N-1, P) m/s, for joint speeds (N, 6) rad/s at the samples, the periods (N-1,) s
        between them and the joint acceleration limits (6,) rad/s^2 (module docstring)."""
        aq = np.abs(qd_rad_s)
        bar = 0.5 * (aq[:-1] + aq[1:] + accel_rad_s2 * np.asarray(dt_s)[:, None])  # (N-1, 6)
        out: FloatArray = bar @ self.pair_reach_m.T
        return out


def _midpoint_value(
    shape: str, points: FloatArray, centre: FloatArray, rot: FloatArray, half: FloatArray
) -> FloatArray:
    """Signed distance (N, G) of points (N, G, 3) to G bodies of one shape (not planes)."""
    if shape == "sphere":
        out: FloatArray = np.linalg.norm(points - centre, axis=-1) - half[:, 0]
        return out
    local = np.einsum("gji,ngj->ngi", rot, points - centre)
    if shape == "box":
        return box_value(local, half)
    return cylinder_value(local, half[:, 0], half[:, 2])


@dataclass(frozen=True)
class Clearance:
    """The collision certificate of one trajectory.

    Attributes:
        min_distance_m: least sampled distance over every pair and sample, m.
        pair: the pair's name (``forearm / fixture``) at that minimum.
        time_s: its time, s. sample: its sample index.
        certified_m: least between-sample lower bound minus the clearance of its pair, over
            every pair and period (>= 0: certified), m.
        certified_pair, certified_time_s: where that least margin is.
        ratio: the binding-report ratio: the worst pair's clearance over its certified lower
            bound (<= 1 passes; inf when the bound is not positive).
        pairs: number of pairs checked; samples: number of samples.
        evaluations: pair distances evaluated (samples x pairs).
    """

    min_distance_m: float
    pair: str
    time_s: float
    sample: int
    certified_m: float
    certified_pair: str
    certified_time_s: float
    ratio: float
    pairs: int
    samples: int
    evaluations: int

    @property
    def ok(self) -> bool:
        """Whether the certificate holds (every bound at or above its clearance)."""
        return self.certified_m >= -1e-12


def certify_clearance(
    model: CollisionModel,
    t_s: FloatArray,
    q_rad: FloatArray,
    qd_rad_s: FloatArray,
    accel_rad_s2: FloatArray,
) -> Clearance:
    """Check the trajectory samples ``t_s`` (N,), ``q_rad``, ``qd_rad_s`` (N, 6) against the
    world: sampled distances and the between-sample bound of the module docstring, in chunks
    of bounded memory."""
    n = q_rad.shape[0]
    chunk = 4096
    best = (math.inf, 0, 0)  # distance, sample, pair
    cert = (math.inf, 0, 0)
    ratio = 0.0
    prev_last: FloatArray | None = None
    for lo in range(0, n, chunk):
        hi = min(n, lo + chunk)
        d = model.distances(q_rad[lo:hi]).distance_m  # (n_c, P)
        s, p = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[s, p] < best[0]:
            best = (float(d[s, p]), lo + int(s), int(p))
        full = d if prev_last is None else np.vstack([prev_last, d])
        start = lo if prev_last is None else lo - 1
        if full.shape[0] >= 2:
            dt = np.diff(t_s[start:hi])
            v = model.speed_bound(qd_rad_s[start:hi], dt, accel_rad_s2)
            lower = 0.5 * (full[:-1] + full[1:] - v * dt[:, None])
        else:
            lower = full
        margin = lower - model.clearance_m
        s, p = np.unravel_index(int(np.argmin(margin)), margin.shape)
        if margin[s, p] < cert[0]:
            cert = (float(margin[s, p]), start + int(s), int(p))
        with np.errstate(divide="ignore"):
            r = np.where(lower > 0, model.clearance_m / np.where(lower > 0, lower, 1.0), np.inf)
        ratio = max(ratio, float(np.max(r)))
        prev_last = d[-1:]
    return Clearance(
        best[0],
        model.pair_names[best[2]],
        float(t_s[best[1]]),
        best[1],
        cert[0],
        model.pair_names[cert[2]],
        float(t_s[cert[1]]),
        ratio,
        model.n_pairs,
        n,
        n * model.n_pairs,
    )


class ClearanceViolated(InfeasibleTrajectoryError):
    """A trajectory comes closer to an obstacle (or the arm to itself) than its clearance,
    at a sample or between samples (the delivery re-check: exit 3).

    Attributes:
        pair: the pair. time_s: when. distance_m: the certified lower bound there, m.
        clearance_m: the pair's clearance, m.
    """

    def __init__(self, pair: str, time_s: float, distance_m: float, clearance_m: float) -> None:
        self.pair, self.distance_m, self.clearance_m = pair, distance_m, clearance_m
        super().__init__(
            f"{pair} comes within {distance_m * 1e3:.1f} mm at t = {time_s:.3f} s (sampled or "
            f"between samples), the clearance is {clearance_m * 1e3:g} mm; skipping this check "
            "takes force=True (--force)",
            constraint="collision",
            time_s=time_s,
        )


def check_clearance(
    model: CollisionModel, t_s: FloatArray, q_rad: FloatArray, qd_rad_s: FloatArray,
    accel_rad_s2: FloatArray,
) -> Clearance:  # fmt: skip
    """:func:`certify_clearance`, raising :class:`ClearanceViolated` when it fails."""
    c = certify_clearance(model, t_s, q_rad, qd_rad_s, accel_rad_s2)
    if not c.ok:
        clearance = float(model.clearance_m[model.pair_names.index(c.certified_pair)])
        raise ClearanceViolated(c.certified_pair, c.certified_time_s, c.certified_m + clearance,
                                clearance)  # fmt: skip
    return c
