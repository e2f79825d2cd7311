"""The mock's command line: address check, ready line, exit codes, recording, Modbus wiring."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drivers.wire.mcap_reader import read_messages
from mocks.cli import main

from .mockproc import REPO_ROOT, TIMEOUT_UNIT_S, fresh_host, running_mock

pymodbus_client = pytest.importorskip("pymodbus.client")


def test_cli_refuses_non_loopback_host_and_stops_after_duration() -> None:
    refused = subprocess.run(
        [sys.executable, "-m", "mocks", "--host", "192.168.1.10"], cwd=REPO_ROOT,
        capture_output=True, text=True, timeout=2 * TIMEOUT_UNIT_S,
    )  # fmt: skip
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [
        "urtraj mock: the mock binds only 127.0.0.0/8 addresses, not '192.168.1.10'"
    ]
    host = fresh_host()
    done = subprocess.run(
        [sys.executable, "-m", "mocks", "--host", host, "--modbus-port", "0", "--duration-s",
         "0.5", "--controller", "e-series"], cwd=REPO_ROOT, capture_output=True, text=True,
        timeout=2 * TIMEOUT_UNIT_S,
    )  # fmt: skip
    assert done.returncode == 0
    assert done.stdout.splitlines() == [
        f"urtraj mock ready host={host} rtde=30004 dashboard=29999 script=30001,30002,30003 "
        "modbus=off controller=e-series model=ur5e"
    ]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signal_finalizes_the_recording(signum: int, tmp_path: Path) -> None:
    record = tmp_path / "rec.mcap"
    with running_mock("--record", str(record)) as mock:
        with socket.create_connection((mock.host, 30004), timeout=TIMEOUT_UNIT_S):
            pass
        time.sleep(0.1)
        mock.process.send_signal(signum)
        assert mock.process.wait(timeout=2 * TIMEOUT_UNIT_S) == 0
    recording = read_messages(record)
    assert recording.complete
    assert len(recording.on_topic("/robot/joint_states")) > 10
    assert "connect" in {m.message["name"] for m in recording.on_topic("/events")}


def test_main_returns_2_for_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--host", "::1"]) == 2
    assert main(["--host", "127.0.0.9", "--duration-s", "-1"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "urtraj mock: the mock binds only 127.0.0.0/8 addresses, not '::1'",
        "urtraj mock: --duration-s must be > 0, got -1.0",
    ]


def test_modbus_server_serves_the_simulated_joints() -> None:
    with running_mock("--controller", "e-series", "--modbus-port", "5020") as mock:
        assert "modbus=5020" in mock.ready_line
        client = pymodbus_client.ModbusTcpClient(mock.host, port=5020, timeout=TIMEOUT_UNIT_S)
        assert client.connect()
        try:
            joints = client.read_holding_registers(270, count=6).registers
            mode = client.read_holding_registers(258, count=1).registers
        finally:
            client.close()
    # home pose (0, -pi/2, pi/2, -pi/2, -pi/2, 0) in mrad, negative values as unsigned 16-bit
    assert joints == [0, 65536 - 1571, 1571, 65536 - 1571, 65536 - 1571, 0]
    assert mode == [7]


def test_default_modbus_port_unavailable_is_not_fatal_but_an_explicit_one_is() -> None:
    host = fresh_host()
    with socket.socket() as squatter:
        squatter.bind((host, 502))
        squatter.listen()
        default = subprocess.run(
            [sys.executable, "-m", "mocks", "--host", host, "--duration-s", "0.3"],
            cwd=REPO_ROOT, capture_output=True, text=True, timeout=2 * TIMEOUT_UNIT_S,
        )  # fmt: skip
        explicit = subprocess.run(
            [sys.executable, "-m", "mocks", "--host", host, "--modbus-port", "502"],
            cwd=REPO_ROOT, capture_output=True, text=True, timeout=2 * TIMEOUT_UNIT_S,
        )  # fmt: skip
    assert default.returncode == 0 and "modbus=off" in default.stdout
    assert "continuing without Modbus" in default.stderr
    assert explicit.returncode == 1 and explicit.stdout == ""
    assert "urtraj mock: Modbus server on" in explicit.stderr


def test_sighup_cuts_clients_and_sigusr2_raises_a_protective_stop() -> None:
    with running_mock() as mock:
        first = socket.create_connection((mock.host, 29999), timeout=TIMEOUT_UNIT_S)
        reader = first.makefile("rb")
        assert reader.readline().startswith(b"Connected")
        mock.process.send_signal(signal.SIGHUP)
        assert reader.readline() == b""  # cut by the mock
        first.close()
        with socket.create_connection((mock.host, 29999), timeout=TIMEOUT_UNIT_S) as second:
            lines = second.makefile("rb")
            assert lines.readline().startswith(b"Connected")  # the port stayed open
            mock.process.send_signal(signal.SIGUSR2)
            deadline = time.monotonic() + TIMEOUT_UNIT_S
            while True:
                second.sendall(b"safetystatus\n")
                answer = lines.readline()
                if answer == b"Safetystatus: PROTECTIVE_STOP\n" or time.monotonic() > deadline:
                    break
                time.sleep(0.02)
            assert answer == b"Safetystatus: PROTECTIVE_STOP\n"
    assert "C204A3 Protective Stop: test trigger (SIGUSR2)" in mock.stderr_text()


def test_the_mock_process_hands_the_gil_on_within_half_a_millisecond() -> None:
    """The tick thread must not wait CPython's default 5 ms (2.5 e-Series periods) behind the
    event loop's thread, e.g. while a long program compiles (benchmarks/mock_compile_ticks.py)."""
    script = ("import sys; from mocks.cli import main; "
              f"code = main(['--host', '{fresh_host()}', '--modbus-port', '0', '--duration-s', "
              "'0.2']); print(sys.getswitchinterval(), code)")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", script], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=2 * TIMEOUT_UNIT_S)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "0.0005 0"
