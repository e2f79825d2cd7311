"""servoJ under load (issue 12): the worker paces its sends by the controller's timestamps, so a
controller whose ticks come late (or a client that stalls) costs holds, never a setpoint lost by
being overwritten within one tick; the timestamps give the holds a real controller does not
count, and the mock counts both (holds, overwritten) and publishes them."""

from __future__ import annotations

import io
from datetime import timedelta
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from drivers.analysis.compare import compare
from drivers.stream import servoj_worker
from drivers.stream.servo_timing import ServoTiming, holds_text, inferred_holds, next_trigger_s
from drivers.stream.settings import StreamSettings
from drivers.wire.mcap_records import CommandRecord
from drivers.wire.rtde_fields import MOCK_SERVO_HOLDS_FIELD, MOCK_SERVO_OVERWRITTEN_FIELD
from mocks.controller import Controller
from planner.controllers import CONTROLLERS
from planner.robot import UR5

from .test_mock_controller import Sink

PERIOD_S = 0.008
HOME = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])


class Sim:
    """A fake controller clock, ur_rtde control and receive interfaces, for ``_servo_loop``.

    The controller ticks at ``tick_s(j)`` (period PERIOD_S plus the scenario's delays) and
    publishes timestamp ``j * PERIOD_S`` ``latency_s`` after each tick; ``send_delay_s[k]``
    holds the client between reading the timestamp and sending setpoint k (descheduled).
    """

    def __init__(self, tick_delay_s: dict[int, float], send_delay_s: dict[int, float],
                 latency_s: float = 1e-4) -> None:  # fmt: skip
        self.now = 0.0
        self.tick_delay_s, self.send_delay_s, self.latency_s = tick_delay_s, send_delay_s, latency_s
        self.sends: list[tuple[float, int]] = []  # (arrival time, sample)
        self.last_q: list[float] = HOME.tolist()
        self.kicks: list[float] = []

    def tick_s(self, j: int) -> float:
        return j * PERIOD_S + self.tick_delay_s.get(j, 0.0)

    # time module stand-in
    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds

    # control interface
    def initPeriod(self) -> timedelta:  # noqa: N802 (ur_rtde's names)
        return timedelta(seconds=self.now)

    def waitPeriod(self, t: timedelta) -> None:  # noqa: N802
        self.now = max(self.now, t.total_seconds())

    def servoJ(self, q: list[float], *args: Any) -> None:  # noqa: N802
        self.now += self.send_delay_s.get(len(self.sends), 0.0)
        self.sends.append((self.now, len(self.sends)))
        self.last_q = q

    def isConnected(self) -> bool:  # noqa: N802
        return True

    def kickWatchdog(self) -> None:  # noqa: N802
        self.kicks.append(self.now)

    def isProgramRunning(self) -> bool:  # noqa: N802
        return True

    # receive interface
    def getTimestamp(self) -> float:  # noqa: N802
        self.now += 1e-6
        j = int(self.now / PERIOD_S) + 2
        while j >= 0 and self.tick_s(j) + self.latency_s > self.now:
            j -= 1
        return j * PERIOD_S

    def getActualQ(self) -> list[float]:  # noqa: N802
        return self.last_q

    def getTargetQ(self) -> list[float]:  # noqa: N802
        return self.last_q

    def getTargetQd(self) -> list[float]:  # noqa: N802
        return [0.0] * 6

    def isProtectiveStopped(self) -> bool:  # noqa: N802
        return False

    def executed(self) -> tuple[int, int]:
        """(holds, lost) as the controller saw the stream: per tick the newest setpoint that
        arrived since the previous tick is executed, the others arrived in vain (lost); a tick
        without one while streaming holds."""
        arrivals = np.array([t for t, _ in self.sends])
        holds = lost = 0
        j = int(arrivals[0] / PERIOD_S)
        while self.tick_s(j) < arrivals[0]:
            j += 1
        done = 0
        while done < len(arrivals):
            fresh = int(np.count_nonzero(arrivals[done:] < self.tick_s(j)))
            if fresh == 0:
                holds += 1
            lost += max(0, fresh - 1)
            done += fresh
            j += 1
        return holds, lost


def run_loop(sim: Sim, n: int, monkeypatch: pytest.MonkeyPatch) -> servoj_worker.Link:
    monkeypatch.setattr(servoj_worker, "time", SimpleNamespace(monotonic=sim.monotonic,
                                                               sleep=sim.sleep))  # fmt: skip
    q = HOME + np.outer(np.arange(n) * 1e-4, np.ones(6))
    link = servoj_worker.Link(io.StringIO())

    def abort(reason: str, detail: str, connected: bool) -> Exception:
        return servoj_worker.WorkerAbort(reason, detail, link.sent_count, "-")

    sent = servoj_worker._servo_loop(sim, sim, q, q.tolist(), PERIOD_S, link,
                                     StreamSettings(), abort)  # fmt: skip
    assert sent == n and len(sim.sends) == n
    return link


def test_late_controller_ticks_cost_holds_not_setpoints(monkeypatch: pytest.MonkeyPatch) -> None:
    # the controller's ticks 40-44 come 2.6 periods late, then it catches up (a busy mock);
    # ticks 80-81 come 0.9 period late
    delays = {j: 2.6 * PERIOD_S - (j - 40) * 0.5 * PERIOD_S for j in range(40, 45)}
    delays.update({80: 0.9 * PERIOD_S, 81: 0.4 * PERIOD_S})
    sim = Sim(delays, {})
    link = run_loop(sim, 150, monkeypatch)
    holds, lost = sim.executed()
    assert lost == 0  # never two setpoints within one tick
    assert link.timing is not None and link.timing["servoj.paced_waits"] > 0
    assert link.timing["servoj.inferred_holds"] == holds
    assert sim.kicks == []  # no wait came near ur_rtde's watchdog


