"""The GA's forked joint-stage workers (issue 13): the same verdicts and the same GA to the
last bit with and without them, the number of processes and how to turn them off."""

from __future__ import annotations

import numpy as np
import pytest

from planner import ga_workers
from planner.errors import PlannerError
from planner.ga_workers import ENV_WORKERS, ForkedShares, available_cores, process_count
from planner.ik import ALL_BRANCHES
from planner.optimize import (
    Evaluator,
    GeneticSettings,
    _joint_stage,
    ga_verdicts,
    optimize_ga,
    start_ratios,
)
from planner.path import problem_for_scenario
from planner.scenario import load_scenario


def _paper() -> tuple[Evaluator, object]:
    sc = load_scenario("paper")
    problem = problem_for_scenario(sc)
    evaluate = Evaluator(problem, sc.limits, "exact", sc.start_configuration_rad, per_span=8)
    screen = evaluate(start_ratios(problem, sc.limits), ALL_BRANCHES).min_duration()
    return evaluate, ALL_BRANCHES[int(np.argmin(screen.reshape(8, -1).min(axis=1)))]


def test_shared_verdicts_are_the_single_process_ones() -> None:
    """Populations of 9 to 40 around their least durations (some too short, some invalid):
    the verdicts with a forked worker taking a share are the one process's."""
    evaluate, branch = _paper()
    problem, sc = evaluate.problem, load_scenario("paper")
    rng = np.random.default_rng(31)
    n_int = sc.key_poses.shape[0] - 1
    stage = lambda *a: _joint_stage(problem, sc.limits, branch, evaluate.q_reference, *a)  # noqa: E731
    with ForkedShares(stage, 2) as shares:
        assert shares.processes == 2
        for size in (9, 33, 40):
            pop = rng.uniform(0.4, 4.0, size=(size, n_int))
            alone = ga_verdicts(evaluate, branch, pop)
            shared = ga_verdicts(evaluate, branch, pop, shares)
            assert np.array_equal(alone, shared)
            assert 0 < alone.sum() < size
        # the durations themselves, bit for bit, in shares of any size
        knots, ctrl, bp = problem.spline(pop / pop.sum(axis=1, keepdims=True))
        from planner.path import sample_parameters

        u = sample_parameters(bp, 8)
        d = problem.pose_derivatives(knots, ctrl, u)
        assert np.array_equal(stage(u, *d), shares(u, *d), equal_nan=True)


def test_a_worker_error_reaches_the_parent() -> None:
    def fail(x: np.ndarray) -> np.ndarray:
        if x[0, 0] >= 10:  # the worker's share: rows 10-19
            raise ValueError("bad share")
        return x[:, 0]

    with ForkedShares(fail, 2) as shares:
        with pytest.raises(ValueError, match="bad share"):
            shares(np.arange(60.0).reshape(20, 3) // 3)
        assert np.array_equal(shares(np.zeros((20, 3))), np.zeros(20))  # still serving


def test_the_ga_is_the_same_with_and_without_workers() -> None:
    """The seeded GA (40 individuals, 25 generations): ratios, duration, history and
    evaluation count to the last bit with 1 and with 2 processes."""
    if available_cores() < 2:
        pytest.skip("one core: the GA never forks a worker here")
    results = []
    for workers in (1, 2):
        evaluate, branch = _paper()
        settings = GeneticSettings(generations=25, interval_bounds_s=(0.3, 3.0), workers=workers)
        results.append(optimize_ga(evaluate, branch, 5, 0, settings))
    a, b = results
    assert np.array_equal(a.ratios, b.ratios)
    assert a.duration_s == b.duration_s and a.history_s == b.history_s
    assert a.evaluations == b.evaluations


def test_process_count(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ENV_WORKERS, raising=False)
    monkeypatch.setattr(ga_workers, "available_cores", lambda: 2)
    assert process_count() == 1  # off by default
    assert process_count(1) == 1
    assert process_count(2) == 2
    assert process_count(8) == 2  # at most MAX_PROCESSES
    monkeypatch.setenv(ENV_WORKERS, "2")
    assert process_count() == 2
    assert process_count(1) == 1  # the settings win over the environment
    monkeypatch.setenv(ENV_WORKERS, "two")
    with pytest.raises(PlannerError, match="URTRAJ_GA_WORKERS='two'"):
        process_count()
    monkeypatch.setenv(ENV_WORKERS, "0")
    with pytest.raises(PlannerError, match="expected a number of processes >= 1"):
        process_count()
    monkeypatch.setenv(ENV_WORKERS, "2")
    monkeypatch.setattr(ga_workers, "available_cores", lambda: 1)  # one core: no fork
    assert process_count() == 1 and process_count(2) == 1
