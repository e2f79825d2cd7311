"""The optimizers' linear programs given by their nonzeros, and the smooth optimizer's sample
cache: the same answers as the dense and the uncached paths (issue 13)."""

from __future__ import annotations

import numpy as np

from planner.ik import ALL_BRANCHES
from planner.lp import solve_lp, solve_lp_sparse
from planner.plan import _problem
from planner.scenario import load_scenario
from planner.smooth import _SampleCache
from planner.smooth_terms import fit_control_points, quantities


def _program(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A bounded feasible LP: random sparse rows through a feasible point x = 0."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(40, 12)) * (rng.random((40, 12)) < 0.3)
    b = rng.uniform(0.1, 1.0, size=40)
    return rng.normal(size=12), a, b


def test_sparse_rows_in_any_order_give_the_dense_optimum() -> None:
    for seed in range(4):
        cost, a, b = _program(seed)
        lo, hi = np.full(12, -1.0), np.full(12, 1.0)
        dense = solve_lp(cost, a, b, lo, hi)
        row, col = np.nonzero(a)
        order = np.random.default_rng(seed).permutation(row.size)
        sparse = solve_lp_sparse(cost, (row[order], col[order], a[row, col][order]), b, lo, hi)
        plain = solve_lp(cost, a, b, lo, hi, presolve=False)
        assert dense is not None and sparse is not None and plain is not None
        np.testing.assert_allclose(cost @ sparse, cost @ dense, atol=1e-9)
        np.testing.assert_allclose(cost @ plain, cost @ dense, atol=1e-9)
        assert np.all(a @ sparse <= b + 1e-9) and np.all(np.abs(sparse) <= 1.0 + 1e-9)
    # infeasible: x0 >= 1 by its bound and x0 <= 0 by its row
    empty = (np.array([0]), np.array([0]), np.array([1.0]))
    assert solve_lp_sparse(np.ones(1), empty, np.zeros(1), np.ones(1), np.full(1, 2.0)) is None


def test_the_sample_cache_returns_what_a_fresh_evaluation_gives() -> None:
    scenario = load_scenario("paper-smooth")
    reference = _problem(scenario)
    problem = _problem(scenario, 5, 2)
    ratios = np.array([0.3, 0.12, 0.13, 0.2, 0.25])
    ctrl = fit_control_points(reference, problem, ratios)
    x = np.log(ratios[1:] / ratios[0])
    xs = np.vstack([x, x + 1e-6 * np.eye(x.size)])
    n_s = 60
    interval = np.repeat(np.arange(5), 12)
    fraction = np.tile(np.arange(12) / 12, 5)
    q_hint = np.zeros((n_s, 6))
    first = quantities(problem, ALL_BRANCHES[4], xs[:1], ctrl, interval[:1], fraction[:1],
                       q_hint[:1], False)  # fmt: skip
    q_hint[:] = first.joint_jet[0][0, 0]

    def compute(samples: np.ndarray, partials: np.ndarray):  # type: ignore[no-untyped-def]
        return quantities(
            problem, ALL_BRANCHES[4], xs, ctrl, interval[samples], fraction[samples],
            q_hint[samples], partials if np.any(partials) else False,
        )  # fmt: skip

    cache = _SampleCache()
    asks = [
        (np.array([3, 10, 11, 40]), np.array([True, False, False, True])),
        (np.array([3, 4, 10, 11, 50]), np.array([True, False, True, False, False])),
        (np.array([10, 50]), np.array([True, False])),
    ]
    for samples, partials in asks:
        got = cache.get(samples, partials, compute)
        want = compute(samples, partials)
        for g, w in zip(got.joint_jet + got.pose_jet + got.basis, want.joint_jet + want.pose_jet
                        + want.basis, strict=True):  # fmt: skip
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got.m, want.m, rtol=1e-12, atol=1e-12)
        for k, by in want.partials.items():
            for j, d in by.items():
                np.testing.assert_allclose(got.partials[k][j][partials], d[partials], rtol=1e-9,
                                           atol=1e-9)  # fmt: skip
    assert cache.samples.tolist() == [3, 4, 10, 11, 40, 50]
