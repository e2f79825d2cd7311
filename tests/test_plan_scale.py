"""The machinery of the scalable optimizers: rows per sample, paired branches, the LP, the
banded interpolation solve, the coloured finite differences, and a long path certified."""

from __future__ import annotations

import numpy as np
import pytest

from planner.bspline import interpolation_matrix, solve_banded_rows
from planner.feasibility import unit_ratios
from planner.ik import ALL_BRANCHES
from planner.lp import solve_lp
from planner.optimize import (
    COLOR_SPACING,
    Evaluator,
    ga_fitness,
    optimize_exact,
    ratios_from_log,
    start_ratios,
)
from planner.plan import PlanOptions, _problem, plan
from planner.robot import UR5
from planner.scenario import load_scenario, parse_scenario
from planner.spans import span_unit_ratios
from tests.helpers import assert_every_sample_within_limits, scenario_toml


def _walk(n: int, seed: int) -> tuple[np.ndarray, int]:
    """Key poses (mm, rad) of a gentle joint walk of ``n`` poses and its UR5 branch index."""
    from planner.ik import ik_branch
    from planner.kinematics import forward_kinematics, tcp_pose_rotvec
    from planner.so3 import rotvec_continuous

    rng = np.random.default_rng(seed)
    q0 = np.array([0.3, -1.6, 1.5, -1.5, 1.4, 0.2])
    steps = rng.uniform(-0.12, 0.12, size=(n - 1, 6))
    q = np.vstack([q0, q0 + np.cumsum(steps, axis=0)])
    poses = tcp_pose_rotvec(UR5, q)
    for i in range(1, n):
        poses[i, 3:] = rotvec_continuous(poses[i, 3:], poses[i - 1, 3:])
    poses[:, :3] *= 1e3
    t = forward_kinematics(UR5, q0)
    branch = next(b.index for b in ALL_BRANCHES if np.max(np.abs(ik_branch(UR5, t, b) - q0)) < 1e-6)
    return poses, branch


def _walk_scenario(n: int, seed: int):  # type: ignore[no-untyped-def]
    poses, branch = _walk(n, seed)
    return parse_scenario(scenario_toml(poses, extra=f"ik_branch = {branch}"), source="walk")


@pytest.mark.parametrize("name", ["paper", "paper-smooth"])
@pytest.mark.parametrize("mode", ["exact", "hull"])
def test_row_maxima_are_the_whole_path_ratios(name: str, mode: str) -> None:
    scenario = load_scenario(name)
    problem = _problem(scenario)
    rng = np.random.default_rng(3)
    ratios = ratios_from_log(rng.uniform(-0.6, 0.6, size=(4, 4)))
    samples = problem.sample(ratios, 12, ALL_BRANCHES[:2])
    whole = unit_ratios(problem, samples, scenario.limits, mode)
    rows = span_unit_ratios(problem, samples, 12, scenario.limits, mode).maxima()
    assert set(rows) == set(whole.values)
    for constraint, value in whole.values.items():
        np.testing.assert_array_equal(rows[constraint], value)


def test_paired_evaluation_matches_the_branch_product() -> None:
    scenario = load_scenario("paper")
    problem = _problem(scenario)
    ratios = start_ratios(problem, scenario.limits)
    branches = list(ALL_BRANCHES[:2])
    product = problem.sample(ratios, 8, branches)
    pairs = [(b, i) for b in range(2) for i in range(ratios.shape[0])]
    paired = problem.sample(
        ratios[[i for _, i in pairs]], 8, [branches[b] for b, _ in pairs], paired=True
    )
    np.testing.assert_array_equal(np.nan_to_num(paired.q), np.nan_to_num(product.q))
    np.testing.assert_array_equal(np.nan_to_num(paired.q_dd), np.nan_to_num(product.q_dd))


