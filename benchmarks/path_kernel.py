"""Per-sample cost of the path kernel: microseconds per sample per IK branch (issue 13).

Three workloads on the bundled ``paper`` scenario (UR5, rotvec, cubic), each the best of
``--repeat`` runs of one batched call, in-process (no start-up):

* ``ga``: one GA generation, ``--population`` random interval vectors in one branch (each
  scaled to 0.97-1.1 times its least duration, mostly feasible as in a converging GA), 8
  search samples per span, :meth:`PathProblem.sample` + :func:`unit_ratios` (what the GA's fitness
  costs today without its staged verdict), and :func:`planner.optimize.ga_verdicts` (the
  staged verdict the GA uses);
* ``exact``: one SLP iteration of the exact optimizer, ``--vectors`` ratio vectors in each of
  the 4 IK branches it searches in lockstep, 12 samples per span, the per-row ratios
  (:meth:`Evaluator.spans`);
* ``sample``: :meth:`PathProblem.sample` alone for the ``exact`` batch.

Prints one line per workload: samples per call, CPU milliseconds per call and microseconds
per sample per branch (the best of the runs; process CPU time, steadier than the wall clock on
a shared machine; single-threaded numpy assumed). Timings depend on the machine's load:
state ``uptime`` with them.

Run from the repository root: ``PYTHONPATH=. python benchmarks/path_kernel.py [--repeat 20]``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

import numpy as np

from planner.feasibility import unit_ratios
from planner.ik import ALL_BRANCHES
from planner.optimize import Evaluator
from planner.path import problem_for_scenario, sample_parameters
from planner.scenario import load_scenario


def best_time(call: Callable[[], object], repeat: int) -> float:
    """Best CPU time of the process over ``repeat`` calls, seconds (one warm-up call first):
    on a shared machine the process's own CPU time is steadier than the wall clock."""
    call()
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        call()
        best = min(best, time.process_time() - t0)
    return float(best)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="runs per workload (best kept)")
    parser.add_argument("--population", type=int, default=32, help="GA individuals per call")
    parser.add_argument("--vectors", type=int, default=8, help="exact: ratio vectors per branch")
    args = parser.parse_args()
    scenario = load_scenario("paper")
    problem = problem_for_scenario(scenario)
    limits = scenario.limits
    q_ref = scenario.start_configuration_rad
    rng = np.random.default_rng(1)
    n_int = scenario.key_poses.shape[0] - 1
    branch = ALL_BRANCHES[6]  # shoulder- wrist- elbow+ ... any branch the paper reaches
    ratios = rng.uniform(0.8, 2.5, size=(args.population, n_int))
    ratios /= ratios.sum(axis=1, keepdims=True)
    branches = [b for b in ALL_BRANCHES if b.shoulder < 0]  # the paper's four valid branches
    vecs = rng.uniform(0.8, 2.5, size=(args.vectors, n_int))
    vecs /= vecs.sum(axis=1, keepdims=True)
    ga_eval = Evaluator(problem, limits, "exact", q_ref, per_span=8)
    exact_eval = Evaluator(problem, limits, "exact", q_ref)
    # a GA-like population: each vector's least duration times 0.97-1.1 (mostly feasible)
    least = ga_eval(ratios, [branch]).min_duration()
    least = np.where(np.isfinite(least), least, 10.0)
    pop = ratios * (least * rng.uniform(0.97, 1.1, size=least.shape))[:, None]

    def ga_full() -> object:
        return unit_ratios(problem, problem.sample(ratios, 8, [branch], q_ref), limits)

    rows: list[tuple[str, int, int, Callable[[], object]]] = []
    knots, _, bp = problem.knots_and_keys(ratios)
    per_path = sample_parameters(bp, 8).shape[1]
    rows.append(("ga: sample + unit_ratios", args.population * per_path, 1, ga_full))
    try:
        from planner.optimize import ga_verdicts  # the staged verdict (absent before issue 13)

        def ga_staged() -> object:
            return ga_verdicts(ga_eval, branch, pop)

        rows.append(("ga: staged verdicts", args.population * per_path, 1, ga_staged))
    except ImportError:
        pass
    _, _, bp = problem.knots_and_keys(vecs)
    per_path = sample_parameters(bp, 12).shape[1]
    n_exact = args.vectors * per_path * len(branches)
    rows.append(("exact: spans (4 branches)", n_exact, len(branches),
                 lambda: exact_eval.spans(vecs, branches)))  # fmt: skip
    rows.append(("sample (4 branches)", n_exact, len(branches),
                 lambda: problem.sample(vecs, 12, branches, q_ref)))  # fmt: skip
    print(f"load average {os.getloadavg()[0]:.2f}; best of {args.repeat}")
    print(f"{'workload':28s} {'samples':>8s} {'ms/call':>8s} {'us/sample/branch':>17s}")
    for name, n_samples, _n_branches, call in rows:
        t = best_time(call, args.repeat)
        print(f"{name:28s} {n_samples:8d} {t * 1e3:8.2f} {t / n_samples * 1e6:17.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
