"""A long URScript program is compiled while the control ticks go on.

Compiling takes tens of milliseconds for a program of a few thousand lines. The controller's
loop runs on meanwhile, so the mock compiles a program that arrives on a script port before it
takes the runtime lock (:meth:`mocks.runtime.MockRuntime.precompile`): the tick thread is not
held for the compile, and does not have to catch up or skip ticks afterwards.

An in-process runtime on ephemeral loopback ports (:func:`tests.inprocess.serve_runtime`); the
program is sent on a plain socket.
"""

from __future__ import annotations

import gc
import socket
import time

from mocks.recording import MockJournal, NullRecorder
from mocks.runtime import MockRuntime, Ports
from mocks.script_host import ScriptProgram
from planner.controllers import CONTROLLERS
from tests.inprocess import serve_runtime
from tests.mockproc import TIMEOUT_UNIT_S

LINES = 3000
"""servoj lines of the program: long enough that its compile is a clear stall when held."""


def _program(n: int) -> str:
    lines = [f"  servoj([0.0, -1.57, {1.57 - i * 1e-6:.8f}, -1.57, -1.57, 0.0], t=0.002)"
             for i in range(n)]  # fmt: skip
    return "def long_program():\n" + "\n".join(lines) + "\nend\n"


def test_a_long_program_compiles_while_the_ticks_go_on() -> None:
    spec = CONTROLLERS["e-series"]
    source = _program(LINES)
    runtime = MockRuntime(spec, MockJournal(NullRecorder()))
    started = time.perf_counter()
    ScriptProgram(runtime.controller, runtime.journal, source, "probe").compile()
    compile_s = time.perf_counter() - started
    ticks: list[int] = []
    tick_once = runtime._tick_once

    def timed_tick(deadline_ns: int, period_ns: int) -> None:
        ticks.append(time.monotonic_ns())  # when the tick ran, not its deadline
        tick_once(deadline_ns, period_ns)

    runtime._tick_once = timed_tick  # type: ignore[method-assign]
    window: dict[str, int] = {}

    def send(port: int) -> None:
        time.sleep(0.1)  # ticks running
        with socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT_UNIT_S) as sock:
            window["sent"] = time.monotonic_ns()
            sock.sendall(source.encode())
            sock.shutdown(socket.SHUT_WR)
            deadline = time.monotonic() + 4 * TIMEOUT_UNIT_S
            while runtime.journal.counts.get("event:program_received", 0) == 0:
                assert time.monotonic() < deadline, runtime.journal.counts
                time.sleep(0.005)
            window["received"] = time.monotonic_ns()

    gc.collect()  # the test process's heap (a whole suite's) must not pause the tick thread
    gc.disable()  # for a collection: that is no lock held, but would look like one
    try:
        ports = Ports(rtde=0, dashboard=0, script=(0,))
        serve_runtime(runtime, ports, lambda bound: send(bound[2]), 8 * TIMEOUT_UNIT_S)
    finally:
        gc.enable()
    assert compile_s > 0.05, compile_s  # a compile long enough to tell a held tick thread
    during = [t for t in ticks if window["sent"] <= t <= window["received"]]
    gaps_s = [(b - a) / 1e9 for a, b in zip(during, during[1:], strict=False)]
    assert len(during) >= 10 and gaps_s, (len(during), window)
    assert max(gaps_s) < 0.5 * compile_s, (max(gaps_s), compile_s)
