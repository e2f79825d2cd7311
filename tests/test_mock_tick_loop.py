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

from mocks.controller import RuntimeState
from mocks.errors import ProgramRuntimeError
from mocks.recording import MockJournal, NullRecorder
from mocks.runtime import MockRuntime
from mocks.urcontrol import STOP_SCRIPT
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


def test_late_ticks_take_each_package_at_the_tick_of_its_period(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A stalled thread replays its late ticks in controller time: each takes the packages
    that had arrived before the next tick's deadline, not every package read before it (which
    would record the mock's stall as the client's: overwritten setpoints, then holds)."""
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
        due = [k for k, arrival in arrivals if arrival < deadline + period_ns]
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


CONTROL_SCRIPT = """def rtde_control():
    global reg_offset_float = 0
    global reg_offset_int = 0
        while keep_running:
            cmd = rtde_cmd()
            if cmd == 11 or cmd == 24:
                keep_running = process_cmd(cmd)
            end
            sync()
        end
end
"""
"""The header and main loop of ur_rtde 1.6.5's control script (abridged)."""


def test_a_program_comes_after_the_packages_read_before_it() -> None:
    """ur_rtde's path moves stop the control script, clear the command register and upload a
    new script. A late tick must not leave the clear pending while the event loop starts the
    new script: the script would find the stop command, end at its first tick, and ur_rtde
    1.6.5 would wait for it to run for ever (its ``moveL(path)`` hung so under load)."""
    runtime = MockRuntime(CONTROLLERS["e-series"], MockJournal(NullRecorder()))
    period_ns = round(CONTROLLERS["e-series"].control_period_s * 1e9)
    stops: list[str] = []
    runtime.journal.listeners.append(
        lambda kind, text: stops.append(text) if "stop script" in text else None
    )

    def from_the_event_loop() -> None:
        def upload() -> None:
            with runtime.lock:
                runtime.on_program(CONTROL_SCRIPT, 30003)

        thread = threading.Thread(target=upload)
        thread.start()
        thread.join(5.0)
        assert not thread.is_alive()

    c = runtime.controller
    from_the_event_loop()
    assert c.program is not None
    register = runtime.script.command_register  # type: ignore[union-attr]
    with runtime.lock:  # this thread plays the tick thread, with the tick loop running
        runtime.lock.tick_thread = threading.get_ident()
    t0 = time.monotonic_ns()

    def tick(deadline_ns: int) -> None:  # as the tick loop runs one
        runtime.pending_inputs.apply_due(deadline_ns + period_ns)
        runtime._tick_once(deadline_ns, period_ns)
        runtime.pending_inputs.due_before_ns = deadline_ns + 2 * period_ns

    with runtime.lock:
        tick(t0)
        runtime.on_rtde_input({register: STOP_SCRIPT}, t0 + period_ns // 2)
        tick(t0 + period_ns)
    assert c.program is None and stops == ["Received stop script!"]
    with runtime.lock:  # the clear came at t0 + 3.5 periods; the late tick thread read it
        runtime.on_rtde_input({register: 0}, t0 + 7 * period_ns // 2)
    from_the_event_loop()  # the new script arrives before the tick of t0 + 2 periods ran
    with runtime.lock:
        tick(t0 + 2 * period_ns)
    assert c.values[register] == 0
    assert c.program is not None and c.runtime_state == RuntimeState.PLAYING
    assert stops == ["Received stop script!"]  # the new script did not stop


class EventTimes(NullRecorder):
    """Records the events' times (monotonic ns)."""

    def __init__(self) -> None:
        self.events: list[tuple[str, int]] = []

    def record_event(self, monotonic_ns: int, kind: str, text: str, **_: object) -> None:
        self.events.append((kind, monotonic_ns))


def test_the_events_of_a_late_tick_carry_its_controller_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A program that fails in a replayed tick: its runtime error and the program's stop are
    dated at that tick's deadline, as the tick's state and holds are, not when the stalled
    thread got to it (tens of ms later). Events of other threads keep the wall clock."""
    recorder = EventTimes()
    runtime = MockRuntime(CONTROLLERS["e-series"], MockJournal(recorder))
    period_ns = round(CONTROLLERS["e-series"].control_period_s * 1e9)
    deadlines: list[int] = []
    journaled_at: list[int] = []
    real_tick = runtime._tick_once

    def tick(deadline_ns: int, period: int) -> None:
        deadlines.append(deadline_ns)
        real_tick(deadline_ns, period)
        if len(deadlines) == 1:
            time.sleep(STALL_S)

    def step() -> bool:
        if len(deadlines) == 3:
            journaled_at.append(time.monotonic_ns())
            raise ProgramRuntimeError("late", "runtime too much behind")
        return True

    runtime.controller.start_program("late", step)
    monkeypatch.setattr(runtime, "_tick_once", tick)
    halt = threading.Event()
    thread = threading.Thread(target=runtime._tick_loop, args=(halt,), daemon=True)
    thread.start()
    time.sleep(STALL_S + 20 * period_ns / 1e9)
    outside = time.monotonic_ns()
    runtime.journal.event("dashboard", "from another thread")  # while the ticks go on
    halt.set()
    thread.join(1.0)
    assert not thread.is_alive()
    late = deadlines[2]
    assert journaled_at[0] - late > STALL_S * 1e9 / 2  # the tick ran late
    in_tick = [(k, t) for k, t in recorder.events if k in ("runtime_error", "program_stop")]
    assert in_tick == [("runtime_error", late), ("program_stop", late)], recorder.events
    assert [t for kind, t in recorder.events if kind == "dashboard"][0] >= outside
