"""Every RTDEControlInterface command of ur_rtde 1.6.5 against the mock: emulated or refused.

The real ur_rtde client talks to the mock running as its own process (:mod:`tests.mockproc`).
Emulated calls are checked against the planner (kinematics) and the recording (motion point by
point); refused calls must return False or raise and leave a ``runtime_error`` event (ERROR),
never succeed silently. The command table is :mod:`mocks.urrtde_commands`.
"""

from __future__ import annotations

import contextlib
import math
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drivers.wire.mcap_reader import read_commands, read_messages
from mocks.controller import HOME_Q_RAD
from mocks.motion import trapezoid_fraction
from mocks.urrtde_commands import COMMANDS, IS_STEADY_WINDOW_S
from planner.ik import ik_nearest
from planner.kinematics import tcp_pose_rotvec
from planner.robot import UR5E
from planner.so3 import matrix_to_rotvec, pose_rotvec_to_matrix

from .mockproc import TIMEOUT_UNIT_S, running_mock

rtde_control = pytest.importorskip("rtde_control")
rtde_receive = pytest.importorskip("rtde_receive")

WAYPOINTS = [[0.2, -1.4, 1.5, -1.6, -1.5, 0.1], [0.4, -1.3, 1.4, -1.7, -1.4, 0.3],
             [0.3, -1.3, 1.4, -1.7, -1.4, 0.5]]  # fmt: skip
"""Joint waypoints (rad) with at most 6 significant digits (ur_rtde prints them so)."""


