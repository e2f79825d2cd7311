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


STALL_S = 0.04
"""A tick that stalls the thread for 20 e-Series periods (below the catch-up bound)."""
REGISTER = "input_int_register_40"


def test_late_ticks_take_each_package_at_the_tick_of_its_arrival(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A stalled thread replays its late ticks in controller time: each takes the packages
    that had arrived by its deadline, not every package read before it (which would record
    the mock's stall as the client's: overwritten setpoints, then holds)."""
    runtime = MockRuntime(CONTROLLERS["e-series"], MockJournal(NullRecorder()))
    period_ns = round(CONTROLLERS["e-series"].control_period_s * 1e9)
    seen: list[tuple[int, int]] = []
    stall: dict[str, int] = {}
    arrivals: list[tuple[int, int]] = []

    def tick(deadline_ns: int, _period_ns: int) -> None:
        seen.append((deadline_ns, int(runtime.controller.values[REGISTER])))  # type: ignore[call-overload]
        if not stall:
            stall["start"] = deadline_ns
            time.sleep(STALL_S)

    real_read = runtime._wait_and_read

    def read(timeout_s: float) -> None:
        real_read(timeout_s)
        if stall and not arrivals:  # the first read after the stall: what came meanwhile
            with runtime.lock:
                for k in range(1, 7):  # every 5 ms (2.5 periods) into the stall
                    arrivals.append((k, stall["start"] + k * 5_000_000 + 1))
                    runtime.on_rtde_input({REGISTER: k}, arrivals[-1][1])

    monkeypatch.setattr(runtime, "_tick_once", tick)
    monkeypatch.setattr(runtime, "_wait_and_read", read)
    halt = threading.Event()
    thread = threading.Thread(target=runtime._tick_loop, args=(halt,), daemon=True)
    thread.start()
    time.sleep(STALL_S + 30 * period_ns / 1e9)
    halt.set()
    thread.join(1.0)
    assert not thread.is_alive() and arrivals
    late = [(d, v) for d, v in seen if d > stall["start"]]
    assert len(late) >= 18, seen  # the stalled ticks were replayed, not skipped
    for deadline, value in late:
        due = [k for k, arrival in arrivals if arrival <= deadline]
        assert value == (due[-1] if due else 0), (deadline - stall["start"], value, seen)
    assert {v for _, v in late} == {0, 1, 2, 3, 4, 5, 6}


def test_a_package_read_but_not_yet_due_is_applied_when_the_loop_ends(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    runtime = MockRuntime(CONTROLLERS["e-series"], MockJournal(NullRecorder()))
    real_read = runtime._wait_and_read
    sent: list[int] = []

    def read(timeout_s: float) -> None:
        real_read(timeout_s)
        if not sent:  # an arrival time no tick reaches before the loop ends
            sent.append(time.monotonic_ns() + 60_000_000_000)
            with runtime.lock:
                runtime.on_rtde_input({REGISTER: 9}, sent[0])

    monkeypatch.setattr(runtime, "_wait_and_read", read)
    halt = threading.Event()
    thread = threading.Thread(target=runtime._tick_loop, args=(halt,), daemon=True)
    thread.start()
    time.sleep(0.02)
    assert runtime.controller.values[REGISTER] == 0  # waiting for the tick of its time
    halt.set()
    thread.join(1.0)
    assert not thread.is_alive()
    assert runtime.controller.values[REGISTER] == 9
