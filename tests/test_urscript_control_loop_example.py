"""UR's RTDE control-loop example against the mock: its program (``rtde_control_loop.urp``,
written as ``tests/data/rtde_control_loop.script``) and its client logic
(``examples/example_control_loop.py`` of UniversalRobots/RTDE_Python_Client_Library).

UR's ``rtde`` package is not published on PyPI (neither ``rtde`` nor ``ur_rtde_client``
exists there; ``ur-rtde`` is SDU's ur_rtde), so the client loop below is the example's loop
line for line over the project's RTDE client (:class:`drivers.stream.rtde_client.RtdeClient`)
with the example's recipes (``control_loop_configuration.xml``: state = target_q, target_qd,
output_int_register_0; setp = input_double_register_0..5; watchdog = input_int_register_0),
the same output rate (the library's default, 125 Hz) and the same handshake.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from drivers.stream.program_upload import send_script
from drivers.stream.rtde_client import RtdeClient
from planner.controllers import get_generation
from planner.kinematics import forward_kinematics
from urscript.pose_math import pose_to_matrix, rotation_angle

from .mockproc import TIMEOUT_UNIT_S, dashboard_command, running_mock

PROGRAM = (Path(__file__).parent / "data" / "rtde_control_loop.script").read_text()
SETP1 = [-0.12, -0.43, 0.14, 0, 3.11, 0.04]  # the example's two setpoints (m, rotation vector)
SETP2 = [-0.12, -0.51, 0.21, 0, 3.11, 0.04]
STATE = ["target_q", "target_qd", "output_int_register_0"]
SETP = [f"input_double_register_{i}" for i in range(6)]
WATCHDOG = ["input_int_register_0"]


def _pose_error(q: object, pose: list[float], controller: str = "cb3") -> tuple[float, float]:
    """Position (m) and orientation (rad) error of the ``controller``'s default arm's flange at
    ``q`` from ``pose``."""
    robot = get_generation(controller).default_robot
    reached = forward_kinematics(robot, np.asarray(q, dtype=float))
    wanted = pose_to_matrix(pose)
    position_m = float(np.linalg.norm(reached[:3, 3] - wanted[:3, 3]))
    return position_m, rotation_angle(wanted[:3, :3].T @ reached[:3, :3])


@pytest.mark.parametrize("controller", ["cb3", "e-series"])
def test_example_client_alternates_setpoints_and_the_robot_reaches_each(controller: str) -> None:
    """At 125 Hz and at 500 Hz: a movel's ticks (IK every tick) fit the control period, and
    the client's watchdog kicks are read every tick (at 500 Hz the closed-form IK of all
    eight branches per tick overran the period and the watchdog expired)."""
    confirmed: list[tuple[list[float], object]] = []
    with running_mock("--controller", controller) as mock:
        with RtdeClient(mock.host) as con:
            con.controller_version()
            con.setup_outputs(STATE, 125.0)
            setp_recipe = con.setup_inputs(SETP)
            watchdog_recipe = con.setup_inputs(WATCHDOG)
            setp = dict.fromkeys(SETP, 0.0)
            watchdog: dict[str, object] = {"input_int_register_0": 0}
            con.start()
            send_script(mock.host, PROGRAM)
            # the example's control loop, until three moves are confirmed
            move_completed = True
            new_setp: list[float] = []
            deadline = time.monotonic() + 8 * TIMEOUT_UNIT_S
            while len(confirmed) < 3 and time.monotonic() < deadline:
                state = con.receive()
                if move_completed and state["output_int_register_0"] == 1:
                    move_completed = False
                    new_setp = SETP1 if [setp[n] for n in SETP] == SETP2 else SETP2
                    setp = dict(zip(SETP, new_setp, strict=True))
                    con.send(setp_recipe, setp)
                    watchdog["input_int_register_0"] = 1
                elif not move_completed and state["output_int_register_0"] == 0:
                    confirmed.append((new_setp, state["target_q"]))
                    move_completed = True
                    watchdog["input_int_register_0"] = 0
                con.send(watchdog_recipe, watchdog)  # kick the watchdog
            assert dashboard_command(mock.host, "programState").startswith("PLAYING")
    assert [s for s, _ in confirmed] == [SETP2, SETP1, SETP2], mock.stderr_text()[-2000:]
    assert "tick_overrun" not in mock.stderr_text(), mock.stderr_text()[-2000:]
    for target, q in confirmed:
        position_m, orientation_rad = _pose_error(q, target, controller)
        assert position_m < 1e-6 and orientation_rad < 1e-6, (target, position_m, orientation_rad)


def test_a_silent_client_pauses_the_program_and_play_resumes_the_move() -> None:
    """Watchdog action "PAUSE": the program pauses (not stops) when the kicks stop; play
    resumes it and the interrupted move still reaches its pose."""
    with running_mock("--controller", "cb3") as mock:
        with RtdeClient(mock.host) as con:
            con.setup_outputs(STATE + ["runtime_state"], 125.0)
            setp_recipe = con.setup_inputs(SETP)
            watchdog_recipe = con.setup_inputs(WATCHDOG)
            con.start()
            send_script(mock.host, PROGRAM)
            deadline = time.monotonic() + 2 * TIMEOUT_UNIT_S
            while con.receive()["output_int_register_0"] != 1:
                con.send(watchdog_recipe, {"input_int_register_0": 0})
                assert time.monotonic() < deadline
            con.send(setp_recipe, dict(zip(SETP, SETP2, strict=True)))
            con.send(watchdog_recipe, {"input_int_register_0": 1})
            # now silent: the 1 Hz watchdog expires about 1 s later, mid-move
            deadline = time.monotonic() + 2 * TIMEOUT_UNIT_S
            while (state := con.receive())["runtime_state"] != 4:  # PAUSED
                assert state["runtime_state"] == 2, state  # PLAYING until then, never STOPPED
                assert time.monotonic() < deadline
            paused_q = state["target_q"]
            assert _pose_error(paused_q, SETP2)[0] > 1e-3  # paused before the goal
            for _ in range(20):  # paused: the arm holds still
                assert con.receive()["target_q"] == paused_q
            con.send(watchdog_recipe, {"input_int_register_0": 1})
            assert dashboard_command(mock.host, "play").startswith("Starting program")
            deadline = time.monotonic() + 4 * TIMEOUT_UNIT_S
            while (state := con.receive())["output_int_register_0"] != 0:
                con.send(watchdog_recipe, {"input_int_register_0": 1})
                assert time.monotonic() < deadline, state
            assert state["runtime_state"] == 2
            assert _pose_error(state["target_q"], SETP2)[0] < 1e-6


def test_an_unknown_function_is_refused_before_the_program_starts() -> None:
    """As the controller's compiler: the line and the name, and the program never runs."""
    program = 'def uses_unknown():\n  textmsg("started")\n  sync()\n  set_tool_voltage(24)\nend\n'
    with running_mock("--controller", "cb3") as mock:
        send_script(mock.host, program)
        deadline = time.monotonic() + 2 * TIMEOUT_UNIT_S
        while "script_error" not in mock.stderr_text():
            assert time.monotonic() < deadline, mock.stderr_text()[-2000:]
            time.sleep(0.05)
        assert dashboard_command(mock.host, "programState").startswith("STOPPED")
    log = mock.stderr_text()
    assert "uses_unknown: line 4: undefined function 'set_tool_voltage'" in log
    assert "started" not in log and "program_start" not in log
