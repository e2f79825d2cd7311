"""The recorder's precompiled per-tick encoders write the very bytes of the generic JSON path.

``McapRecorder.record_state`` and ``record_command`` format their JSON with ``%`` templates
(the mock records them every control tick); these tests build the same messages as dicts,
encode them with :meth:`McapRecorder.record` (``json.dumps``) and compare the message data byte
for byte, for awkward floats too (``-0.0``, subnormals, 17 significant digits, non-finite
command values), so every reader of the recording sees no difference.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from drivers.wire.mcap_records import (
    BASE_FRAME,
    COMMANDS_TOPIC,
    JOINT_STATES_TOPIC,
    TCP_POSE_TOPIC,
    TF_TOPIC,
    TOOL_FRAME,
    encode_joint_value,
    rotvec_to_quaternion_xyzw,
)
from drivers.wire.mcap_schemas import UR_JOINT_NAMES
from drivers.wire.mcap_writer import McapRecorder

OFFSET_NS = 1_765_000_000_123_456_789
AWKWARD = (-0.0, 5e-324, 0.1 + 0.2, -1.5707963267948966, 1e300, 123456789.00000001)


def _data(path: Path) -> list[tuple[str, bytes, int]]:
    with path.open("rb") as f:
        return [
            (channel.topic, message.data, message.log_time)
            for _, channel, message in make_reader(f).iter_messages(log_time_order=False)
        ]


def _generic_state(
    rec: McapRecorder, t_ns: int, q: tuple[float, ...], pose: tuple[float, ...]
) -> None:
    stamp = rec.stamp(t_ns)
    joints = {"timestamp": stamp, "name": list(UR_JOINT_NAMES), "actual_q_rad": list(q),
              "target_q_rad": list(q[::-1]), "target_qd_rad_s": [2 * v for v in q]}  # fmt: skip
    qx, qy, qz, qw = rotvec_to_quaternion_xyzw(pose[3:])
    position = {"x": pose[0], "y": pose[1], "z": pose[2]}
    orientation = {"x": qx, "y": qy, "z": qz, "w": qw}
    tcp = {"timestamp": stamp, "frame_id": BASE_FRAME,
           "pose": {"position": position, "orientation": orientation}}  # fmt: skip
    transform = {"timestamp": stamp, "parent_frame_id": BASE_FRAME, "child_frame_id": TOOL_FRAME,
                 "translation": position, "rotation": orientation}  # fmt: skip
    rec.record(JOINT_STATES_TOPIC, "urtraj.JointState", t_ns, joints)
    rec.record(TCP_POSE_TOPIC, "foxglove.PoseInFrame", t_ns, tcp)
    rec.record(TF_TOPIC, "foxglove.FrameTransforms", t_ns, {"transforms": [transform]})


def _generic_command(rec: McapRecorder, name: str, q: tuple[float, ...], t_ns: int,
                     source: str, extra: dict[str, Any]) -> None:  # fmt: skip
    q_json = [encode_joint_value(v) for v in q]
    message = {"timestamp": rec.stamp(t_ns), "command": name, "q_rad": q_json,
               "arrival_ns": t_ns, "source": source}  # fmt: skip
    message.update(extra)
    rec.record(COMMANDS_TOPIC, "urtraj.CommandedJointPositions", t_ns, message)


@pytest.mark.parametrize("shift", range(3))
def test_state_bytes_equal_the_generic_json(tmp_path: Path, shift: int) -> None:
    q = AWKWARD[shift:] + AWKWARD[:shift]
    pose = (
        (0.4, -0.1, 5e-324, 0.0, 3.141592653589793, -0.0) if shift else (0.1, 0.2, 0.3, 1e-9, 0, 0)
    )
    fast, slow = tmp_path / "fast.mcap", tmp_path / "slow.mcap"
    for path, record in ((fast, True), (slow, False)):
        with McapRecorder(path, wall_offset_ns=OFFSET_NS) as rec:
            for k in range(3):
                t_ns = 1_000_000_007 + k * 2_000_000
                if record:
                    qd = [2 * v for v in q]
                    rec.record_state(t_ns, actual_q=q, target_q=q[::-1], target_qd=qd,
                                     tcp_pose_rotvec=pose)  # fmt: skip
                else:
                    _generic_state(rec, t_ns, q, pose)
    got, want = _data(fast), _data(slow)
    assert len(got) == 9
    assert got == want
    json.loads(got[0][1])  # valid JSON


def test_command_bytes_equal_the_generic_json(tmp_path: Path) -> None:
    cases = [
        ("servoJ", AWKWARD, "rtde", {"setpoint": "joint", "t": 0.002, "lookahead_time": 0.1}),
        ("moveL", (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0), "urscript", {}),
        ("hold", AWKWARD[::-1], "", {"sequence": 17, "note": 'é "quoted"'}),
    ]
    fast, slow = tmp_path / "fast.mcap", tmp_path / "slow.mcap"
    for path, record in ((fast, True), (slow, False)):
        with McapRecorder(path, wall_offset_ns=OFFSET_NS) as rec:
            for k, (name, q, source, extra) in enumerate(cases):
                t_ns = 5_000_000_000 + k
                if record:
                    rec.record_command(name, q, t_ns, source=source, extra=extra)
                else:
                    _generic_command(rec, name, q, t_ns, source, extra)
    got, want = _data(fast), _data(slow)
    assert len(got) == 3
    assert got == want


def test_fast_paths_still_refuse_bad_values(tmp_path: Path) -> None:
    with McapRecorder(tmp_path / "r.mcap") as rec:
        with pytest.raises(ValueError, match="actual_q must be finite"):
            rec.record_state(1, actual_q=[math.nan] * 6, target_q=[0] * 6, target_qd=[0] * 6,
                             tcp_pose_rotvec=[0] * 6)  # fmt: skip
        with pytest.raises(ValueError, match="6 values"):
            rec.record_state(1, actual_q=[0] * 5, target_q=[0] * 6, target_qd=[0] * 6,
                             tcp_pose_rotvec=[0] * 6)  # fmt: skip
        with pytest.raises(ValueError, match="redefine"):
            rec.record_command("servoJ", [0] * 6, 1, extra={"q_rad": 1})
        with pytest.raises(ValueError, match="JSON-serializable"):
            rec.record_command("servoJ", [0] * 6, 1, extra={"t": math.nan})
        with pytest.raises(ValueError, match="q_rad must hold 6"):
            rec.record_command("servoJ", [0] * 7, 1)
        assert rec.message_count == 0


def _indexed(path: Path) -> tuple[list[tuple[int, int, int, bytes]], object]:
    """Messages read through the summary's chunk and message indexes, and the statistics."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(c.id, m.sequence, m.log_time, m.data)
                    for _, c, m in reader.iter_messages(log_time_order=True)]  # fmt: skip
    assert summary is not None and summary.statistics is not None
    return messages, summary.statistics


