"""The third cost pass's fast paths give what the general code gives.

- The per-tick kinematics in floats (:func:`mocks.fast_kinematics.rotvec_of_frame`, ``compose``,
  :func:`mocks.controller.arm_frame`): the rotation vector is the planner's logarithm bit for bit,
  near 0 and near a half turn included; poses match :func:`planner.kinematics.tcp_pose_rotvec`.
- The controller's published tuples (the actual fields reuse last tick's target tuples) equal a
  fresh conversion of its arrays on every tick of a servo stream, at rest and after ``set_tcp``.
- The recorder's command texts (extra fields from cached templates, the last command's texts
  reused) are the bytes of the generic ``json.dumps`` path, for random layouts and values,
  ``-0.0`` / ``0.0`` and repeated values included; invalid extras are refused as before.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from drivers.wire.mcap_records import COMMANDS_TOPIC, JOINT_STATES_TOPIC, encode_joint_value
from drivers.wire.mcap_schemas import UR_JOINT_NAMES
from drivers.wire.mcap_writer import McapRecorder, _extra_fields
from mocks.controller import HOME_Q_RAD, Controller, arm_frame
from mocks.fast_kinematics import compose, frame_of_matrix, matrix_of_frame, rotvec_of_frame
from mocks.recording import MockJournal, NullRecorder
from planner.controllers import CONTROLLERS
from planner.kinematics import tcp_pose_rotvec
from planner.robot import ROBOTS
from planner.so3 import matrix_to_rotvec, rotvec_to_matrix

RNG_SEED = 20261216
OFFSET_NS = 1_765_000_000_123_456_789


def _rotations(rng: np.random.Generator) -> list[np.ndarray]:
    """Random rotations, tiny ones, and ones within 1e-3 rad of a half turn (both branches)."""
    out = []
    for scale in (1e-9, 1e-7, 1e-3, 1.0, 2.0):
        for _ in range(40):
            out.append(rotvec_to_matrix(rng.normal(size=3) * scale))
    for delta in (0.0, 1e-12, 1e-6, 5e-4, 2e-3):
        for _ in range(40):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            out.append(rotvec_to_matrix(axis * (math.pi - delta)))
    return out


def test_rotvec_of_frame_is_the_planners_logarithm_bit_for_bit() -> None:
    rng = np.random.default_rng(RNG_SEED)
    for rot in _rotations(rng):
        matrix = np.eye(4)
        matrix[:3, :3] = rot
        got = rotvec_of_frame(frame_of_matrix(matrix))
        want = matrix_to_rotvec(rot).tolist()
        assert list(got) == want, (got, want)


def test_compose_and_frame_conversions_equal_the_matrix_product() -> None:
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(200):
        a, b = np.eye(4), np.eye(4)
        a[:3, :3], b[:3, :3] = (
            rotvec_to_matrix(rng.normal(size=3)),
            rotvec_to_matrix(rng.normal(size=3)),
        )
        a[:3, 3], b[:3, 3] = rng.normal(size=3), rng.normal(size=3)
        assert np.array_equal(matrix_of_frame(frame_of_matrix(a)), a)
        product = matrix_of_frame(compose(frame_of_matrix(a), frame_of_matrix(b)))
        np.testing.assert_allclose(product, a @ b, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_arm_frame_pose_equals_the_planners_pose(name: str) -> None:
    rng = np.random.default_rng(RNG_SEED)
    robot = ROBOTS[name]
    tcp = (0.01, -0.02, 0.15, 0.1, -0.2, 0.3)
    tcp_matrix = np.eye(4)
    tcp_matrix[:3, :3], tcp_matrix[:3, 3] = rotvec_to_matrix(np.array(tcp[3:])), tcp[:3]
    for q in rng.uniform(-np.pi, np.pi, size=(40, 6)):
        _, pose, _ = arm_frame(robot, q.tolist())
        np.testing.assert_allclose(pose, tcp_pose_rotvec(robot, q), rtol=0, atol=1e-12)
        _, pose_tcp, _ = arm_frame(robot, q.tolist(), frame_of_matrix(tcp_matrix))
        want = tcp_pose_rotvec(robot.with_tcp(tcp), q)
        np.testing.assert_allclose(pose_tcp[:3], want[:3], rtol=0, atol=1e-12)


def _fresh_tuples(c: Controller) -> dict[str, tuple[float, ...]]:
    return {
        "actual_q": tuple(c.actual_q.tolist()), "actual_qd": tuple(c.actual_qd.tolist()),
        "target_q": tuple(c.target_q.tolist()), "target_qd": tuple(c.target_qd.tolist()),
        "target_qdd": tuple(c.target_qdd.tolist()),
        "actual_TCP_pose": tuple(c.tcp_pose.tolist()),
        "target_TCP_pose": tuple(c.target_tcp_pose.tolist()),
        "actual_TCP_speed": tuple(c.tcp_speed.tolist()),
        "target_TCP_speed": tuple(c.target_tcp_speed.tolist()),
    }  # fmt: skip


def test_published_tuples_equal_the_controllers_arrays_every_tick() -> None:
    """Servo stream, hold, rest, a TCP change at rest and in motion: every published tuple is
    the controller's array of that tick, bit for bit (-0.0 included)."""
    spec = CONTROLLERS["e-series"]
    c = Controller(spec, MockJournal(NullRecorder()), spec.default_robot)
    c.start_program("test", lambda: True)
    home = np.array(HOME_Q_RAD)
    previous_pose = c.values["target_TCP_pose"]
    now = 0
    for k in range(60):
        now += round(c.dt_s * 1e9)
        if k < 30 and k != 12:  # a stream with a hold at tick 12, then rest
            q = home + 1e-5 * math.sin(0.2 * k) * np.array([1, -1, 1, -1, 1, -1])
            q[0] = -0.0 if k == 5 else q[0]
            assert c.servo(q, c.dt_s, arrival_ns=now - 1000)
        if k in (20, 40):
            c.set_tcp(np.array([0.0, 0.0, 0.1 + k * 1e-3, 0.0, 0.0, 0.0]))
        c.tick(now)
        for field, want in _fresh_tuples(c).items():
            got = c.values[field]
            assert got == want and [math.copysign(1, v) for v in got] == [  # type: ignore[union-attr]
                math.copysign(1, v) for v in want
            ], (k, field)
        if k not in (20, 40):  # set_tcp moves the target pose at once, the actual follows
            assert c.values["actual_TCP_pose"] == previous_pose, k  # one tick late
        previous_pose = c.values["target_TCP_pose"]
    assert c.holds >= 1


