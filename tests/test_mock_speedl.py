"""ur_rtde 1.6.5's ``speedL`` against the mock (its own process): the TCP twist is ramped with
the acceleration limit, integrated at the control period and recorded.

Checked independently of the mock's code: the recorded TCP poses (``/robot/tcp_pose``, one per
control tick) are differentiated here; the speed must reach the commanded twist, its change per
tick must stay within ``a * dt``, and the path must be the straight line the twist describes.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from drivers.wire.mcap_reader import read_commands, read_messages
from planner.controllers import CONTROLLERS
from planner.so3 import rotvec_to_matrix

from .mockproc import TIMEOUT_UNIT_S, running_mock

rtde_control = pytest.importorskip("rtde_control")
rtde_receive = pytest.importorskip("rtde_receive")

TWIST = [0.04, -0.02, 0.01, 0.0, 0.0, 0.0]
"""Commanded TCP speed, m/s (translation only: the orientation must stay put)."""
ACCEL_M_S2 = 0.25


def _tcp_track(record: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Monotonic times (s), positions (m) and quaternions xyzw of every recorded tick."""
    messages = read_messages(record, ["/robot/tcp_pose"]).messages
    t = np.array([m.monotonic_ns for m in messages]) / 1e9
    pos = np.array([[m.message["pose"]["position"][k] for k in "xyz"] for m in messages])
    quat = np.array([[m.message["pose"]["orientation"][k] for k in "xyzw"] for m in messages])
    return t, pos, quat


@pytest.mark.parametrize("controller", ["cb3", "e-series"])
def test_speedl_ramps_holds_and_is_recorded(controller: str, tmp_path: Path) -> None:
    record = tmp_path / "speedl.mcap"
    dt = CONTROLLERS[controller].control_period_s
    with running_mock("--controller", controller, "--record", str(record)) as mock:
        control = rtde_control.RTDEControlInterface(mock.host)
        receive = rtde_receive.RTDEReceiveInterface(mock.host)
        try:
            start_pose = np.array(receive.getActualTCPPose())
            assert control.speedL(TWIST, ACCEL_M_S2, 0.0)
            deadline = time.monotonic() + TIMEOUT_UNIT_S  # ramp (0.18 s) then constant speed
            while not np.allclose(receive.getTargetTCPSpeed(), TWIST, rtol=0, atol=1e-9):
                assert time.monotonic() < deadline, receive.getTargetTCPSpeed()
                time.sleep(0.01)
            time.sleep(0.3)  # some ticks at constant speed
            line_pose = np.array(receive.getActualTCPPose())
            assert control.speedStop(2.0)  # stopj: joint space, leaves the line
            deadline = time.monotonic() + TIMEOUT_UNIT_S
            while receive.getTargetQd() != [0.0] * 6:
                assert time.monotonic() < deadline, "speedStop did not stop the arm"
                time.sleep(0.01)
            end_pose = np.array(receive.getActualTCPPose())
            control.stopScript()
        finally:
            control.disconnect()
            receive.disconnect()
    speedl = [c for c in read_commands(record) if c.command == "speedL"]
    assert speedl and speedl[0].q_rad == tuple(TWIST)
    assert "runtime_error" not in mock.stderr_text()
    # straight along the twist, orientation unchanged, until speedStop
    moved = line_pose[:3] - start_pose[:3]
    direction = np.array(TWIST[:3]) / np.linalg.norm(TWIST[:3])
    ramp_m = float(np.linalg.norm(TWIST[:3])) ** 2 / (2 * ACCEL_M_S2)  # distance of the ramp
    assert float(moved @ direction) > ramp_m
    np.testing.assert_allclose(np.cross(moved, direction), 0.0, atol=1e-6)
    # the same rotation (at a half turn, r and -r are one rotation: compare matrices)
    np.testing.assert_allclose(rotvec_to_matrix(line_pose[3:]), rotvec_to_matrix(start_pose[3:]),
                               atol=1e-6)  # fmt: skip
    assert float((end_pose[:3] - line_pose[:3]) @ direction) > 0  # it stopped further on
    events = read_messages(record, ["/events"]).messages
    stop_ns = min(m.monotonic_ns for m in events if m.message["name"] == "command"
                  and m.message["message"] == "speedStop")  # fmt: skip
    t, pos, quat = _tcp_track(record)
    keep = t < stop_ns / 1e9 - 0.1  # a tick stamped before the stop may run after it arrived
    t, pos, quat = t[keep], pos[keep], quat[keep]
    np.testing.assert_allclose(np.abs(quat @ quat[0]), 1.0, atol=1e-9)
    # each tick integrates one period; a loaded machine may make the mock skip ticks
    # (tick_overrun): differentiate across consecutive ticks only
    step = np.isclose(np.diff(t), dt, rtol=1e-6, atol=0)
    assert step.mean() > 0.8
    speed = np.diff(pos, axis=0) / dt
    along = speed @ direction
    assert np.max(along[step]) == pytest.approx(np.linalg.norm(TWIST[:3]), rel=1e-6)
    ramp = np.linalg.norm(np.diff(speed, axis=0), axis=1) / dt
    moving = (along > 1e-9) & step
    assert np.max(ramp[moving[1:] & moving[:-1]]) <= ACCEL_M_S2 * (1 + 1e-6)