def test_message_appender_writes_what_add_message_writes(tmp_path: Path) -> None:
    """Files written with the appender and with mcap's ``Writer.add_message`` hold the same
    messages, found through the same message indexes, with the same statistics, across
    several chunks (the bytes can differ only where the background flush timer cut a chunk)."""
    files = {True: tmp_path / "fast.mcap", False: tmp_path / "slow.mcap"}
    for fast, path in files.items():
        with McapRecorder(path, wall_offset_ns=OFFSET_NS, flush_interval_s=1.0,
                          fast_messages=fast) as rec:  # fmt: skip
            assert (rec._appender is not None) is fast  # the installed mcap supports it
            for k in range(3000):  # > 1 MiB of JSON: the Writer finalizes several chunks
                t_ns = 2_000_000_000 + 2_000_000 * k - (k % 7) * 3_000_000  # not monotonic
                q = (k * 1e-3, -0.0, 1.0, 2.0, 3.0, 4.0)
                rec.record_state(t_ns, actual_q=q, target_q=q, target_qd=q, tcp_pose_rotvec=q)
                rec.record_command("servoJ", q, t_ns, source="rtde", extra={"t": 0.002})
            rec.record_event(1_000_000_000, "connect", "earliest message")
    (fast_messages, fast_stats), (slow_messages, slow_stats) = map(_indexed, files.values())
    assert len(fast_messages) == 3000 * 4 + 1
    assert fast_messages == slow_messages
    fields = (
        "message_count",
        "schema_count",
        "channel_count",
        "message_start_time",
        "message_end_time",
        "channel_message_counts",
    )  # not chunk_count: timer-dependent
    assert [getattr(fast_stats, f) for f in fields] == [getattr(slow_stats, f) for f in fields]
    assert _data(files[True]) == _data(files[False])  # in file order too
    with files[True].open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) > 1


def test_state_text_reused_from_the_previous_tick_is_exact(tmp_path: Path) -> None:
    """The mock's actual_q is the previous tick's target_q; the reused text must still be
    the repr of each tick's own floats, also across -0.0 / 0.0 (equal, different text)."""
    targets = [
        (0.1, -1.5, 1.5, -1.5, -1.5, 0.2), (0.1, -1.5, 1.5, -1.5, -1.5, 0.2),
        (0.0, -1.5, 1.5, -1.5, -1.5, 0.2), (-0.0, -1.5, 1.5, -1.5, -1.5, 0.2),
        (-0.0, -1.5, 1.5, -1.5, -1.5, 0.2), (5e-324, 1 / 3, 2 / 3, -1.0, 1e-300, 7.0),
    ]  # fmt: skip
    actuals = [targets[0], *targets[:-1]]
    actuals[3] = (0.0, -1.5, 1.5, -1.5, -1.5, 0.2)  # == targets[3] but +0.0
    pose = (0.4, -0.1, 0.3, 0.0, 3.0, 0.1)
    fast, slow = tmp_path / "fast.mcap", tmp_path / "slow.mcap"
    for path, record in ((fast, True), (slow, False)):
        with McapRecorder(path, wall_offset_ns=OFFSET_NS) as rec:
            for k, (actual, target) in enumerate(zip(actuals, targets, strict=True)):
                t_ns = 3_000_000_000 + 2_000_000 * k
                if record:
                    rec.record_state(t_ns, actual_q=actual, target_q=target,
                                     target_qd=[0.0] * 6, tcp_pose_rotvec=pose)  # fmt: skip
                else:
                    stamp = rec.stamp(t_ns)
                    rec.record(JOINT_STATES_TOPIC, "urtraj.JointState", t_ns, {
                        "timestamp": stamp, "name": list(UR_JOINT_NAMES),
                        "actual_q_rad": list(actual), "target_q_rad": list(target),
                        "target_qd_rad_s": [0.0] * 6,
                    })  # fmt: skip
    got = [d for topic, d, _ in _data(fast) if topic == JOINT_STATES_TOPIC]
    want = [d for _, d, _ in _data(slow)]
    assert len(got) == len(targets) and got == want
    assert b'"actual_q_rad":[0.0,' in got[3] and b'"target_q_rad":[-0.0,' in got[3]
