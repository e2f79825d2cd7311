"""Benchmark: how late the mock's ticks run while a long program compiles, by GIL switch interval.

A program that arrives on a script port is compiled on the event loop's thread, outside the
runtime lock (``MockRuntime.precompile``), so the tick thread goes on. It still needs the GIL:
CPython lets the compiling thread keep it for the switch interval (default 5 ms, 2.5 e-Series
periods) before the tick thread gets it. The mock process sets a shorter one
(``mocks.cli.GIL_SWITCH_INTERVAL_S``). This script serves an in-process e-Series runtime on
ephemeral loopback ports, sends a servoj program of ``--lines`` lines on a plain socket, and
prints, for each interval, the gaps between the ticks' wall times from sending the program to
its start (the ticks keep controller time: a late tick is followed by quick ones)::

    python benchmarks/mock_compile_ticks.py [--lines 3000] [--runs 3] [--intervals-ms 5,0.5]
"""

from __future__ import annotations

import argparse
import gc
import socket
import sys
import time
from pathlib import Path

if __package__ in (None, "") and str(Path(__file__).resolve().parents[1]) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from mocks.recording import MockJournal, NullRecorder
from mocks.runtime import MockRuntime, Ports
from planner.controllers import CONTROLLERS
from tests.inprocess import serve_runtime

CLIENT_TIMEOUT_S = 20.0


def servoj_program(lines: int) -> str:
    """A ``def`` program of ``lines`` servoj calls (rad, 2 ms each)."""
    body = [f"  servoj([0.0, -1.57, {1.57 - i * 1e-6:.8f}, -1.57, -1.57, 0.0], t=0.002)"
            for i in range(lines)]  # fmt: skip
    return "def long_program():\n" + "\n".join(body) + "\nend\n"


def tick_gaps_ms(source: str) -> tuple[float, list[float]]:
    """(ms from sending ``source`` to its start, the gaps between tick wall times in it, ms)."""
    runtime = MockRuntime(CONTROLLERS["e-series"], MockJournal(NullRecorder()))
    ticks: list[int] = []
    tick_once = runtime._tick_once

    def timed_tick(deadline_ns: int, period_ns: int) -> None:
        ticks.append(time.monotonic_ns())
        tick_once(deadline_ns, period_ns)

    runtime._tick_once = timed_tick  # type: ignore[method-assign]
    window: dict[str, int] = {}

    def send(port: int) -> None:
        time.sleep(0.1)  # the ticks run
        with socket.create_connection(("127.0.0.1", port), timeout=CLIENT_TIMEOUT_S) as sock:
            window["sent"] = time.monotonic_ns()
            sock.sendall(source.encode())
            sock.shutdown(socket.SHUT_WR)
            deadline = time.monotonic() + CLIENT_TIMEOUT_S
            while runtime.journal.counts.get("event:program_received", 0) == 0:
                if time.monotonic() > deadline:
                    raise TimeoutError("the program did not start")
                time.sleep(0.002)
            window["started"] = time.monotonic_ns()

    ports = Ports(rtde=0, dashboard=0, script=(0,))
    serve_runtime(runtime, ports, lambda bound: send(bound[2]), 2 * CLIENT_TIMEOUT_S)
    during = [t for t in ticks if window["sent"] <= t <= window["started"]]
    gaps = [(b - a) / 1e6 for a, b in zip(during, during[1:], strict=False)]
    return (window["started"] - window["sent"]) / 1e6, gaps


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lines", type=int, default=3000)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--intervals-ms", default="5,0.5")
    args = parser.parse_args(argv)
    intervals = [float(v) for v in args.intervals_ms.split(",")]
    source = servoj_program(args.lines)
    period_ms = CONTROLLERS["e-series"].control_period_s * 1e3
    default = sys.getswitchinterval()
    gc.disable()  # a collection of this process's heap is not what is measured
    try:
        for run in range(1, args.runs + 1):
            for interval_ms in intervals:  # alternating, so both see the same machine
                sys.setswitchinterval(interval_ms / 1e3)
                window_ms, gaps = tick_gaps_ms(source)
                gaps.sort()
                late = sum(1 for g in gaps if g > 1.5 * period_ms)
                p90 = gaps[int(0.9 * len(gaps))] if gaps else float("nan")
                print(f"run {run}  switch interval {interval_ms:g} ms: program started after "
                      f"{window_ms:.0f} ms, {len(gaps) + 1} ticks meanwhile, longest gap "
                      f"{max(gaps, default=float('nan')):.2f} ms, p90 {p90:.2f} ms, "
                      f"{late} gaps over {1.5 * period_ms:g} ms")  # fmt: skip
    finally:
        sys.setswitchinterval(default)
        gc.enable()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
