"""Start-up and batch wall times of the command line, as whole processes.

Times, each ``--repeat`` times in a fresh interpreter (median, min, max of the process wall,
seconds): ``python -c 'import numpy'`` and ``import planner.plan`` (the floor a plan pays),
``urtraj --help``, ``urtraj plan --help``, ``urtraj plan paper`` (writing the CSV, sidecar and
summary), and a batch of every bundled scenario with ``--jobs 1`` and ``--jobs 2``
(``--batch-repeat`` times). Also lists what ``--help`` and ``plan paper`` import of the heavy
dependencies (none is expected; tests/test_startup.py asserts it).

Run from the repository root: ``PYTHONPATH=. python benchmarks/startup.py [--repeat 7]
[--batch-repeat 3] [--json OUT.json]``. Prints a table (and the load average, since the
figures are process wall times); exit 0 (figures, not targets).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from planner.scenario import bundled_scenarios

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("matplotlib", "mcap", "pymodbus", "rtde_control", "rtde_receive", "websockets",
         "tqdm", "pinocchio", "distributed", "scipy", "numpy")  # fmt: skip


def _run(args: list[str], cwd: Path) -> tuple[float, subprocess.CompletedProcess[str]]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)  # fmt: skip
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args)}: exit {proc.returncode}: {proc.stderr[-500:]}")
    return wall, proc


def _times(args: list[str], cwd: Path, repeat: int) -> list[float]:
    _run(args, cwd)  # warm the file cache
    return [_run(args, cwd)[0] for _ in range(repeat)]


def _heavy(args: list[str], cwd: Path) -> list[str]:
    _, proc = _run(["-X", "importtime", *args], cwd)
    names = {
        line.rsplit("|", 1)[1].strip().split(".")[0]
        for line in proc.stderr.splitlines()
        if line.startswith("import time:") and line.count("|") == 2
    }
    return sorted(names & set(HEAVY))


def main(argv: list[str] | None = None) -> int:
    """Measure and print."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs of each start-up figure")
    ap.add_argument("--batch-repeat", type=int, default=3, help="runs of each batch figure")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args(argv)
    cli = ["-m", "urtraj.cli"]
    scenarios = bundled_scenarios()
    with tempfile.TemporaryDirectory(prefix="urtraj-startup-") as tmp:
        cwd = Path(tmp)
        cases = {
            "import numpy": (["-c", "import numpy"], args.repeat),
            "import planner.plan": (["-c", "import planner.plan"], args.repeat),
            "urtraj --help": ([*cli, "--help"], args.repeat),
            "urtraj plan --help": ([*cli, "plan", "--help"], args.repeat),
            "urtraj plan paper": (
                [*cli, "plan", "paper", "--quiet", "--out", "p.csv", "--summary", "p.json"],
                args.repeat,
            ),  # fmt: skip
        }
        for jobs in (1, 2):
            cases[f"batch of {len(scenarios)} --jobs {jobs}"] = (
                [*cli, "plan", *scenarios, "--quiet", "--out-dir", f"batch{jobs}",
                 "--jobs", str(jobs)], args.batch_repeat)  # fmt: skip
        load_before = os.getloadavg()
        figures = {name: _times(a, cwd, n) for name, (a, n) in cases.items()}
        load_after = os.getloadavg()
        heavy = {name: _heavy(cases[name][0], cwd) for name in ("urtraj --help",
                                                                 "urtraj plan paper")}  # fmt: skip
    print(f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f} "
          f"({os.cpu_count()} cores)")  # fmt: skip
    print(f"{'process':<28} {'median s':>9} {'min s':>7} {'max s':>7}  runs")
    for name, t in figures.items():
        print(f"{name:<28} {statistics.median(t):9.3f} {min(t):7.3f} {max(t):7.3f}  {len(t)}")
    for name, mods in heavy.items():
        print(f"{name} imports: {', '.join(mods) or 'none'} (of {', '.join(HEAVY)})")
    if args.json:
        args.json.write_text(json.dumps({"load_average": [load_before[0], load_after[0]],
                                         "wall_s": figures, "heavy_imports": heavy},
                                        indent=2) + "\n", encoding="utf-8")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
