"""Benchmark: the three ways of running the paper plan with CPU-bound processes beside them.

For each controller (CB3: the paper plan at 125 Hz; e-Series: the paper's poses on a UR5e at
500 Hz) and each way (``servoj``, ``registers``, ``program``), ``--runs`` times: start the mock
(its own process, recording), start ``--busy`` processes running ``while True: pass`` (pinned
round-robin to the CPUs with ``--pin``), run ``urtraj stream`` (its own process, as a user runs
it), stop the busy processes, and compare the plan with the mock's recording of the stream::

    python benchmarks/stream_load.py [--busy 2] [--runs 5] [--controller both]
                                     [--ways servoj,registers,program] [--pin] [--rt-priority N]

Per run it prints: extra, missing, holds (control periods without a new servo target, as the
mock saw them), overwritten (setpoints the mock received but replaced by the next one before a
tick executed them: lost, and counted missing), the stop ramp if any, max deviation (largest
error of a matched setpoint, rad), period p99 (ms,
command inter-arrival at the mock), and for the register way the program's buffer minimum and
the client's late packets; then per way the medians and the count of exact runs (0 extra,
0 missing, bit-identical). Exit status 1 when a register run is not exact.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

if __package__ in (None, "") and str(Path(__file__).resolve().parents[1]) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from drivers.wire.mcap_reader import read_messages
from mocks.launcher import launched_mock
from urtraj.comparison import compare_files

ROOT = Path(__file__).resolve().parents[1]
PAPER_TOML = ROOT / "planner" / "scenarios" / "paper.toml"
WAYS = ("servoj", "registers", "program")
STREAM_TIMEOUT_S = 180.0


def _urtraj(*args: str, timeout_s: float = STREAM_TIMEOUT_S) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "urtraj.cli", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout_s)  # fmt: skip


def plan(controller: str, tmp: Path) -> Path:
    """The paper plan for ``controller``: CB3 ``paper`` at 125 Hz, e-Series on a UR5e at 500 Hz."""
    out = tmp / f"paper-{controller}.csv"
    if controller == "cb3":
        r = _urtraj("plan", "paper", "--out", str(out))
    else:
        toml = tmp / "paper-ur5e.toml"
        text = PAPER_TOML.read_text().replace('model = "ur5"', 'model = "ur5e"')
        toml.write_text(text.replace('name = "paper"', 'name = "paper-ur5e"'))
        r = _urtraj("plan", str(toml), "--rate-hz", "500", "--out", str(out))
    if r.returncode != 0:
        raise SystemExit(f"planning failed: {r.stderr.strip()}")
    return out


def busy_loops(n: int, pin: bool) -> list[subprocess.Popen[bytes]]:
    cpus = sorted(os.sched_getaffinity(0))
    procs = []
    for i in range(n):
        cmd = [sys.executable, "-c", "while True: pass"]
        if pin:
            cmd = ["taskset", "-c", str(cpus[i % len(cpus)]), *cmd]
        procs.append(subprocess.Popen(cmd))
    return procs


def one_run(csv: Path, controller: str, way: str, args: argparse.Namespace,
            tmp: Path) -> dict[str, Any]:  # fmt: skip
    mock_rec, run_rec = tmp / "mock.mcap", tmp / "run.mcap"
    for p in (mock_rec, run_rec):
        p.unlink(missing_ok=True)
    rt = ["--rt-priority", str(args.rt_priority)] if args.rt_priority else []
    with launched_mock(controller=controller, record=mock_rec,
                       rt_priority=args.rt_priority) as mock:  # fmt: skip
        load = busy_loops(args.busy, args.pin)
        try:
            r = _urtraj("stream", str(csv), "--host", mock.host, "--via", way, "--controller",
                        controller, "--record", str(run_rec), "--quiet", *rt)  # fmt: skip
        finally:
            for p in load:
                p.kill()
                p.wait()
    meta = read_messages(run_rec).metadata.get("urtraj.run", {}) if run_rec.exists() else {}
    start, end = int(meta.get("stream_start_ns", 0)), int(meta.get("stream_end_ns", 0))
    window = (start, end + 50_000_000) if start and end else None
    cmp = compare_files(str(csv), str(mock_rec), window_ns=window)
    return {
        "rc": r.returncode, "error": r.stderr.strip().splitlines()[-1] if r.returncode else "",
        "extra": cmp["extra_setpoints"], "missing": cmp["missing"], "holds": cmp["holds"],
        "overwritten": cmp["overwritten"], "stop_ramp": cmp["source_counts"]["stop_ramp"],
        "inferred_holds": meta.get("servoj.inferred_holds"),
        "paced_waits": meta.get("servoj.paced_waits"),
        "max_deviation_rad": cmp["max_joint_error_rad"], "period_p99_s": cmp["period_p99_s"],
        "buffer_min": meta.get("delivery.buffer_min_samples"),
        "late_packets": meta.get("delivery.late_packets"),
        "exact": r.returncode == 0 and cmp["extra_setpoints"] == 0 and cmp["missing"] == 0
        and cmp["max_joint_error_rad"] == 0.0,
    }  # fmt: skip


def _row(way: str, k: int, m: dict[str, Any]) -> str:
    dev = m["max_deviation_rad"]
    p99 = m["period_p99_s"]
    extra = "" if m["buffer_min"] is None else (f"  buffer min {m['buffer_min']}, late "
                                                f"{m['late_packets']}")  # fmt: skip
    if m["inferred_holds"] is not None:
        extra += f"  holds inferred {m['inferred_holds']}, paced waits {m['paced_waits']}"
    if m["stop_ramp"]:
        extra += f"  stop ramp {m['stop_ramp']}"
    return (f"  {way:<9} run {k}: rc {m['rc']}  extra {m['extra']:>4}  missing {m['missing']:>4}"
            f"  holds {m['holds'] if m['holds'] is not None else '-':>4}  overwritten "
            f"{m['overwritten'] if m['overwritten'] is not None else '-':>3}  max dev "
            f"{'-' if dev is None else f'{dev:.2e}'} rad  period p99 "
            f"{'-' if p99 is None else f'{p99 * 1e3:.2f}'} ms{extra}"
            + (f"  [{m['error']}]" if m["error"] else ""))  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy", type=int, default=2, help="CPU-bound processes beside")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--controller", choices=("cb3", "e-series", "both"), default="both")
    parser.add_argument("--ways", default=",".join(WAYS))
    parser.add_argument("--pin", action="store_true", help="pin each busy loop to one CPU")
    parser.add_argument("--json", help="also write all figures here")
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="N",
        help="run the mock and urtraj stream at SCHED_FIFO N (0: normal)",
    )
    args = parser.parse_args(argv)
    ways = [w for w in args.ways.split(",") if w]
    if not set(ways) <= set(WAYS) or args.busy < 0 or args.runs < 1:
        parser.error(f"--ways must be a subset of {','.join(WAYS)}; --busy >= 0; --runs >= 1")
    controllers = ["cb3", "e-series"] if args.controller == "both" else [args.controller]
    results: dict[str, dict[str, list[dict[str, Any]]]] = {}
    with tempfile.TemporaryDirectory(prefix="urtraj-load-") as tmp_name:
        tmp = Path(tmp_name)
        for controller in controllers:
            csv = plan(controller, tmp)
            print(
                f"{controller}: {csv.name}, {args.busy} busy loops"
                f"{' pinned' if args.pin else ''}, {args.runs} runs per way",
                flush=True,
            )
            results[controller] = {}
            for way in ways:
                runs = results[controller][way] = []
                for k in range(1, args.runs + 1):
                    runs.append(one_run(csv, controller, way, args, tmp))
                    print(_row(way, k, runs[-1]), flush=True)
                p99 = [m["period_p99_s"] for m in runs if m["period_p99_s"] is not None]
                print(f"  {way:<9} exact {sum(m['exact'] for m in runs)} of {len(runs)}; median "
                      f"extra {statistics.median(m['extra'] for m in runs)}, missing "
                      f"{statistics.median(m['missing'] for m in runs)}, period p99 "
                      f"{statistics.median(p99) * 1e3 if p99 else float('nan'):.2f} ms",
                      flush=True)  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    register_runs = [m for c in results.values() for m in c.get("registers", [])]
    return 0 if all(m["exact"] for m in register_runs) else 1


if __name__ == "__main__":
    sys.exit(main())
