"""Warm-started linear programs (:class:`planner.lp.WarmStart`): the same optimum as a cold
solve, as rows join and leave between programs and coefficients change, and a clear refusal
of a warm start without one key per row."""

from __future__ import annotations

import numpy as np
import pytest

from planner.lp import WarmStart, solve_lp


def _program(
    rng: np.random.Generator, n_rows: int, n: int, x0: np.ndarray | None = None
) -> tuple[np.ndarray, ...]:
    """A bounded program that ``x0`` (in the box, random when None) satisfies strictly."""
    a = rng.normal(size=(n_rows, n))
    x0 = rng.uniform(-0.25, 0.25, size=n) if x0 is None else x0
    b = a @ x0 + rng.uniform(0.1, 1.0, size=n_rows)
    return rng.normal(size=n), a, b, np.full(n, -1.0), np.full(n, 1.0)


def test_warm_starts_reach_the_cold_optimum_as_rows_change() -> None:
    rng = np.random.default_rng(5)
    n = 12
    x_feas = rng.uniform(-0.25, 0.25, size=n)  # every program below admits it
    cost, a, b, lo, hi = _program(rng, 60, n, x_feas)
    keys = list(range(60))
    a_eq = rng.normal(size=(2, n))
    b_eq = a_eq @ x_feas
    warm = WarmStart()
    next_key = 60
    for step in range(8):
        eq_keys = [("eq", 0), ("eq", 1)]
        got = solve_lp(cost, a, b, lo, hi, a_eq, b_eq, warm=warm, row_keys=keys + eq_keys)
        want = solve_lp(cost, a, b, lo, hi, a_eq, b_eq)
        assert want is not None, step
        assert got is not None, step
        assert cost @ got == pytest.approx(cost @ want, rel=1e-9, abs=1e-9)
        assert np.all(a @ got <= b + 1e-9) and np.allclose(a_eq @ got, b_eq, atol=1e-9)
        assert warm.n_col == n and len(warm.row_status) == len(keys) + 2
        # the next program: drop a third of the rows (some of them active), add new ones,
        # perturb every coefficient and the costs (as a step of the smooth optimizer does)
        keep = rng.permutation(len(keys))[: 2 * len(keys) // 3]
        _, a_new, _, _, _ = _program(rng, 20, n, x_feas)
        a = np.vstack([a[keep], a_new]) * (1.0 + 0.01 * rng.normal(size=(keep.size + 20, n)))
        b = a @ x_feas + rng.uniform(0.1, 1.0, size=a.shape[0])
        keys = [keys[i] for i in keep] + list(range(next_key, next_key + 20))
        next_key += 20
        cost = cost + 0.05 * rng.normal(size=n)
        hi = hi * (0.7 if step % 2 else 1.4)  # 0.49 or more: x_feas stays inside
        lo = -hi


def test_a_warm_start_after_another_column_count_starts_cold() -> None:
    rng = np.random.default_rng(6)
    warm = WarmStart()
    cost, a, b, lo, hi = _program(rng, 30, 8)
    assert solve_lp(cost, a, b, lo, hi, warm=warm, row_keys=list(range(30))) is not None
    assert warm.basis(9, list(range(30))) is None
    cost, a, b, lo, hi = _program(rng, 30, 9)
    got = solve_lp(cost, a, b, lo, hi, warm=warm, row_keys=list(range(30)))
    want = solve_lp(cost, a, b, lo, hi)
    assert got is not None and want is not None
    assert cost @ got == pytest.approx(cost @ want, rel=1e-9, abs=1e-9)


def test_a_warm_start_needs_one_key_per_row() -> None:
    rng = np.random.default_rng(7)
    cost, a, b, lo, hi = _program(rng, 10, 4)
    with pytest.raises(ValueError, match="one key per row"):
        solve_lp(cost, a, b, lo, hi, warm=WarmStart(), row_keys=list(range(9)))


def test_an_infeasible_program_is_reported_from_a_warm_start_too() -> None:
    rng = np.random.default_rng(8)
    cost, a, b, lo, hi = _program(rng, 20, 5)
    warm = WarmStart()
    assert solve_lp(cost, a, b, lo, hi, warm=warm, row_keys=list(range(20))) is not None
    # x_0 >= 0.8 and x_0 <= -0.8 together: no point at all (the solve is repeated cold first)
    rows = np.vstack([a, -np.eye(5)[:1], np.eye(5)[:1]])
    rhs = np.concatenate([b, [-0.8, -0.8]])
    assert solve_lp(cost, rows, rhs, lo, hi, warm=warm, row_keys=list(range(22))) is None
    assert warm.n_col == 5 and len(warm.row_status) == 20  # the last optimum's basis stays
