"""Setpoints and states are validated at once and encoded in batches, in the order made.

:class:`drivers.wire.mcap_writer.McapRecorder` defers the encoding of ``record_command`` and
``record_state`` (:data:`~drivers.wire.mcap_writer.DEFERRED_BATCH_RECORDS`): a flush, another
record or the close encodes what waits first, so the file keeps the order of the calls, and an
invalid record is refused by its own call.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from drivers.wire.mcap_records import COMMANDS_TOPIC, EVENTS_TOPIC, JOINT_STATES_TOPIC
from drivers.wire.mcap_writer import DEFERRED_BATCH_RECORDS, McapRecorder, read_messages

T0_NS = 5_000_000_000
PERIOD_NS = 2_000_000


def _q(k: int) -> tuple[float, ...]:
    return tuple(0.1 * j + 1e-3 * k for j in range(6))


def _record_mix(rec: McapRecorder, ticks: int) -> list[tuple[str, int]]:
    """A state per tick, a command per tick, an event every 7th tick; the expected order."""
    order: list[tuple[str, int]] = []
    for k in range(ticks):
        t = T0_NS + k * PERIOD_NS
        rec.record_state(t, actual_q=_q(k), target_q=_q(k + 1), target_qd=_q(0),
                         tcp_pose_rotvec=(0.3, 0.1, 0.4, 3.0, 0.1, 0.01 * k))  # fmt: skip
        order.append((JOINT_STATES_TOPIC, k))
        rec.record_command("servoJ", _q(k), t + 1000, source="rtde", extra={"t": 0.002})
        order.append((COMMANDS_TOPIC, k))
        if k % 7 == 3:
            rec.record_event(t + 2000, "note", f"tick {k}")
            order.append((EVENTS_TOPIC, k))
    return order


def _order(path: Path) -> list[tuple[str, int]]:
    out = []
    for m in read_messages(path).messages:
        if m.topic == JOINT_STATES_TOPIC:
            out.append((m.topic, round((m.monotonic_ns - T0_NS) / PERIOD_NS)))
        elif m.topic == COMMANDS_TOPIC:
            out.append((m.topic, round((m.monotonic_ns - 1000 - T0_NS) / PERIOD_NS)))
        elif m.topic == EVENTS_TOPIC:
            out.append((m.topic, round((m.monotonic_ns - 2000 - T0_NS) / PERIOD_NS)))
    return out


def test_flush_writes_every_deferred_record_in_call_order(tmp_path: Path) -> None:
    path = tmp_path / "mix.mcap"
    ticks = 3 * DEFERRED_BATCH_RECORDS + 5  # batches and a remainder
    with McapRecorder(path, flush_interval_s=1.0) as rec:
        expected = _record_mix(rec, ticks)
        assert rec.message_count == 4 * ticks + ticks // 7 + (ticks % 7 > 3)
        rec.flush()
        unfinished = read_messages(path)
        assert not unfinished.complete
        assert _order(path) == expected
        commands = [m for m in unfinished.messages if m.topic == COMMANDS_TOPIC]
        assert [tuple(m.message["q_rad"]) for m in commands] == [_q(k) for k in range(ticks)]
    assert read_messages(path).complete
    assert _order(path) == expected


def test_close_encodes_a_partial_batch(tmp_path: Path) -> None:
    path = tmp_path / "partial.mcap"
    with McapRecorder(path, flush_interval_s=1.0) as rec:
        rec.record_command("servoJ", _q(1), T0_NS, source="rtde")
    recording = read_messages(path)
    assert recording.complete
    assert [m.message["q_rad"] for m in recording.messages if m.topic == COMMANDS_TOPIC] == [
        list(_q(1))
    ]


def test_invalid_records_are_refused_by_their_own_call(tmp_path: Path) -> None:
    path = tmp_path / "refused.mcap"
    with McapRecorder(path, flush_interval_s=1.0) as rec:
        rec.record_command("servoJ", _q(0), T0_NS, source="rtde")
        with pytest.raises(ValueError, match="JSON-serializable"):
            rec.record_command("servoJ", _q(1), T0_NS + 1, extra={"t": object()})
        with pytest.raises(ValueError, match="extra must not redefine"):
            rec.record_command("servoJ", _q(1), T0_NS + 1, extra={"q_rad": 1.0})
        with pytest.raises(ValueError, match="finite"):
            rec.record_state(T0_NS + 2, actual_q=_q(0), target_q=(math.nan,) * 6,
                             target_qd=_q(0), tcp_pose_rotvec=(0.0,) * 6)  # fmt: skip
        with pytest.raises(ValueError, match="6 values"):
            rec.record_command("servoJ", _q(1)[:5], T0_NS + 3)
        assert rec.message_count == 1
    commands = [m for m in read_messages(path).messages if m.topic == COMMANDS_TOPIC]
    assert [m.message["q_rad"] for m in commands] == [list(_q(0))]
