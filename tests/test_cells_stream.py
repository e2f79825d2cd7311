"""``urtraj stream`` sets the plan's TCP and payload on the controller before it moves, every
way (issue 9): through ur_rtde (``setTcp`` / ``setPayload``) for ``servoj``, in the program
(``set_tcp`` / ``set_payload``) for ``registers`` and ``program``. The mock records both."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from drivers.wire.mcap_reader import read_messages

from .cell_helpers import two_pose_cell, urtraj_in
from .mockproc import running_mock

pytest.importorskip("rtde_control")

TCP_M_RAD = [0.0, 0.0, 0.15, 0.0, 0.0, 0.0]


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("cell")
    (folder / "cell.toml").write_text(two_pose_cell())
    done = urtraj_in("plan", "cell.toml", "--out", "cell.csv", "--quiet", cwd=folder)
    assert done.returncode == 0, done.stderr
    meta = json.loads((folder / "cell.meta.json").read_text())
    assert meta["tcp_m_rad"] == TCP_M_RAD and meta["payload_kg"] == 2.0
    return folder


@pytest.mark.parametrize("way", ["servoj", "registers", "program"])
def test_stream_sets_tcp_and_payload_before_moving(planned: Path, way: str) -> None:
    record = planned / f"mock-{way}.mcap"
    with running_mock("--controller", "cb3", "--record", str(record)) as mock:
        done = urtraj_in("stream", "cell.csv", "--host", mock.host, "--via", way, "--quiet",
                       cwd=planned)  # fmt: skip
        assert done.returncode == 0, done.stderr
    recording = read_messages(record)
    commands = [m for m in recording.on_topic("/commanded/joint_positions")]
    events = [m for m in recording.on_topic("/events")]
    names = ("servoJ", "servoj", "moveJ", "movej")
    first_ns = {
        name: min((m.monotonic_ns for m in commands if m.message["command"] == name), default=None)
        for name in names
    }
    if way == "servoj":  # ur_rtde's setTcp / setPayload, as the mock received them
        tcp = [m for m in commands if m.message["command"] == "setTcp"]
        payload = [m for m in events if m.message["name"] == "command"
                   and m.message["message"].startswith("setPayload: ")]  # fmt: skip
        assert len(tcp) == 1 and tcp[0].message["q_rad"] == TCP_M_RAD
        assert len(payload) == 1
        assert "{'mass_kg': 2.0, 'cog_m': [0.0, 0.0, 0.06]}" in payload[0].message["message"]
    else:  # the program's set_tcp / set_payload, executed by the mock
        tcp = [m for m in events if m.message["name"] == "set_tcp"]
        payload = [m for m in events if m.message["name"] == "set_payload"]
        assert tcp and payload
        assert all(m.message["message"].startswith("TCP [0.0, 0.0, 0.15, 0.0, 0.0, 0.0]")
                   for m in tcp)  # fmt: skip
        assert all(m.message["message"] == "payload 2.0 kg, cog [0.0, 0.0, 0.06] m"
                   for m in payload)  # fmt: skip
    set_ns = max(tcp[0].monotonic_ns, payload[0].monotonic_ns)
    servo_ns = min(t for k, t in first_ns.items() if k.startswith("servo") and t is not None)
    assert set_ns < servo_ns  # before the first planned sample
    move_ns = first_ns["moveJ"] or first_ns["movej"]
    if way == "servoj":
        assert move_ns is not None and set_ns < move_ns  # before ur_rtde's approach moveJ
    elif move_ns is not None:
        # the approach program's set_tcp / set_payload precede its movej in the program; the
        # mock applies them at the control tick where the movej starts (125 Hz: 8 ms)
        assert set_ns < move_ns + 8_000_000


def test_every_program_of_the_register_way_sets_the_cell_before_its_first_move() -> None:
    from drivers.stream.cell import CellSetup
    from drivers.stream.register_stream import approach_program
    from urscript.lookahead_program import render_lookahead_program

    cell = CellSetup(tuple(TCP_M_RAD), 2.0, (0.0, 0.0, 0.06))
    approach = approach_program([0.1] * 6, speed_rad_s=1.0, accel_rad_s2=1.0, cell=cell)
    lookahead = render_lookahead_program(controller="cb3", capacity=16, tool=cell.tool_setup())
    for text, move in ((approach, "movej("), (lookahead, "servoj(")):
        assert text.index("set_tcp(p[0.0, 0.0, 0.15, 0.0, 0.0, 0.0])") < text.index(move)
        assert text.index("set_payload(2.0, [0.0, 0.0, 0.06])") < text.index(move)
    bare = CellSetup()
    assert "set_tcp" not in approach_program([0.1] * 6, speed_rad_s=1.0, accel_rad_s2=1.0,
                                             cell=bare)  # fmt: skip
    assert render_lookahead_program(controller="cb3", capacity=16,
                                    tool=bare.tool_setup()) == render_lookahead_program(
        controller="cb3", capacity=16)  # fmt: skip
