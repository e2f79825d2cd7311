"""RTDE input packages in controller time (:mod:`mocks.input_order`)."""

from __future__ import annotations

import threading
from collections.abc import Mapping

import pytest

from mocks.input_order import ControllerLock, PendingInputs


def recorder() -> tuple[PendingInputs, list[tuple[object, int]]]:
    applied: list[tuple[object, int]] = []

    def apply(values: Mapping[str, object], arrival_ns: int) -> None:
        applied.append((values["k"], arrival_ns))

    return PendingInputs(apply), applied


def test_a_package_is_applied_at_once_while_no_tick_loop_runs() -> None:
    pending, applied = recorder()
    pending.add({"k": 1}, 50)
    assert applied == [(1, 50)] and not pending


def test_a_package_the_next_tick_takes_is_applied_at_once() -> None:
    pending, applied = recorder()
    pending.due_before_ns = 100  # the deadline after the next tick's
    pending.add({"k": 1}, 99)
    assert applied == [(1, 99)] and not pending
    pending.add({"k": 2}, 100)  # the tick thread is more than a period behind
    pending.add({"k": 3}, 60)  # due, but after one that waits: in arrival order
    assert applied == [(1, 99)] and pending
    pending.apply_due(100)
    assert applied == [(1, 99), (3, 60)]
    pending.apply_all()
    assert applied[2:] == [(2, 100)] and not pending


def test_a_tick_takes_the_packages_that_arrived_before_the_next_deadline_in_order() -> None:
    pending, applied = recorder()
    pending.due_before_ns = 0  # a stalled tick thread: every package waits
    for k, arrival in ((1, 10), (2, 30), (3, 20), (4, 40), (5, 30)):  # two connections' reads
        pending.add({"k": k}, arrival)
    assert applied == [] and pending
    pending.apply_due(10)
    assert applied == []
    pending.apply_due(31)  # one connection's packages keep their order at equal times
    assert applied == [(1, 10), (3, 20), (2, 30), (5, 30)]
    pending.apply_due(40)
    assert len(applied) == 4
    pending.apply_all()
    assert applied[4:] == [(4, 40)] and not pending


def test_the_lock_catches_up_for_every_thread_but_the_tick_thread() -> None:
    calls: list[str] = []
    lock = ControllerLock(lambda: calls.append(threading.current_thread().name))
    with lock:  # no tick loop runs: nothing to catch up with
        pass
    assert calls == []
    lock.tick_thread = threading.get_ident()
    with lock, lock:  # the tick thread itself, re-entrant
        pass
    assert calls == []

    def other() -> None:
        with lock, lock:  # once per outermost entry
            pass

    thread = threading.Thread(target=other, name="event-loop")
    thread.start()
    thread.join(5.0)
    assert calls == ["event-loop"]


def test_a_failed_catch_up_releases_the_lock() -> None:
    def fail() -> None:
        raise RuntimeError("read failed")

    lock = ControllerLock(fail)
    lock.tick_thread = -1  # not this thread
    with pytest.raises(RuntimeError, match="read failed"), lock:
        pass
    lock.tick_thread = None
    acquired: list[bool] = []
    thread = threading.Thread(target=lambda: acquired.append(lock._lock.acquire(timeout=1.0)))
    thread.start()
    thread.join(5.0)
    assert acquired == [True]