def _generic_extra(extra: dict[str, Any]) -> str:
    text = json.dumps(dict(extra), allow_nan=False, separators=(",", ":"))
    return "," + text[1:-1] if len(text) > 2 else ""


def test_extra_fields_equal_json_dumps_for_random_layouts() -> None:
    rng = np.random.default_rng(RNG_SEED)
    pool: list[Any] = [0.0, -0.0, 5e-324, 0.1 + 0.2, 300.0, 1e300, -7, 0, 12345678901234567890,
                       "joints_rad", 'é "quoted"\n', "", True, None, 1.5]  # fmt: skip
    keys = ["setpoint", "speed", "acceleration", "t", "lookahead_time", "gain", "path_index"]
    last: list[Any] = [None, ""]
    for _ in range(500):
        n = int(rng.integers(1, len(keys)))
        chosen = [keys[i] for i in rng.permutation(len(keys))[:n]]
        extra = {k: pool[int(rng.integers(len(pool)))] for k in chosen}
        want = _generic_extra(extra)
        assert _extra_fields(extra) == want, extra
        assert _extra_fields(extra, last) == want, extra
        assert _extra_fields(dict(extra), last) == want, extra  # the reused text
    for bad in ({"t": math.nan}, {"t": math.inf}, {"t": [1.0, math.nan]}, {"t": object()}):
        with pytest.raises(ValueError, match="JSON-serializable"):
            _extra_fields(bad)
    with pytest.raises(ValueError, match="redefine"):
        _extra_fields({"q_rad": 1.0})


def test_extra_text_is_not_reused_across_a_zero_of_the_other_sign() -> None:
    last: list[Any] = [None, ""]
    assert _extra_fields({"t": 0.0}, last) == ',"t":0.0'
    assert _extra_fields({"t": -0.0}, last) == ',"t":-0.0'
    assert _extra_fields({"t": 1}, last) == ',"t":1'
    assert _extra_fields({"t": 1.0}, last) == ',"t":1.0'
    assert _extra_fields({"t": True}, last) == ',"t":true'


def _messages(path: Path, topic: str) -> list[bytes]:
    with path.open("rb") as f:
        return [m.data for _, c, m in make_reader(f).iter_messages(log_time_order=False)
                if c.topic == topic]  # fmt: skip