def test_solve_lp_finds_the_vertex_of_a_known_program() -> None:
    # max x + y  s.t.  x + 2y <= 4, 3x + y <= 6, 0 <= x, y: optimum (1.6, 1.2)
    x = solve_lp(
        np.array([-1.0, -1.0]),
        np.array([[1.0, 2.0], [3.0, 1.0]]),
        np.array([4.0, 6.0]),
        np.zeros(2),
        np.full(2, np.inf),
    )
    assert x is not None
    np.testing.assert_allclose(x, [1.6, 1.2], atol=1e-9)
    # with an equality x = y: 3x <= 4 and 4x <= 6 -> x = y = 4/3
    x = solve_lp(
        np.array([-1.0, -1.0]),
        np.array([[1.0, 2.0], [3.0, 1.0]]),
        np.array([4.0, 6.0]),
        np.zeros(2),
        np.full(2, np.inf),
        np.array([[1.0, -1.0]]),
        np.array([0.0]),
    )
    assert x is not None
    np.testing.assert_allclose(x, [4.0 / 3.0, 4.0 / 3.0], atol=1e-9)
    # infeasible: x >= 1 and x <= 0
    assert (
        solve_lp(np.array([1.0]), np.array([[1.0]]), np.array([0.0]), np.ones(1), np.ones(1) * 2)
        is None
    )


@pytest.mark.parametrize("end_orders", [(1,), (1, 2)])
def test_banded_interpolation_solve_matches_the_dense_one(end_orders: tuple[int, ...]) -> None:
    rng = np.random.default_rng(5)
    n = 60
    key = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 3.0, size=n - 1))])
    key /= key[-1]
    extra = 1 if len(end_orders) == 2 else 0
    bp = key if not extra else np.sort(np.concatenate([key, [key[1] / 2, (key[-2] + 1) / 2]]))
    knots = np.concatenate([[0.0] * 3, bp, [1.0] * 3])
    a = interpolation_matrix(knots, 3, key, end_orders)
    rhs = rng.normal(size=(a.shape[0], 6))
    np.testing.assert_allclose(
        solve_banded_rows(a[None], rhs[None])[0], np.linalg.solve(a, rhs), atol=1e-9
    )


def test_coloured_differences_are_independent_of_the_path_length() -> None:
    """A search iteration evaluates COLOR_SPACING + 1 paths whatever the number of key poses."""
    counts = []
    for n in (12, 30):
        scenario = _walk_scenario(n, 1)
        problem = _problem(scenario)
        evaluate = Evaluator(problem, scenario.limits, "exact")
        starts = start_ratios(problem, scenario.limits)[:1]
        assert scenario.ik_branch is not None
        result = optimize_exact(evaluate, scenario.ik_branch, starts, max_iterations=2)
        assert np.isfinite(result.duration_s)
        counts.append(result.evaluations)
    # the start's rows (which give its least duration), their differences, then two accepted
    # iterations (a rejected trial costs its rows only)
    assert counts[0] == counts[1] == 1 + COLOR_SPACING + 2 * (COLOR_SPACING + 1)


def test_ga_fitness_evaluates_copies_once_with_the_same_verdicts() -> None:
    scenario = load_scenario("paper")
    problem = _problem(scenario)
    evaluate = Evaluator(problem, scenario.limits, "exact", per_span=8)
    rng = np.random.default_rng(2)
    pop = rng.uniform(0.3, 5.0, size=(6, 5))
    pop = np.vstack([pop, pop[:3]])  # three copies
    plain = Evaluator(problem, scenario.limits, "exact", per_span=8)
    total = pop.sum(axis=1)
    expected = plain(pop / total[:, None], [ALL_BRANCHES[4]]).min_duration() <= total
    known: dict[bytes, bool] = {}
    fitness, feasible = ga_fitness(evaluate, ALL_BRANCHES[4], pop, 50.0, known)
    np.testing.assert_array_equal(feasible, expected)
    np.testing.assert_allclose(fitness, total + 50.0 * ~expected)
    assert evaluate.evaluations == 6
    ga_fitness(evaluate, ALL_BRANCHES[4], pop[:4], 50.0, known)
    assert evaluate.evaluations == 6  # all known from the generation before


def test_a_60_pose_path_plans_and_every_sample_is_within_the_limits() -> None:
    scenario = _walk_scenario(60, 7)
    result = plan(scenario, PlanOptions())
    assert result.feasible
    assert_every_sample_within_limits(result.trajectory, scenario)
    key_times = result.key_times_s
    assert key_times.size == 60 and np.all(np.diff(key_times) > 0)
