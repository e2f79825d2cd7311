"""python-urx 0.11.0, unmodified, moving the mock (its own process) through 30002.

python-urx 0.11.0 (the last release on PyPI) recognises the robot mode data of CB3 3.0-3.1
(38 bytes) and 3.2-3.4 (46 bytes) only. A 3.5+ or 5.x controller sends 47 bytes (UR's client
interface guide); urx then parses it with its pre-3.0 layout, takes robot mode 0 for "running",
sees 7 (RUNNING) and raises ``RobotException("Robot stopped")`` from every ``wait=True`` move,
after the robot has moved. That is urx's bug against real controllers too (python-urx issues
#109 and #112; fixed on its master branch, not released), and the mock reproduces it at its
default 3.15 / 5.15. ``urtraj mock --software-version 3.4.5`` emulates a CB3 3.4 controller, the
newest urx 0.11.0 understands: then ``getj``, ``getl``, ``movej``/``movel`` with ``wait=True``,
``is_program_running`` and the secondary monitor's state all work.

``urx.Robot`` (the math3d wrapper of ``urx.urrobot.URRobot``) calls ``PoseVector.tolist()`` in
``getl`` and iterates a PoseVector in ``movel``: both fail with math3d 4.0.0 whatever the
controller, and math3d 3.x does not import on Python >= 3.10 (``collections.Iterable``). The
tests therefore use ``URRobot``, urx's own controller interface, which needs no math3d.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from planner.controllers import CONTROLLERS
from planner.kinematics import tcp_pose_rotvec

from .mockproc import REPO_ROOT, TIMEOUT_UNIT_S, fresh_host, running_mock

TARGET_Q_RAD = (0.3, -1.2, 1.4, -1.5, -1.6, 0.2)
LINEAR_STEP_M = (0.02, 0.0, -0.01)

URX_MOVES = """
import json, sys, time
from urx.urrobot import RobotException, URRobot
robot = URRobot(sys.argv[1])
out = {}
def attempt(name, call):
    try:
        out[name] = call()
    except RobotException as exc:
        out[name] = f"RobotException: {exc}"
    deadline = time.monotonic() + 10.0
    while robot.is_program_running() and time.monotonic() < deadline:
        robot.secmon.wait()  # a move that raised may still be running: let it end
try:
    out["getj_before"] = robot.getj()
    attempt("movej", lambda: robot.movej(json.loads(sys.argv[2]), acc=1.4, vel=1.0, wait=True))
    robot.secmon.wait()
    out["getj_after"] = robot.getj(wait=True)
    start = robot.getl(wait=True)
    out["movel_target"] = [v + d for v, d in zip(start, json.loads(sys.argv[3]) + [0, 0, 0])]
    attempt("movel", lambda: robot.movel(out["movel_target"], acc=0.5, vel=0.2, wait=True))
    out["getl_after"] = robot.getl(wait=True)
    out["program_running"] = robot.is_program_running()
    mode = robot.secmon.get_all_data(wait=True)["RobotModeData"]
    out["mode"] = {k: mode[k] for k in ("size", "robotMode", "isProgramRunning",
                                        "isSecurityStopped", "isPowerOnRobot")}
    print(json.dumps(out))
finally:
    robot.close()
"""


def _run_urx(tmp_path: Path, host: str) -> dict:  # type: ignore[type-arg]
    probe = tmp_path / "urx_moves.py"
    probe.write_text(URX_MOVES)
    done = subprocess.run(
        [sys.executable, str(probe), host, json.dumps(TARGET_Q_RAD), json.dumps(LINEAR_STEP_M)],
        capture_output=True, text=True, timeout=6 * TIMEOUT_UNIT_S,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def test_python_urx_moves_and_waits_on_a_3_4_controller(tmp_path: Path) -> None:
    robot = CONTROLLERS["cb3"].default_robot
    with running_mock("--controller", "cb3", "--software-version", "3.4.5") as mock:
        out = _run_urx(tmp_path, mock.host)
    assert "not_modelled: the real-time interface layout of 3.4" in mock.stderr_text()
    assert out["mode"] == {"size": 46, "robotMode": 7, "isProgramRunning": False,
                           "isSecurityStopped": False, "isPowerOnRobot": True}  # fmt: skip
    # movej(wait=True) returned getj() once the program ended at the target
    np.testing.assert_allclose(out["movej"], TARGET_Q_RAD, atol=1e-9)
    np.testing.assert_allclose(out["getj_after"], TARGET_Q_RAD, atol=1e-9)
    # movel(wait=True): urx rounds the pose to 6 decimals; the mock reaches what it was sent
    sent = np.round(out["movel_target"], 6)
    np.testing.assert_allclose(out["movel"], sent, atol=1e-9)
    np.testing.assert_allclose(out["getl_after"], sent, atol=1e-9)
    start = tcp_pose_rotvec(robot, TARGET_Q_RAD)
    np.testing.assert_allclose(np.subtract(out["getl_after"][:3], start[:3]), LINEAR_STEP_M,
                               atol=1e-6)  # fmt: skip
    assert out["program_running"] is False


@pytest.mark.parametrize("controller", ["cb3", "e-series"])
def test_python_urx_wait_fails_on_3_5_and_later_as_on_a_real_controller(
    controller: str, tmp_path: Path
) -> None:
    """urx 0.11.0's own bug, reproduced: the arm moves, the waiting call raises."""
    with running_mock("--controller", controller) as mock:
        out = _run_urx(tmp_path, mock.host)
    assert out["mode"]["size"] == 47 and out["mode"]["robotMode"] == 7
    assert out["movej"] == "RobotException: Robot stopped"
    assert out["movel"] == "RobotException: Robot stopped"
    np.testing.assert_allclose(out["getj_after"], TARGET_Q_RAD, atol=1e-9)  # it moved there
    sent = np.round(out["movel_target"], 6)
    np.testing.assert_allclose(out["getl_after"], sent, atol=1e-9)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--controller", "cb3", "--software-version", "5.15.0"],
         "--software-version 5.15.0: the cb3 controller runs 3.x software"),
        (["--controller", "e-series", "--software-version", "3.4.5"],
         "--software-version 3.4.5: the e-series controller runs 5.x software"),
        (["--controller", "cb3", "--software-version", "3.1.0"],
         "--software-version 3.1.0: client-interface layouts are implemented from 3.2 on (CB3) "
         "and for 5.x"),
        (["--software-version", "3.x"],
         "--software-version '3.x': expected X.Y.Z or X.Y.Z.BUILD (digits)"),
    ],
)  # fmt: skip
def test_software_version_errors_are_one_line(args: list[str], message: str) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "mocks", "--host", fresh_host(), *args], cwd=REPO_ROOT,
        capture_output=True, text=True, timeout=2 * TIMEOUT_UNIT_S,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [f"urtraj mock: {message}"]