def wait_for(condition, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


def events(record: Path, kind: str) -> list[str]:
    return [m.message["message"] for m in read_messages(record, ["/events"]).messages
            if m.message["name"] == kind]  # fmt: skip


def fails(call: Any) -> bool:
    """True when a ur_rtde call failed: it raised RuntimeError or returned False / []."""
    try:
        result = call()
    except RuntimeError:
        return True
    return result is False or (isinstance(result, list) and result == [])


def joint_states(record: Path) -> np.ndarray:
    """Recorded ``actual_q`` of every tick, (N, 6) rad."""
    msgs = read_messages(record, ["/robot/joint_states"]).messages
    return np.array([m.message["actual_q_rad"] for m in msgs])


def compose(a: list[float], b: list[float]) -> np.ndarray:
    """Pose (6,) of ``a * b`` (UR poses, m and rad)."""
    t = pose_rotvec_to_matrix(a) @ pose_rotvec_to_matrix(b)
    return np.concatenate([t[:3, 3], matrix_to_rotvec(t[:3, :3])])


def pose_error(p: list[float] | np.ndarray, q: list[float] | np.ndarray) -> float:
    """Largest difference of the two poses' 4x4 matrices (rotation vectors as rotations)."""
    tp, tq = pose_rotvec_to_matrix(np.asarray(p)), pose_rotvec_to_matrix(np.asarray(q))
    return float(np.abs(tp - tq).max())


def assert_same_pose(p: list[float] | np.ndarray, q: list[float] | np.ndarray, tol: float) -> None:
    """Same position and orientation (rotation vectors compared as rotations)."""
    assert pose_error(p, q) < tol, f"{list(p)} != {list(q)}"


def movej_duration_s(q0: np.ndarray, q1: np.ndarray, v: float, a: float) -> float:
    """Rest-to-rest duration of the mock's movej (leading joint trapezoid), s."""
    distance = float(np.max(np.abs(q1 - q0)))
    t = 0.0
    while not trapezoid_fraction(t, distance, v, a)[1]:
        t += 0.002
    return t


@contextlib.contextmanager
def session(tmp_path: Path) -> Iterator[tuple[Any, Any]]:
    """The mock (e-Series, recording to ``tmp_path/rec.mcap``, saving uploaded programs to
    ``tmp_path/programs``) with a control and a receive interface; the recording is complete
    once the block has ended."""
    with running_mock("--controller", "e-series", "--record", str(tmp_path / "rec.mcap"),
                      "--save-programs", str(tmp_path / "programs")) as mock:  # fmt: skip
        receive = rtde_receive.RTDEReceiveInterface(mock.host)
        control = rtde_control.RTDEControlInterface(mock.host)
        try:
            yield control, receive
        finally:
            control.stopScript()
            control.disconnect()
            receive.disconnect()


def test_every_command_of_the_uploaded_script_is_in_the_table(tmp_path: Path) -> None:
    programs = tmp_path / "programs"
    with session(tmp_path) as (control, _):
        (script,) = [p.read_text() for p in programs.glob("program_*.script")]
        ids = {int(x) for x in re.findall(r"\bcmd == (\d+)", script)}
        assert len(ids) > 50  # the real 1.6.5 script, not an abridged one
        assert ids - {254} <= set(COMMANDS)  # 254 is the script's internal contact command


def test_movej_path_with_blends_moves_through_every_waypoint(tmp_path: Path) -> None:
    record = tmp_path / "rec.mcap"
    with session(tmp_path) as (control, receive):
        path = [w + [1.0, 2.0, 0.02] for w in WAYPOINTS[:-1]] + [WAYPOINTS[-1] + [1.0, 2.0, 0.0]]
        q0 = np.array(receive.getActualQ())
        starts = [q0.tolist()] + WAYPOINTS[:-1]
        expected_s = sum(
            movej_duration_s(np.array(a), np.array(b), 1.0, 2.0)
            for a, b in zip(starts, WAYPOINTS, strict=True)
        )
        t0 = time.monotonic()
        assert control.moveJ(path)
        elapsed_s = time.monotonic() - t0
        assert elapsed_s > 0.9 * expected_s, f"moveJ(path) returned after {elapsed_s:.2f} s"
        # the move is done; the receive interface's latest package may be one tick older
        wait_for(lambda: receive.getActualQ() == WAYPOINTS[-1], TIMEOUT_UNIT_S,
                 "actual_q at the last waypoint")  # fmt: skip
    recorded = [c for c in read_commands(record) if c.command == "moveJ_path"]
    assert [list(c.q_rad) for c in recorded] == WAYPOINTS  # point by point, as sent
    assert [c.extra["blend"] for c in recorded] == [0.02, 0.02, 0.0]
    assert [c.extra["path_index"] for c in recorded] == [0, 1, 2]
    states = joint_states(record)
    for w in WAYPOINTS:  # the arm passes through each waypoint (blends are approximated)
        assert np.abs(states - w).max(axis=1).min() < 1e-12
    logged = [m.message for m in read_messages(record, ["/events"]).messages]
    warnings = [(m["level"], m["message"]) for m in logged
                if m["name"] == "not_modelled" and "movePath" in m["message"]]  # fmt: skip
    assert warnings == [(3, "movePath: blend radii 0.02 m at 2 of 3 waypoints are not rounded: "
                            "the arm stops at every waypoint (mocks.move_path)")]  # fmt: skip


def test_movel_path_and_async_path_progress(tmp_path: Path) -> None:
    record = tmp_path / "rec.mcap"
    with session(tmp_path) as (control, receive):
        assert control.moveJ(WAYPOINTS[1], 1.0, 2.0)
        start = np.array(receive.getActualTCPPose())
        # as ur_rtde prints them into the script: 6 significant digits
        poses = [np.array([float(f"{v:.6g}") for v in start + d])
                 for d in ([0.03, 0.0, 0.0, 0, 0, 0], [0.03, 0.03, 0.02, 0, 0, 0])]  # fmt: skip
        assert control.moveL([p.tolist() + [0.25, 1.2, 0.01] for p in poses])
        # the receive interface's latest package may be a tick or two older than the DONE
        wait_for(lambda: pose_error(receive.getActualTCPPose(), poses[-1]) < 1e-9,
                 TIMEOUT_UNIT_S, "actual_TCP_pose at the last waypoint")  # fmt: skip
        # asynchronous: returns at once, the progress register follows the waypoints
        assert control.moveJ([w + [1.0, 2.0, 0.0] for w in WAYPOINTS], True)
        wait_for(lambda: control.getAsyncOperationProgress() >= 0, TIMEOUT_UNIT_S, "progress")
        seen = set()
        deadline = time.monotonic() + 2 * TIMEOUT_UNIT_S
        while (progress := control.getAsyncOperationProgress()) >= 0:
            seen.add(progress)
            assert time.monotonic() < deadline
            time.sleep(0.005)
        assert seen >= {1, 2} and seen <= {0, 1, 2}
        # the move is done; the receive interface's latest package may be one tick older
        wait_for(lambda: receive.getActualQ() == WAYPOINTS[-1], TIMEOUT_UNIT_S,
                 "actual_q at the last waypoint")  # fmt: skip
    recorded = [c for c in read_commands(record) if c.command == "moveL_path"]
    assert [list(c.q_rad) for c in recorded] == [p.tolist() for p in poses]
    states = joint_states(record)
    tcp = tcp_pose_rotvec(UR5E, states)
    for p in poses:
        assert np.linalg.norm(tcp[:, :3] - p[:3], axis=1).min() < 1e-9


def test_inverse_and_forward_kinematics_with_the_tcp(tmp_path: Path) -> None:
    record = tmp_path / "rec.mcap"
    with session(tmp_path) as (control, receive):
        q = np.array(WAYPOINTS[2])
        pose = tcp_pose_rotvec(UR5E, q)
        # getForwardKinematics(q): the script reads its TCP from input_double_register_6..11,
        # which ur_rtde leaves as the previous command wrote them (here poseTrans' p_from_to)
        assert control.poseTrans([0.0] * 6, [0.0] * 6) == [0.0] * 6
        np.testing.assert_allclose(control.getForwardKinematics(q.tolist()), pose, atol=1e-12)
        offset = [0.0, 0.0, 0.1, 0.0, 0.0, 0.0]
        np.testing.assert_allclose(control.poseTrans(pose.tolist(), offset),
                                   compose(pose.tolist(), offset), atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(control.getForwardKinematics(q.tolist()),
                                   compose(pose.tolist(), offset), atol=1e-12)  # fmt: skip
        home_pose = tcp_pose_rotvec(UR5E, np.array(HOME_Q_RAD))
        np.testing.assert_allclose(control.getForwardKinematics(), home_pose, atol=1e-12)
        # IK near the current joints and near a reference in another branch
        q_ik = control.getInverseKinematics(pose.tolist())
        assert_same_pose(tcp_pose_rotvec(UR5E, np.array(q_ik)), pose, 1e-6)
        np.testing.assert_allclose(q_ik, ik_nearest(UR5E, pose, np.array(HOME_Q_RAD)), atol=1e-12)
        q_far = [q[0] + math.pi, -q[1] - math.pi, -q[2], q[3], -q[4], q[5]]
        q_branch = control.getInverseKinematics(pose.tolist(), q_far, 1e-10, 1e-10)
        np.testing.assert_allclose(q_branch, ik_nearest(UR5E, pose, np.array(q_far)), atol=1e-12)
        assert np.abs(np.array(q_branch) - q_ik).max() > 0.5  # another branch was chosen
        assert_same_pose(tcp_pose_rotvec(UR5E, np.array(q_branch)), pose, 1e-6)
        assert control.getInverseKinematicsHasSolution(pose.tolist())
        assert not control.getInverseKinematicsHasSolution([2.0, 0.0, 0.3, 0.0, 3.14, 0.0])
        # a TCP offset: getTCPOffset, FK, IK and actual_TCP_pose all use it
        tcp = [0.01, -0.02, 0.15, 0.1, -0.2, 0.3]
        assert control.setTcp(tcp)
        np.testing.assert_allclose(control.getTCPOffset(), tcp, atol=0)
        here = np.array(receive.getActualQ())
        expected = compose(tcp_pose_rotvec(UR5E, here).tolist(), tcp)
        assert_same_pose(control.getForwardKinematics(), expected, 1e-12)
        wait_for(lambda: np.allclose(receive.getActualTCPPose(), expected, atol=1e-12),
                 TIMEOUT_UNIT_S, "actual_TCP_pose with the TCP")  # fmt: skip
        target = compose(pose.tolist(), tcp)
        q_tcp = control.getInverseKinematics(target.tolist())
        assert_same_pose(
            compose(tcp_pose_rotvec(UR5E, np.array(q_tcp)).tolist(), tcp), target, 1e-6
        )
        assert control.moveJ_IK(target.tolist(), 1.0, 2.0)
        # the receive interface's latest package may be one tick older than the move's end
        wait_for(lambda: pose_error(receive.getActualTCPPose(), target) < 1e-9,
                 TIMEOUT_UNIT_S, "actual_TCP_pose at the moveJ_IK target")  # fmt: skip
        # no solution: get_inverse_kin fails the script, the call raises, an ERROR event remains
        assert fails(lambda: control.getInverseKinematics([2.0, 0.0, 0.3, 0.0, 3.14, 0.0]))
        assert not control.isProgramRunning()
        # with an all-zero tcp_offset ur_rtde 1.6.5 sends getForwardKinematics(q, tcp_offset) in
        # its 6-value recipe: the package is dropped, the script fails, the call raises
        # instead of hanging
        assert control.reuploadScript()
        wait_for(control.isProgramRunning, TIMEOUT_UNIT_S, "script re-upload")
        np.testing.assert_allclose(control.getForwardKinematics(q.tolist(), tcp),
                                   compose(pose.tolist(), tcp), atol=1e-12)  # fmt: skip
        assert fails(lambda: control.getForwardKinematics(q.tolist(), [0.0] * 6))
    ik_error, fk_error = events(record, "runtime_error")
    assert "get_inverse_kin: no solution" in ik_error
    assert "command package was dropped" in fk_error


def test_is_steady_and_triggered_protective_stop(tmp_path: Path) -> None:
    record = tmp_path / "rec.mcap"
    with session(tmp_path) as (control, receive):
        time.sleep(IS_STEADY_WINDOW_S)
        assert control.isSteady()
        assert control.moveJ(WAYPOINTS[0], 0.5, 1.0, True)
        time.sleep(0.1)
        assert not control.isSteady()  # moving
        wait_for(lambda: receive.getActualQ() == WAYPOINTS[0], 2 * TIMEOUT_UNIT_S, "async moveJ")
        wait_for(control.isSteady, TIMEOUT_UNIT_S, "steady after the move")
        assert receive.getSafetyMode() == 1
        control.triggerProtectiveStop()
        wait_for(receive.isProtectiveStopped, TIMEOUT_UNIT_S, "protective stop")
        assert receive.getSafetyMode() == 3
        assert not control.moveJ(WAYPOINTS[1], 1.0, 1.0)  # refused while protective-stopped
        assert receive.getActualQ() == WAYPOINTS[0]
    (stop,) = events(record, "protective_stop")
    assert "triggerProtectiveStop" in stop


def test_torques_payload_and_force_mode(tmp_path: Path) -> None:
    record = tmp_path / "rec.mcap"
    with session(tmp_path) as (control, receive):
        control.getJointTorques()
        time.sleep(0.02)  # real-time getter: the answer is in the registers one package later
        assert control.getJointTorques() == [0.0] * 6
        assert control.setPayload(1.5, [0.0, 0.01, 0.05])
        wait_for(lambda: receive.getPayload() == 1.5, TIMEOUT_UNIT_S, "payload")
        assert receive.getPayloadCog() == [0.0, 0.01, 0.05]
        control.getStepTime()
        time.sleep(0.02)
        assert control.getStepTime() == pytest.approx(0.002, abs=0)
        frame, wrench, limits = [0.0] * 6, [0.0, 0.0, -5.0, 0.0, 0.0, 0.0], [2.0, 2.0, 1.5, 1, 1, 1]
        for _ in range(50):
            t0 = control.initPeriod()
            assert control.forceMode(frame, [0, 0, 1, 0, 0, 0], wrench, 2, limits)
            control.waitPeriod(t0)
        assert control.forceModeSetDamping(0.1)
        assert control.forceModeStop()
        assert control.isProgramRunning()
    forces = [c for c in read_commands(record) if c.command == "forceMode"]
    assert len(forces) == 50
    assert forces[0].extra["wrench"] == wrench and forces[0].extra["limits"] == limits
    assert forces[0].extra["selection_vector"] == [0, 0, 1, 0, 0, 0]
    warnings = events(record, "not_modelled")
    assert any("getJointTorques" in w for w in warnings)
    assert any("forceMode" in w for w in warnings)
    assert not events(record, "runtime_error")


def test_refused_commands_fail_and_leave_an_error_event(tmp_path: Path) -> None:
    record = tmp_path / "rec.mcap"
    with session(tmp_path) as (control, receive):
        refused = [("teachMode", control.teachMode),
                   ("freedriveMode", lambda: control.freedriveMode([1] * 6, [0.0] * 6)),
                   ("jogStart", lambda: control.jogStart([0.01, 0, 0, 0, 0, 0]))]  # fmt: skip
        for name, call in refused:
            assert call() is False, name
            assert not control.isProgramRunning()
            assert receive.getActualQ() == list(HOME_Q_RAD)
            assert control.reuploadScript()
            wait_for(control.isProgramRunning, TIMEOUT_UNIT_S, "script re-upload")
        assert fails(control.getJacobian)  # a placeholder in 1.6.5's script: refused
    errors = events(record, "runtime_error")
    for name, _ in refused:
        assert any(name in e for e in errors), name
    assert not events(record, "unsupported")
