"""Benchmark figures of the planner, printed (never asserted): the library of ``urtraj bench``."""

from __future__ import annotations

import time


def bench_plan(repeat: int = 20) -> dict[str, float]:
    """Planner figures for the paper scenario (and paper-smooth); returns them and prints a
    table. ``benchmarks/plan_compare.py`` adds the TOPP-RA bound."""
    import numpy as np

    from planner.ik import Branch
    from planner.optimize import Evaluator, start_ratios
    from planner.path import problem_for_scenario
    from planner.plan import PlanOptions, plan
    from planner.scenario import load_scenario

    scen = load_scenario("paper")
    problem = problem_for_scenario(scen)
    ev = Evaluator(problem, scen.limits, "exact")
    ratios = start_ratios(problem, scen.limits)[:1]
    branch = Branch.from_index(4)
    ev(ratios, [branch])
    t0 = time.perf_counter()
    for _ in range(repeat):
        ev(ratios, [branch])
    one = (time.perf_counter() - t0) / repeat
    all8 = [Branch.from_index(i) for i in range(8)]
    t0 = time.perf_counter()
    for _ in range(repeat):
        ev(ratios, all8)
    eight = (time.perf_counter() - t0) / repeat
    gen = np.repeat(ratios, 40, axis=0)
    t0 = time.perf_counter()
    ev(gen, [branch])
    generation = time.perf_counter() - t0
    rows: dict[str, float] = {
        "exact evaluation, 1 branch, ms": one * 1e3,
        "exact evaluation, 8 branches, ms": eight * 1e3,
        "GA generation (40 individuals), ms": generation * 1e3,
    }
    smooth_scen = load_scenario("paper-smooth")
    for label, sc, opts in (
        ("exact", scen, PlanOptions()),
        ("hull", scen, PlanOptions(feasibility="hull")),
        ("ga seed 1", scen, PlanOptions(optimizer="ga", seed=1)),
        ("smooth", scen, PlanOptions(optimizer="smooth")),
        ("smooth paper-smooth (jerk)", smooth_scen, PlanOptions(optimizer="smooth")),
    ):
        t0 = time.perf_counter()
        r = plan(sc, opts)
        rows[f"{label}: wall time, s"] = time.perf_counter() - t0
        rows[f"{label}: T, s"] = r.total_time_s
        rows[f"{label}: evaluations"] = float(r.evaluations)
        if r.max_joint_jerk_rad_s3 is not None:
            rows[f"{label}: max joint jerk, rad/s^3"] = float(np.max(r.max_joint_jerk_rad_s3))
    rows.update(bench_collision())
    width = max(len(k) for k in rows)
    for k, v in rows.items():
        print(f"{k:<{width}}  {v:12.4f}")
    return rows


def bench_collision(configurations: int = 20_000) -> dict[str, float]:
    """Collision figures: pair distances per second on random configurations of the UR5 in
    paper-cell's world (with and without the broad phase), the mock's per-tick contact check,
    and the plan of paper-cell (avoidance and certificate included)."""
    import numpy as np

    from planner.collision import CollisionModel
    from planner.plan import plan
    from planner.scenario import load_scenario

    cell = load_scenario("paper-cell")
    if cell.world is None:  # pragma: no cover - the bundled scenario has a world
        raise RuntimeError("paper-cell has no collision world")
    model = CollisionModel(cell.world, cell.robot)
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, size=(configurations, 6))
    rows: dict[str, float] = {}
    for label, cull in (("broad phase", True), ("every pair exact", False)):
        t0 = time.perf_counter()
        model.distances(q, cull=cull)
        dt = time.perf_counter() - t0
        rows[f"collision: pair distances per s ({label}, {model.n_pairs} pairs)"] = (
            configurations * model.n_pairs / dt
        )
    t0 = time.perf_counter()
    for row in q[:500]:
        model.contact(row)
    rows["collision: mock contact check per tick, ms"] = (time.perf_counter() - t0) / 500 * 1e3
    t0 = time.perf_counter()
    r = plan(cell)
    rows["paper-cell: wall time, s"] = time.perf_counter() - t0
    rows["paper-cell: T, s"] = r.total_time_s
    rows["paper-cell: colliding plan's T, s"] = r.colliding_time_s
    rows["paper-cell: same spline without obstacles, T, s"] = r.obstacle_free_time_s
    if r.collision is not None:
        rows["paper-cell: min distance, mm"] = r.collision.min_distance_m * 1e3
    return rows