def test_a_long_wait_for_the_controller_kicks_the_watchdog(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the controller publishes nothing for 80 ms (10 ticks): the 10 Hz watchdog would fire at
    # 100 ms without a packet, so the waiting worker kicks it every 25 ms
    sim = Sim({j: 0.080 - (j - 20) * PERIOD_S for j in range(20, 30)}, {})
    run_loop(sim, 60, monkeypatch)
    assert len(sim.kicks) >= 2
    gaps = np.diff(sorted([t for t, _ in sim.sends] + sim.kicks))
    assert gaps.max() < 0.1
    assert sim.executed()[1] == 0


def test_a_stalled_client_does_not_burst_into_one_tick(monkeypatch: pytest.MonkeyPatch) -> None:
    # the client is descheduled for 1.3 periods after reading the timestamp of setpoint 30, and
    # for 0.7 of a period at setpoints 60 and 61
    sim = Sim({}, {30: 1.3 * PERIOD_S, 60: 0.7 * PERIOD_S, 61: 0.7 * PERIOD_S})
    link = run_loop(sim, 120, monkeypatch)
    holds, lost = sim.executed()
    assert lost == 0 and holds >= 1
    assert link.timing is not None and link.timing["servoj.samples"] == 120


def test_timing_helpers() -> None:
    assert next_trigger_s(1.0, 1.008, 0.008) == pytest.approx(1.012)
    assert inferred_holds([0.0, 0.008, 0.032, 0.040], 0.008) == 2
    assert inferred_holds([0.0], 0.008) == 0
    t = ServoTiming.from_triggers([0.0, 0.008, 0.024], 0.008, 1, 0.004)
    assert (t.samples, t.inferred_holds, t.controller_periods) == (3, 1, 4)
    stats = t.as_stats()
    assert holds_text(stats) == ("holds: 1 inferred from the controller's timestamps (the "
                                 "controller does not count them)")  # fmt: skip
    stats["servoj.controller_holds"] = 2
    assert (
        holds_text(stats) == "holds: 2 (counted by the controller; 1 inferred from its timestamps)"
    )
    assert holds_text({}) == ""


def test_the_mock_counts_overwritten_setpoints_and_stream_holds() -> None:
    sink = Sink()
    c = Controller(CONTROLLERS["cb3"], sink)
    dt_ns = round(c.dt_s * 1e9)
    now, q = 0, HOME.copy()
    pattern = [1, 1, 0, 2, 1, 0, 0, 3, 1]  # setpoints arriving before each tick
    sent = []
    for arrivals in pattern:
        for i in range(arrivals):
            q = q + 1e-4
            sent.append((q.copy(), now + 1 + i))
            assert c.servo(q, c.dt_s, arrival_ns=now + 1 + i)
        now += dt_ns
        c.tick(now)
    over = [(values, ns) for name, values, ns, _ in sink.commands if name == "overwritten"]
    assert c.overwritten == 3 and len(over) == 3  # one in the 2-tick, two in the 3-tick
    assert np.array_equal(over[0][0], sent[2][0]) and over[0][1] == sent[3][1]
    assert c.holds == 3 and c.stream_holds == 3
    assert c.values[MOCK_SERVO_OVERWRITTEN_FIELD] == 3 and c.values[MOCK_SERVO_HOLDS_FIELD] == 3
    # holds after the stream's last setpoint are no stall: not counted until one follows
    for _ in range(4):
        now += dt_ns
        c.tick(now)
    assert c.holds == 7 and c.stream_holds == 3


def test_compare_takes_an_overwritten_setpoint_as_never_executed() -> None:
    plan = HOME + np.outer(np.arange(8) * 1e-3, np.ones(6))
    ns = 1_000 + np.arange(8) * 8_000_000
    ns[4] = ns[3] + 1_000  # samples 3 and 4 arrived within one tick: 3 was overwritten
    commands = [
        CommandRecord("servoJ", tuple(row), int(t)) for row, t in zip(plan, ns, strict=True)
    ]
    marker = (np.array([ns[4]], dtype=np.int64), plan[3:4].copy())
    result = compare(plan, commands, UR5, PERIOD_S, overwritten=marker)
    assert result["overwritten"] == 1 and result["missing"] == 1
    assert result["missing_sample_ranges"] == [[3, 3]]
    assert result["extra_setpoints"] == 0 and result["commanded_setpoints"] == 7
    assert "1 received but overwritten" in result["sources_text"]
    # a marker naming no recorded target removes nothing
    stray = (np.array([ns[6]], dtype=np.int64), plan[2:3] + 1.0)
    assert compare(plan, commands, UR5, PERIOD_S, overwritten=stray)["missing"] == 0
    assert compare(plan, commands, UR5, PERIOD_S)["overwritten"] is None


def test_overwritten_markers_find_their_setpoint_among_packages_read_together() -> None:
    plan = HOME + np.outer(np.arange(8) * 1e-3, np.ones(6))
    ns = 1_000 + np.arange(8) * 8_000_000
    ns[3:6] = ns[3]  # samples 3, 4 and 5 read in one go: 3 and 4 were overwritten
    commands = [
        CommandRecord("servoJ", tuple(row), int(t)) for row, t in zip(plan, ns, strict=True)
    ]
    markers = (np.array([ns[3], ns[3]], dtype=np.int64), plan[3:5].copy())
    result = compare(plan, commands, UR5, PERIOD_S, overwritten=markers)
    assert result["overwritten"] == 2 and result["missing_sample_ranges"] == [[3, 4]]
