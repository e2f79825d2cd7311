"""Planning at scale: process wall time and evaluations of ``urtraj plan`` against key poses.

For seeded random reachable UR5 scenarios (``benchmarks/scaling_scenarios.py``: a joint walk,
the paper's limits, the IK branch fixed) of 6, 12, 24, 48, 96 and 200 key poses, and for the
bundled scenarios (``paper`` exact and GA, ``paper-tool`` exact, ``paper-smooth`` exact and
smooth), every row runs ``python -m urtraj.cli plan FILE --optimizer OPT --quiet --summary S``
as a whole process (start-up included) ``--repeat`` times and reports the median process wall
time, the in-process planning time and the evaluations from the summary, and T.

Before timing, the packages of the checkout are compiled to bytecode (``compileall``), as an
installed package has them: with ``PYTHONDONTWRITEBYTECODE`` set, or in a read-only tree,
every process would otherwise compile the project's sources again (about 0.1 s of each
start-up). ``--no-compile`` times the tree as it is.

``--root DIR`` runs another checkout of the project (e.g. an export of an older commit) with
the same Python, for a before/after table. The acceptance figures of issue 13 are printed at
the end (time(48)/time(6), 200 poses, paper exact, paper GA, paper-smooth smooth); nothing is
asserted, ``--check`` makes the exit status 1 when one of them is missed.

Run from the repository root:
``PYTHONPATH=. python benchmarks/plan_scaling.py [--sizes 6 12 24 48 96 200] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import compileall
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.scaling_scenarios import random_walk_poses, scenario_text

SIZES = (6, 12, 24, 48, 96, 200)
#: Seed of the random scenario of ``n`` key poses (disjoint from the held-out reference set).
SEED_OFFSET = 100
BUNDLED: tuple[tuple[str, str], ...] = (
    ("paper", "exact"),
    ("paper", "ga"),
    ("paper-tool", "exact"),
    ("paper-smooth", "exact"),
    ("paper-smooth", "smooth"),
)
ROOT = Path(__file__).resolve().parents[1]
#: The project's packages (pyproject.toml), compiled before timing.
PACKAGES = ("planner", "urscript", "drivers", "mocks", "urtraj")


def compile_packages(root: Path) -> list[str]:
    """Compile the packages under ``root`` to bytecode (``__pycache__``, as ``pip install``
    does); returns the names of those that compiled cleanly."""
    done = []
    for name in PACKAGES:
        if (root / name).is_dir() and compileall.compile_dir(root / name, quiet=1):
            done.append(name)
    return done


def run_plan(
    root: Path, scenario: str, optimizer: str, workdir: Path, timeout_s: float
) -> dict[str, Any]:
    """One ``urtraj plan`` process: its wall time (s) and summary, or why it failed."""
    summary = workdir / "summary.json"
    summary.unlink(missing_ok=True)
    env = {**os.environ, "PYTHONPATH": str(root)}
    cmd = [sys.executable, "-m", "urtraj.cli", "plan", scenario, "--optimizer", optimizer]
    cmd += ["--quiet", "--summary", str(summary)]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            cmd, env=env, cwd=workdir, capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout_s:g} s"}
    wall = time.perf_counter() - t0
    if proc.returncode != 0 or not summary.exists():
        lines = (proc.stderr or proc.stdout).strip().splitlines() or ["no output"]
        return {"error": f"exit {proc.returncode}: {lines[-1][:160]}"}
    data = json.loads(summary.read_text())
    return {
        "wall_s": wall,
        "plan_s": data["wall_time_s"],
        "evaluations": data["evaluations"],
        "T_s": data["total_time_s"],
        "feasible": data["feasible"],
    }


def measure(
    root: Path, scenario: str, optimizer: str, workdir: Path, repeat: int, timeout_s: float
) -> dict[str, Any]:
    """Median over ``repeat`` runs (the first failure ends the row)."""
    runs = []
    for _ in range(repeat):
        r = run_plan(root, scenario, optimizer, workdir, timeout_s)
        if "error" in r:
            return r
        runs.append(r)
    out = dict(runs[0])
    out["wall_s"] = statistics.median(r["wall_s"] for r in runs)
    out["plan_s"] = statistics.median(r["plan_s"] for r in runs)
    return out


def _cell(r: dict[str, Any]) -> str:
    if "error" in r:
        return f"| {r['error']} | | | |"
    return f"| {r['wall_s']:.3f} | {r['plan_s']:.3f} | {r['evaluations']:,} | {r['T_s']:.3f} |"


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table (markdown) and the acceptance figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=list(SIZES))
    parser.add_argument("--repeat", type=int, default=3, help="runs per row (median)")
    parser.add_argument("--no-bundled", action="store_true", help="random scenarios only")
    parser.add_argument("--root", type=Path, default=ROOT, help="checkout to run (PYTHONPATH)")
    parser.add_argument("--timeout", type=float, default=600.0, help="per process, seconds")
    parser.add_argument("--json", type=Path, help="also write the rows as JSON")
    parser.add_argument("--check", action="store_true", help="exit 1 if an acceptance misses")
    parser.add_argument(
        "--no-compile", action="store_true", help="do not compile the packages to bytecode first"
    )
    args = parser.parse_args(argv)
    if args.no_compile:
        print("bytecode: not compiled first (--no-compile): start-up may include compiling")
    else:
        compiled = compile_packages(args.root)
        print(f"bytecode: compiled {', '.join(compiled) or 'nothing'} first (as installed)")
    rows: list[tuple[str, str, dict[str, Any]]] = []
    header = "| scenario | optimizer | process wall, s | planning, s | evaluations | T, s |"
    print(f"root {args.root}, load average {os.getloadavg()[0]:.2f}, repeat {args.repeat}")
    print(header)
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        jobs: list[tuple[str, str, str]] = []
        for n in args.sizes:
            poses, branch = random_walk_poses(n, SEED_OFFSET + n)
            path = work / f"random-{n}.toml"
            path.write_text(scenario_text(poses, branch, f"random-{n}"))
            jobs.append((f"random, {n} key poses", str(path), "exact"))
        if not args.no_bundled:
            jobs += [(name, name, opt) for name, opt in BUNDLED]
        for label, scenario, optimizer in jobs:
            r = measure(args.root, scenario, optimizer, work, args.repeat, args.timeout)
            rows.append((label, optimizer, r))
            print(f"| {label} | {optimizer} {_cell(r)}", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps([[a, b, c] for a, b, c in rows], indent=1) + "\n")
    return _acceptance(rows, args.check)


def _acceptance(rows: list[tuple[str, str, dict[str, Any]]], check: bool) -> int:
    """Print issue 13's acceptance figures; 1 with ``check`` when one is missed."""
    wall = {(a, b): r.get("wall_s") for a, b, r in rows}
    tests: list[tuple[str, float | None, float]] = []
    t6, t48 = (
        wall.get(("random, 6 key poses", "exact")),
        wall.get(("random, 48 key poses", "exact")),
    )
    tests.append(("time(48) / time(6)", None if not (t6 and t48) else t48 / t6, 10.0))
    tests.append(("200 key poses, s", wall.get(("random, 200 key poses", "exact")), 20.0))
    tests.append(("paper exact, s", wall.get(("paper", "exact")), 0.25))
    tests.append(("paper GA (300 x 40), s", wall.get(("paper", "ga")), 1.0))
    tests.append(("paper-smooth smooth, s", wall.get(("paper-smooth", "smooth")), 1.0))
    missed = False
    print("\nacceptance (issue 13):")
    for name, value, bound in tests:
        if value is None:
            print(f"  {name}: not measured")
            continue
        ok = value <= bound
        missed |= not ok
        print(f"  {name}: {value:.3f} (at most {bound:g}) {'ok' if ok else 'MISSED'}")
    return 1 if (check and missed) else 0


if __name__ == "__main__":
    raise SystemExit(main())
