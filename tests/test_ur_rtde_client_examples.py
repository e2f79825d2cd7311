"""UR's own RTDE Python client, its examples unchanged, against the mock (its own process).

UR's client (UniversalRobots/RTDE_Python_Client_Library, package ``rtde``) is not on PyPI: pip
finds no distribution called ``rtde`` (nor ``ur-rtde-client``, ``urrtde``, ``rtde-client``), and
UR ships it from GitHub. It is not vendored here. Point ``URTRAJ_UR_RTDE_CLIENT`` at a checkout
of it to run these tests; without one they are skipped with that reason (the same recipes and
types are exercised with the project's client in ``tests/test_urscript_control_loop_example.py``
and the field-table tests).

* ``examples/record.py`` with UR's full ``record_configuration.xml``, 500 samples;
* ``examples/example_control_loop.py`` (its host is ``localhost``, so this mock binds
  127.0.0.1) with its program, ``rtde_control_loop.urp`` written as
  ``tests/data/rtde_control_loop.script``: two setpoints confirmed, then the client is stopped
  and the program's RTDE watchdog pauses it.
"""

from __future__ import annotations

import csv
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from .mockproc import TIMEOUT_UNIT_S, running_mock

CLIENT = Path(os.environ.get("URTRAJ_UR_RTDE_CLIENT", "/nonexistent"))
EXAMPLES = CLIENT / "examples"
PROGRAM = Path(__file__).parent / "data" / "rtde_control_loop.script"
pytestmark = pytest.mark.skipif(
    not (EXAMPLES / "record.py").is_file(),
    reason="UR's RTDE Python client is not on PyPI; set URTRAJ_UR_RTDE_CLIENT to a checkout of "
    "UniversalRobots/RTDE_Python_Client_Library to run its examples against the mock",
)


def _client_env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(CLIENT)}


@pytest.mark.parametrize("controller", ["cb3", "e-series"])
def test_record_py_with_urs_full_configuration(controller: str, tmp_path: Path) -> None:
    out = tmp_path / "robot_data.csv"
    with running_mock("--controller", controller) as mock:
        done = subprocess.run(
            [sys.executable, "record.py", "--host", mock.host, "--samples", "500",
             "--frequency", "500", "--output", str(out)],
            cwd=EXAMPLES, env=_client_env(), capture_output=True, text=True,
            timeout=6 * TIMEOUT_UNIT_S,
        )  # fmt: skip
    assert done.returncode == 0, done.stderr
    with out.open() as f:
        rows = list(csv.reader(f, delimiter=" "))
    assert 499 <= len(rows) - 1 <= 500  # record.py counts its first sample from 1
    assert "timestamp" in rows[0] and "actual_q_0" in rows[0]
    assert len({len(r) for r in rows}) == 1


def test_example_control_loop_with_its_program() -> None:
    lines: list[str] = []
    with running_mock("--controller", "e-series", host="127.0.0.1") as mock:
        loop = subprocess.Popen(
            [sys.executable, "-u", "example_control_loop.py"], cwd=EXAMPLES, env=_client_env(),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        reader = threading.Thread(target=lambda: lines.extend(iter(loop.stdout.readline, "")))  # type: ignore[union-attr]
        reader.start()
        try:
            time.sleep(1.0)  # the client has set up and started
            with socket.create_connection((mock.host, 30002), timeout=TIMEOUT_UNIT_S) as s:
                s.sendall(PROGRAM.read_bytes())
            deadline = time.monotonic() + 8 * TIMEOUT_UNIT_S
            while sum("Move to confirmed pose" in line for line in lines) < 2:
                assert time.monotonic() < deadline, "".join(lines)
                time.sleep(0.05)
        finally:
            loop.terminate()
            loop.wait(TIMEOUT_UNIT_S)
            reader.join(TIMEOUT_UNIT_S)
        deadline = time.monotonic() + 2 * TIMEOUT_UNIT_S
        while "watchdog" not in mock.stderr_text():
            assert time.monotonic() < deadline, "the program's watchdog did not fire"
            time.sleep(0.05)
    assert "watchdog on input_int_register_0 expired: pausing" in mock.stderr_text()
