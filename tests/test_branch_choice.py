"""The exact optimizer's IK branches: searches that cannot differ are run once, and ties
between equally fast branches go to a documented order, not to rounding (issue 13)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from planner.ik import ALL_BRANCHES, ik_branch
from planner.kinematics import frame_chain
from planner.optimize import (
    TIE_S,
    Evaluator,
    OptimizationResult,
    best_result,
    optimize_exact_branches,
    start_ratios,
)
from planner.plan import _problem, branch_preference, plan
from planner.scenario import load_scenario
from planner.so3 import pose_rotvec_to_matrix

#: The paper's shoulder- branches: their rows above the LP's floor are Cartesian (the same
#: for every branch) at the start, except for the first (index 4), whose joint rows enter.
SHOULDER_MINUS = [ALL_BRANCHES[i] for i in (4, 5, 6, 7)]


def _result(duration_s: float, index: int) -> OptimizationResult:
    return OptimizationResult(np.full(5, 0.2), duration_s, ALL_BRANCHES[index], 0)


def test_ties_go_to_the_first_in_order_and_real_gains_to_the_shortest() -> None:
    tie = [_result(7.0 + 0.4 * TIE_S, 5), _result(7.0, 6), _result(7.0 + 0.9 * TIE_S, 7)]
    assert best_result(tie).branch.index == 5
    assert best_result(tie[::-1]).branch.index == 7
    apart = [_result(7.0 + 2 * TIE_S, 5), _result(7.0, 6)]
    assert best_result(apart).branch.index == 6
    assert best_result([_result(np.inf, 1), _result(9.0, 2)]).branch.index == 2


def test_searches_with_the_same_rows_run_once_and_each_result_is_its_own_branch() -> None:
    scenario = load_scenario("paper")
    problem = _problem(scenario)
    starts = np.repeat(start_ratios(problem, scenario.limits)[1:2], 4, axis=0)
    merged_eval = Evaluator(problem, scenario.limits, "exact")
    merged = optimize_exact_branches(merged_eval, SHOULDER_MINUS, starts, max_iterations=6)
    apart_eval = Evaluator(problem, scenario.limits, "exact")
    apart = optimize_exact_branches(
        apart_eval, SHOULDER_MINUS, starts, max_iterations=6, merge=False
    )
    # indices 5, 6, 7 follow one search: fewer evaluations, the same durations
    assert merged_eval.evaluations < 0.75 * apart_eval.evaluations
    for m, a in zip(merged, apart, strict=True):
        assert m.branch == a.branch
        assert abs(m.duration_s - a.duration_s) <= 1e-6 * a.duration_s
    for r in merged[2:]:
        np.testing.assert_array_equal(r.ratios, merged[1].ratios)
    # every duration is its own branch's least duration at its ratios (checked afresh)
    check = Evaluator(problem, scenario.limits, "exact")
    for r in merged:
        t = float(check(r.ratios[None, :], [r.branch]).min_duration()[0])
        assert abs(t - r.duration_s) <= 1e-9 * t
    # the tie goes to the order given, whatever the rounding of each branch's duration
    assert best_result(merged).branch == SHOULDER_MINUS[0]
    reverse = optimize_exact_branches(
        Evaluator(problem, scenario.limits, "exact"), SHOULDER_MINUS[::-1], starts, 6
    )
    assert best_result(reverse).branch == SHOULDER_MINUS[-1]


def test_branch_preference_is_the_highest_elbow_or_nearest_the_start_configuration() -> None:
    scenario = load_scenario("paper")
    branches = [ALL_BRANCHES[i] for i in (7, 2, 5, 0)]
    order = branch_preference(scenario, branches)
    # the elbow (origin of DH frame 2) from the frame chain, an independent path to it
    first_pose = pose_rotvec_to_matrix(scenario.key_poses[0])
    heights = [frame_chain(scenario.robot, ik_branch(scenario.robot, first_pose, b))[2, 2, 3]
               for b in order]  # fmt: skip
    assert all(a >= b - 1e-3 for a, b in zip(heights, heights[1:], strict=False)), heights
    # the paper's first pose: branches 0 and 7 put the elbow 484 mm up, 2 and 5 456 mm; the
    # equal heights go in the table's order
    assert [b.index for b in order] == [0, 7, 2, 5]
    first = pose_rotvec_to_matrix(scenario.key_poses[0])
    q = {b.index: ik_branch(scenario.robot, first, b) for b in ALL_BRANCHES}
    start = q[5] + 1e-4
    order = branch_preference(replace(scenario, start_configuration_rad=start), branches)
    assert order[0].index == 5
    gaps = [np.max(np.abs((q[b.index] - start + np.pi) % (2 * np.pi) - np.pi)) for b in order]
    assert gaps == sorted(gaps)


def test_the_paper_plans_in_the_first_of_its_tied_branches_every_time() -> None:
    scenario = load_scenario("paper")
    first, second = plan(scenario), plan(scenario)
    assert first.branch == second.branch
    assert first.total_time_s == second.total_time_s
    # planned alone, no branch preferred to the chosen one gets within TIE_S of it, and none
    # after it is faster by a millisecond (the optimizer's own convergence)
    order = branch_preference(scenario, list(ALL_BRANCHES))
    chosen = order.index(first.branch)
    for rank, b in enumerate(order):
        alone = plan(replace(scenario, ik_branch=b)).least_feasible_time_s
        if rank < chosen:
            assert alone > first.least_feasible_time_s + TIE_S, b
        else:
            assert alone >= first.least_feasible_time_s - 1e-3, b


def test_a_follower_whose_rows_part_is_searched_on_its_own(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Merged wrongly at the start (a shoulder+ branch behind a shoulder- one: their rows
    differ), the follower is found apart at the lead's result and searched on its own."""
    import planner.optimize as optimize

    scenario = load_scenario("paper")
    problem = _problem(scenario)
    branches = [ALL_BRANCHES[5], ALL_BRANCHES[1]]
    starts = np.repeat(start_ratios(problem, scenario.limits)[1:2], 2, axis=0)
    real = optimize._same_searches
    calls = []

    def merge_all_at_first(*args):  # type: ignore[no-untyped-def]
        calls.append(args)
        if len(calls) == 1:
            return {args[-1][0]: list(args[-1])}
        return real(*args)

    monkeypatch.setattr(optimize, "_same_searches", merge_all_at_first)
    merged = optimize_exact_branches(
        Evaluator(problem, scenario.limits, "exact"), branches, starts, max_iterations=8
    )
    monkeypatch.setattr(optimize, "_same_searches", real)
    alone = optimize_exact_branches(
        Evaluator(problem, scenario.limits, "exact"), branches[1:], starts[1:], max_iterations=8
    )[0]
    check = Evaluator(problem, scenario.limits, "exact")
    for r in merged:
        t = float(check(r.ratios[None, :], [r.branch]).min_duration()[0])
        assert abs(t - r.duration_s) <= 1e-9 * t
    follower = merged[1]
    at_lead = float(check(merged[0].ratios[None, :], [follower.branch]).min_duration()[0])
    assert follower.duration_s < at_lead  # its own search went on from the lead's result
    assert follower.duration_s <= alone.duration_s * 1.005


def test_the_ga_and_given_intervals_take_the_preferred_of_the_tied_branches() -> None:
    """The GA searches one branch and given intervals are checked in one: the least screened
    duration's, ties going to branch_preference's order like the exact optimizer's."""
    from planner.optimize import GeneticSettings
    from planner.options import PlanOptions

    scenario = load_scenario("paper")
    exact = plan(scenario).branch
    ga = plan(scenario, PlanOptions(optimizer="ga", ga=GeneticSettings(generations=3))).branch
    given = plan(scenario, PlanOptions(intervals_s=(2.7, 1.1, 1.2, 1.5, 1.7))).branch
    assert ga == given == exact == ALL_BRANCHES[7]
