"""Blend radii the mock does not round are never a silent success: a URScript program's
``movej``/``movel`` with ``r > 0`` leaves one WARNING ``not_modelled`` event per function (the
ur_rtde path moves are covered in ``tests/test_mock_ur_rtde_commands.py``)."""

from __future__ import annotations

import socket
import time

from .mockproc import TIMEOUT_UNIT_S, running_mock

PROGRAM = """def blended():
  movej([0.1, -1.5, 1.5, -1.5, -1.5, 0.0], a=3.0, v=2.0, r=0.01)
  movej([0.2, -1.5, 1.5, -1.5, -1.5, 0.0], a=3.0, v=2.0, r=0.02)
  movej([0.2, -1.4, 1.5, -1.5, -1.5, 0.0], a=3.0, v=2.0, r=0)
  movel(p[-0.45, -0.15, 0.45, 0, 3.14159, 0], a=1.0, v=0.2, r=0.005)
end
"""


def test_script_blend_radii_leave_a_warning_per_function() -> None:
    with running_mock("--controller", "e-series") as mock:
        with socket.create_connection((mock.host, 30002), timeout=TIMEOUT_UNIT_S) as sock:
            sock.sendall(PROGRAM.encode())
            deadline = time.monotonic() + 4 * TIMEOUT_UNIT_S
            while "program_stop: blended" not in mock.stderr_text():
                assert time.monotonic() < deadline, mock.stderr_text()[-2000:]
                time.sleep(0.02)
    log = mock.stderr_text()
    warnings = [line.split("not_modelled: ", 1)[1] for line in log.splitlines()
                if "WARNING not_modelled: blended:" in line]  # fmt: skip
    assert warnings == [
        "blended: movej blend radius r=0.01 m is not rounded: the arm stops at each waypoint "
        "(the controller would blend within r; later blends of this function are not reported)",
        "blended: movel blend radius r=0.005 m is not rounded: the arm stops at each waypoint "
        "(the controller would blend within r; later blends of this function are not reported)",
    ]