def test_commands_and_states_sharing_texts_equal_the_generic_json(tmp_path: Path) -> None:
    """A servo stream as the mock records it (each setpoint is the next state's target_q, the
    parameters repeat), with -0.0 / 0.0 setpoints, a non-finite one and a hold: every command
    and joint state is the generic path's bytes."""
    rng = np.random.default_rng(RNG_SEED)
    setpoints = [tuple(rng.normal(size=6).tolist()) for _ in range(40)]
    setpoints[7] = (0.0, *setpoints[7][1:])
    setpoints[8] = (-0.0, *setpoints[7][1:])
    setpoints[20] = (math.nan, *setpoints[20][1:])
    params = {"setpoint": "joints_rad", "speed": 0.5, "acceleration": 0.5, "t": 0.002,
              "lookahead_time": 0.1, "gain": 300.0}  # fmt: skip
    fast, slow = tmp_path / "fast.mcap", tmp_path / "slow.mcap"
    for path, generic in ((fast, False), (slow, True)):
        with McapRecorder(path, wall_offset_ns=OFFSET_NS) as rec:
            target = setpoints[0]
            for k, q in enumerate(setpoints):
                t_ns = 2_000_000_000 + 2_000_000 * k
                extra = dict(params, gain=0.0 if k % 9 == 4 else (-0.0 if k % 9 == 5 else 300.0))
                actual = target
                if math.isfinite(q[0]) and k != 13:  # 13: a hold, the target stays
                    target = q
                if generic:
                    message = {"timestamp": rec.stamp(t_ns - 1000), "command": "servoJ",
                               "q_rad": [encode_joint_value(v) for v in q],
                               "arrival_ns": t_ns - 1000, "source": "rtde", **extra}  # fmt: skip
                    rec.record(COMMANDS_TOPIC, "urtraj.CommandedJointPositions", t_ns - 1000,
                               message)  # fmt: skip
                    rec.record(JOINT_STATES_TOPIC, "urtraj.JointState", t_ns, {
                        "timestamp": rec.stamp(t_ns), "name": list(UR_JOINT_NAMES),
                        "actual_q_rad": list(actual), "target_q_rad": list(target),
                        "target_qd_rad_s": [0.5] * 6,
                    })  # fmt: skip
                else:
                    rec.record_command("servoJ", q, t_ns - 1000, source="rtde", extra=extra)
                    rec.record_state(t_ns, actual_q=actual, target_q=target,
                                     target_qd=[0.5] * 6, tcp_pose_rotvec=[0.1] * 6)  # fmt: skip
    for topic in (COMMANDS_TOPIC, JOINT_STATES_TOPIC):
        got, want = _messages(fast, topic), _messages(slow, topic)
        assert len(got) == len(setpoints) and got == want, topic
    states = _messages(fast, JOINT_STATES_TOPIC)
    assert b'"target_q_rad":[-0.0,' in states[8] and b'"actual_q_rad":[0.0,' in states[8]


@pytest.mark.parametrize("recipe_id", [None, 1, 7, 255])
def test_framed_packer_equals_data_package_for_every_field_type(recipe_id: int | None) -> None:
    """The compiled frame packer (one ``struct`` call: size, ``U``, recipe id, values) gives the
    bytes of ``DataPackage(id, recipe.pack_values(values)).pack()`` for random recipes of every
    output and input field, random values of each type, protocols 1 and 2."""
    from drivers.wire.rtde_fields import INPUT_FIELDS, MOCK_OUTPUT_FIELDS, OUTPUT_FIELDS, Recipe
    from drivers.wire.rtde_protocol import DataPackage
    from tests.test_rtde_recipe_codec import _value

    rng = np.random.default_rng(RNG_SEED)
    table = {**OUTPUT_FIELDS, **MOCK_OUTPUT_FIELDS, **INPUT_FIELDS}
    names_all = sorted(table)
    kinds = {t.wire_name for t in table.values()}
    covered: set[str] = set()
    for trial in range(60):
        names = tuple(rng.choice(names_all, size=int(rng.integers(1, 80)), replace=False))
        recipe = Recipe(1 + trial % 255, names, tuple(table[n] for n in names))
        packer = DataPackage.packer(recipe, recipe_id)
        assert DataPackage.packer(recipe, recipe_id) is packer  # compiled once per header
        for _ in range(5):
            values = {n: _value(table[n], rng) for n in names}
            want = DataPackage(recipe_id, recipe.pack_values(values)).pack()
            assert packer(values) == want
        covered.update(t.wire_name for t in recipe.types)
    assert covered == kinds


def test_framed_packer_raises_as_the_generic_path() -> None:
    import struct

    from drivers.wire.errors import RtdeProtocolError
    from drivers.wire.rtde_fields import OUTPUT_FIELDS, Recipe
    from drivers.wire.rtde_protocol import DataPackage

    recipe = Recipe(3, ("timestamp", "actual_q"), (OUTPUT_FIELDS["timestamp"],
                                                   OUTPUT_FIELDS["actual_q"]))  # fmt: skip
    packer = DataPackage.packer(recipe, 3)
    with pytest.raises(KeyError):
        packer({"timestamp": 1.0})
    with pytest.raises(struct.error):
        packer({"timestamp": 1.0, "actual_q": (1.0,) * 5})
    with pytest.raises(struct.error):
        packer({"timestamp": "x", "actual_q": (1.0,) * 6})
    big = tuple(f"output_double_register_{i}" for i in range(48)) * 171  # > 65535 bytes
    huge = Recipe(1, big, (OUTPUT_FIELDS["output_double_register_0"],) * len(big))
    with pytest.raises(RtdeProtocolError, match="exceeds"):
        DataPackage.packer(huge, 1)
    with pytest.raises(ValueError, match="uint8"):  # as DataPackage(256, ...)
        DataPackage.packer(recipe, 256)


