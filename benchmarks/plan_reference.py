"""Record the planner's durations as a reference for later optimizers to be held against.

For every bundled scenario and optimizer (exact, ga with seed 0, smooth) and for a seeded set
of held-out random reachable UR5 scenarios (6-24 key poses, exact optimizer) this plans
in-process with :func:`planner.plan.plan` and writes, per run, T (the duration on the control
grid, s), the least feasible duration of the chosen ratios on the certification grid (s), the
intervals (s), the evaluations and the wall time. The held-out scenarios are stored with their
key poses, so a reader needs nothing but the file.

``tests/test_plan_reference.py`` checks a fast subset of it against the current planner.

Run from the repository root:
``PYTHONPATH=. python benchmarks/plan_reference.py [--out benchmarks/plan_reference.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.scaling_scenarios import random_walk_poses, scenario_text
from planner.plan import PlanOptions, plan
from planner.scenario import Scenario, bundled_scenarios, load_scenario, parse_scenario

#: Held-out random scenarios: (key poses, seed). Never used to tune an optimizer.
HELD_OUT: tuple[tuple[int, int], ...] = tuple((6 + 2 * (i % 10), 9000 + i) for i in range(20))
OPTIMIZERS = ("exact", "ga", "smooth")
DEFAULT_OUT = Path(__file__).with_name("plan_reference.json")


def _run(scenario: Scenario, optimizer: str) -> dict[str, Any]:
    t0 = time.perf_counter()
    try:
        r = plan(scenario, PlanOptions(optimizer=optimizer))
    except Exception as exc:  # noqa: BLE001 - recorded as the reference outcome
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {
        "T_s": r.total_time_s,
        "least_feasible_time_s": r.least_feasible_time_s,
        "intervals_s": [float(v) for v in r.intervals_s],
        "feasible": r.feasible,
        "ik_branch": r.branch.index,
        "evaluations": r.evaluations,
        "wall_s": round(time.perf_counter() - t0, 3),
    }


def main(argv: list[str] | None = None) -> int:
    """Plan everything and write the reference JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    out: dict[str, Any] = {
        "produced_by": "python benchmarks/plan_reference.py (in-process planner.plan.plan)",
        "commit": commit,
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "load_average": os.getloadavg()[0],
        "bundled": {},
        "held_out": [],
    }
    for name in bundled_scenarios():
        scen = load_scenario(name)
        out["bundled"][name] = {}
        for optimizer in OPTIMIZERS:
            out["bundled"][name][optimizer] = _run(scen, optimizer)
            print(name, optimizer, out["bundled"][name][optimizer], file=sys.stderr)
    for n, seed in HELD_OUT:
        poses, branch = random_walk_poses(n, seed)
        label = f"random-{n}-{seed}"
        scen = parse_scenario(scenario_text(poses, branch, label), source=label)
        entry = {
            "name": label,
            "key_poses": n,
            "seed": seed,
            "ik_branch": branch,
            "poses_mm_rotvec": poses.tolist(),
            "exact": _run(scen, "exact"),
        }
        print(label, entry["exact"], file=sys.stderr)
        out["held_out"].append(entry)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
