"""The mock's tick thread serves RTDE input every tick, also when its ticks run late.

A tick that takes longer than the control period (a slow program step, a loaded PC) leaves
the thread behind its deadlines: it then ticks at once instead of waiting. It must still read
what the clients sent before each tick, or a client that keeps kicking a watchdog would see it
expire (UR's ``example_control_loop.py`` at 500 Hz did, while ``movel`` solved IK per tick).
"""

from __future__ import annotations

import threading
import time

import pytest

from mocks.recording import MockJournal, NullRecorder
from mocks.runtime import MockRuntime
from planner.controllers import CONTROLLERS


def test_late_ticks_still_read_the_input_before_each_tick(monkeypatch: pytest.MonkeyPatch) -> None:
    runtime = MockRuntime(CONTROLLERS["e-series"], MockJournal(NullRecorder()))
    trace: list[str] = []
    period_s = CONTROLLERS["e-series"].control_period_s

    def slow_tick(deadline_ns: int, period_ns: int) -> None:
        trace.append("tick")
        time.sleep(1.5 * period_s)  # every tick overruns the period: always behind schedule

    real_read = runtime._wait_and_read

    def read(timeout_s: float) -> None:
        trace.append("read")
        real_read(timeout_s)

    monkeypatch.setattr(runtime, "_tick_once", slow_tick)
    monkeypatch.setattr(runtime, "_wait_and_read", read)
    halt = threading.Event()
    thread = threading.Thread(target=runtime._tick_loop, args=(halt,), daemon=True)
    thread.start()
    time.sleep(40 * period_s)
    halt.set()
    thread.join(1.0)
    assert not thread.is_alive()
    ticks = [i for i, what in enumerate(trace) if what == "tick"]
    assert len(ticks) >= 5, trace
    # before every tick, the input was read since the tick before
    for before, after in zip(ticks, ticks[1:], strict=False):
        assert "read" in trace[before + 1 : after], trace