class _AlwaysChecked(Controller):
    """The controller without the adopted-setpoint shortcut: every tick's target is checked."""

    def tick(self, now_ns: int) -> None:
        self._checked_setpoint = None
        super().tick(now_ns)


@pytest.mark.parametrize("seed", range(4))
def test_the_adopted_setpoint_shortcut_changes_no_tick(seed: int) -> None:
    """Random servo streams (late and doubled setpoints, jumps the check refuses, steps of a
    program's own stream, pauses and restarts): the same targets, events and protective stops
    with and without skipping the re-check of a setpoint checked on arrival."""
    spec = CONTROLLERS["e-series"]
    runs = []
    for cls in (Controller, _AlwaysChecked):
        rng = np.random.default_rng(seed)
        journal = MockJournal(NullRecorder())
        c = cls(spec, journal, spec.default_robot)
        c.start_program("test", lambda: True)
        q = np.array(HOME_Q_RAD)
        trace = []
        now = 0
        for _tick in range(300):
            now += round(c.dt_s * 1e9)
            for _ in range(int(rng.choice([0, 1, 1, 1, 2]))):
                jump = 0.05 if rng.random() < 0.02 else 1e-4
                q = q + rng.normal(0, jump, 6)
                c.servo(q, c.dt_s, tolerate_undone_steps=bool(rng.random() < 0.5),
                        arrival_ns=now - 500)  # fmt: skip
            if c.protective_stopped and rng.random() < 0.1:
                c.unlock_protective_stop()
                c.resume_program()
                q = c.target_q.copy()
            c.tick(now)
            trace.append((c.target_q.tolist(), c.target_qd.tolist(), c.protective_stopped))
        runs.append((trace, dict(journal.counts)))
    assert runs[0] == runs[1]
    assert runs[0][1].get("event:protective_stop", 0) >= 1  # the check refused some


def test_input_package_fast_path_gives_the_general_paths_events(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Valid packages of each recipe, an unknown recipe id, wrong sizes, an empty ``U`` and a
    protocol 1 connection: the events of the direct decoding equal those of the general one."""
    from drivers.wire.rtde_fields import INPUT_FIELDS, Recipe
    from drivers.wire.rtde_protocol import (
        DataPackage,
        MessageType,
        RequestProtocolVersion,
        SetupInputs,
        frame,
    )
    from mocks import rtde_connection
    from mocks.rtde_connection import InputOwnership, RtdeServerConnection
    from tests.test_rtde_recipe_codec import _value

    rng = np.random.default_rng(RNG_SEED)
    names = sorted(INPUT_FIELDS)
    recipes = [tuple(rng.choice(names, size=int(rng.integers(1, 12)), replace=False))
               for _ in range(3)]  # fmt: skip

    def events(fast: bool, protocol: int, stream: bytes) -> list[object]:
        monkeypatch.setattr(rtde_connection, "_V2_DECODERS",
                            rtde_connection.client_decoders(2) if fast else None)  # fmt: skip
        spec = CONTROLLERS["e-series"]
        from drivers.wire.rtde_protocol import ControllerVersion

        conn = RtdeServerConnection(1, ControllerVersion(*spec.version), 500.0, InputOwnership())
        out = conn.receive_data(RequestProtocolVersion(protocol).pack(), 0)
        for rnames in recipes:
            out += conn.receive_data(SetupInputs(rnames).pack(), 0)
        return out + conn.receive_data(stream, 123)

    for protocol in (2, 1):
        packages = []
        for _ in range(30):
            rid = int(rng.integers(1, 5))  # 4: unknown
            rnames = recipes[(rid - 1) % 3]
            recipe = Recipe(1, rnames, tuple(INPUT_FIELDS[n] for n in rnames))
            body = recipe.pack_values({n: _value(INPUT_FIELDS[n], rng) for n in rnames})
            if rng.random() < 0.2:
                body = body[:-1]
            packages.append(DataPackage(None if protocol == 1 else rid, body).pack())
        packages.append(frame(MessageType.DATA_PACKAGE, b""))
        stream = b"".join(packages)
        fast = events(True, protocol, stream)
        assert fast == events(False, protocol, stream)
        kinds = {type(e).__name__ for e in fast}
        assert {"InputReceived", "PacketDropped"} <= kinds
