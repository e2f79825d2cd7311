"""The exact optimizer's cheaper steps give the search it gave before (issue 13, exact part):
trials evaluated together with their forward differences, the starts' rows taken from the
screen, small LPs without HiGHS's presolve, searches that cannot catch up stopped early, and
the IK branches of the first key pose solved in one call."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import planner.optimize as optimize
from planner.feasibility import UnitRatios
from planner.ik import ALL_BRANCHES, Branch, ik_branch
from planner.optimize import (
    Evaluator,
    OptimizationResult,
    best_result,
    optimize_exact_branches,
    start_ratios,
)
from planner.plan import (
    BRANCH_ITERATIONS,
    BRANCH_PRUNE_AFTER,
    ELBOW_HEIGHT_TIE_M,
    POLISH_ITERATIONS,
    _first_pose_solutions,
    _problem,
    branch_preference,
    candidate_branches,
)
from planner.safety import elbow_position_velocity
from planner.scenario import Scenario, bundled_scenarios, load_scenario
from planner.so3 import pose_rotvec_to_matrix


def _paper_search(
    scenario: Scenario, *, start_rows: bool = False
) -> tuple[list[OptimizationResult], Evaluator, int]:
    """The search plan() runs for ``scenario``: every branch from its best start, the branch
    iterations, pruning and polish of planner.plan; returns the results, the evaluator and
    the number of path-evaluation calls it made."""
    problem = _problem(scenario)
    evaluate = Evaluator(problem, scenario.limits, "exact", scenario.start_configuration_rad)
    branches = branch_preference(scenario, candidate_branches(scenario))
    starts = start_ratios(problem, scenario.limits)
    screen = evaluate(starts, branches)
    best_start = np.argmin(screen.min_duration().reshape(len(branches), -1), axis=1)
    firsts = starts[best_start]
    rows = None
    if start_rows:
        rows = evaluate.spans(firsts, branches, paired=True)
    calls = []
    spans = evaluate.spans

    def counted(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        return spans(*args, **kwargs)

    evaluate.spans = counted  # type: ignore[method-assign]
    results = optimize_exact_branches(
        evaluate, branches, firsts, max_iterations=BRANCH_ITERATIONS + POLISH_ITERATIONS,
        prune_after=BRANCH_PRUNE_AFTER, keep_best_after=BRANCH_ITERATIONS, start_rows=rows,
    )  # fmt: skip
    return results, evaluate, len(calls)


def _same_results(a: list[OptimizationResult], b: list[OptimizationResult]) -> None:
    for x, y in zip(a, b, strict=True):
        assert x.branch == y.branch
        np.testing.assert_array_equal(x.ratios, y.ratios)
        assert x.duration_s == y.duration_s
        assert x.history_s == y.history_s


@pytest.mark.parametrize("name", ["paper", "paper-tool"])
def test_trials_evaluated_with_their_differences_search_as_when_apart(
    monkeypatch: pytest.MonkeyPatch, name: str
) -> None:
    """A path's rows do not depend on the batch it is evaluated in: the same search to the
    last bit, in fewer calls (a rejected trial's differences are the only extra paths)."""
    scenario = load_scenario(name)
    together, eval_together, calls_together = _paper_search(scenario)
    monkeypatch.setattr(optimize, "SPECULATE_SAMPLES", 0)
    apart, eval_apart, calls_apart = _paper_search(scenario)
    _same_results(together, apart)
    assert calls_together < calls_apart
    assert eval_together.evaluations >= eval_apart.evaluations


def test_the_starts_rows_from_the_screen_give_the_same_search() -> None:
    """Rows handed in (the screen's, plan() takes them from its span evaluation) or computed
    at the start ratios by the search itself: the same search, one call fewer."""
    scenario = load_scenario("paper")
    own, _, own_calls = _paper_search(scenario)
    given, _, given_calls = _paper_search(scenario, start_rows=True)
    assert given_calls == own_calls - 1
    for a, b in zip(own, given, strict=True):
        assert a.branch == b.branch
        assert abs(a.duration_s - b.duration_s) <= 1e-9 * a.duration_s
        np.testing.assert_allclose(a.ratios, b.ratios, rtol=1e-6)


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_the_span_screen_is_the_whole_path_evaluation(name: str) -> None:
    """plan() screens the starts with the span rows' maxima: exactly the whole-path ratios
    (jerk and safety rows included), validity and least durations of unit_ratios."""
    scenario = load_scenario(name)
    problem = _problem(scenario)
    evaluate = Evaluator(problem, scenario.limits, "exact", scenario.start_configuration_rad)
    branches = list(ALL_BRANCHES)
    starts = start_ratios(problem, scenario.limits)
    whole = evaluate(starts, branches)
    rows = evaluate.spans(starts, branches)
    screen = UnitRatios(rows.maxima(), {}, rows.valid)
    assert set(screen.values) == set(whole.values)
    for k, v in whole.values.items():
        np.testing.assert_array_equal(screen.values[k], v)
    np.testing.assert_array_equal(screen.valid, whole.valid)
    np.testing.assert_array_equal(screen.min_duration(), whole.min_duration())


def test_small_lps_without_presolve_search_as_with_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """HiGHS's presolve changes how an LP is solved, not its optimum: the paper's search ends
    at the same durations (to rounding) with it on every LP and on none."""
    scenario = load_scenario("paper")
    monkeypatch.setattr(optimize, "PRESOLVE_ROWS", 0)
    on, _, _ = _paper_search(scenario)
    monkeypatch.setattr(optimize, "PRESOLVE_ROWS", 10**9)
    off, _, _ = _paper_search(scenario)
    for a, b in zip(on, off, strict=True):
        assert abs(a.duration_s - b.duration_s) <= 1e-9 * a.duration_s


@pytest.mark.parametrize("name", ["paper", "paper-tool", "paper-smooth"])
def test_searches_that_cannot_catch_up_stop_and_the_best_is_the_same(
    monkeypatch: pytest.MonkeyPatch, name: str
) -> None:
    """A branch search stopped because its LP's predictions cannot close its gap to the best
    before only the best goes on: the same best branch, ratios and duration as when every
    search runs its branch iterations, for fewer evaluations (or as many)."""
    scenario = load_scenario(name)
    early, eval_early, _ = _paper_search(scenario)
    monkeypatch.setattr(optimize, "CATCH_UP", math.inf)
    full, eval_full, _ = _paper_search(scenario)
    a, b = best_result(early), best_result(full)
    assert a.branch == b.branch
    np.testing.assert_array_equal(a.ratios, b.ratios)
    assert a.duration_s == b.duration_s
    assert eval_early.evaluations <= eval_full.evaluations
    for x, y in zip(early, full, strict=True):  # stopped ones end where they stopped: slower
        assert x.duration_s >= y.duration_s - 1e-12 * y.duration_s
        assert len(x.history_s) <= len(y.history_s)
    if name == "paper":  # the shoulder+ searches (7.84 s) stop behind the best (7.778 s)
        assert eval_early.evaluations < eval_full.evaluations


def _preference_one_by_one(scenario: Scenario, branches: list[Branch]) -> list[Branch]:
    """branch_preference's documented order, each branch's IK solved on its own."""
    first = pose_rotvec_to_matrix(scenario.key_poses[0])
    robot, start = scenario.robot, scenario.start_configuration_rad

    def key(b: Branch) -> float:
        q = ik_branch(robot, first, b)
        if not np.all(np.isfinite(q)):
            return math.inf
        if start is not None:
            return float(np.max(np.abs((q - start + np.pi) % (2 * np.pi) - np.pi)))
        elbow, _ = elbow_position_velocity(robot.d, robot.a, robot.alpha, robot.theta_offset,
                                           q, np.zeros(6))  # fmt: skip
        return -round(float(elbow[2]) / ELBOW_HEIGHT_TIE_M)

    return sorted(sorted(branches, key=lambda b: b.index), key=key)


def test_the_first_pose_in_every_branch_in_one_call_is_each_branch_alone() -> None:
    """The vectorized IK of the first key pose equals each branch's own IK, to the bit, and
    the preference and the branches matching a start configuration are those of the
    one-by-one formulation, on the bundled scenarios and on seeded random first poses (some
    unreachable in some branches), with and without a start configuration."""
    rng = np.random.default_rng(13)
    scenarios = [load_scenario(n) for n in sorted(bundled_scenarios())]
    paper = load_scenario("paper")
    for _ in range(40):
        pose = paper.key_poses[0].copy()
        pose[:3] += rng.normal(scale=0.3, size=3)
        pose[3:] = rng.normal(size=3)
        scenarios.append(replace(paper, key_poses=np.vstack([pose, paper.key_poses[1:]])))
    reached = 0
    for scenario in scenarios:
        first = pose_rotvec_to_matrix(scenario.key_poses[0])
        q = _first_pose_solutions(scenario, list(ALL_BRANCHES))
        one = np.array([ik_branch(scenario.robot, first, b) for b in ALL_BRANCHES])
        np.testing.assert_array_equal(q, one)
        subset = [ALL_BRANCHES[i] for i in (6, 1, 3, 0, 5)]
        assert branch_preference(scenario, subset) == _preference_one_by_one(scenario, subset)
        finite = [i for i in range(8) if np.all(np.isfinite(one[i]))]
        reached += len(finite)
        if finite:
            start = one[finite[-1]] + 1e-4
            near = replace(scenario, start_configuration_rad=start, ik_branch=None)
            got = branch_preference(near, list(ALL_BRANCHES))
            assert got == _preference_one_by_one(near, list(ALL_BRANCHES))
            matching = [b for b in ALL_BRANCHES if np.all(np.isfinite(one[b.index]))
                        and np.max(np.abs((one[b.index] - start + np.pi) % (2 * np.pi) - np.pi))
                        < 1e-3]  # fmt: skip
            assert candidate_branches(near) == matching
    assert 0 < reached < 8 * len(scenarios)  # reachable and unreachable branches both seen
