"""The mock under hostile input and faults (issue 16, section 3): one safety check for every
source of motion, no freeze, bounded buffers, refused oversize input, a loud full disk.

Every case runs against the mock process (real sockets, ur_rtde where it matters) or, for the
per-source safety checks, against the controller model directly. Each one asserts the
corrected behaviour and is bounded in time by multiples of ``TIMEOUT_UNIT_S``.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from drivers.wire.mcap_reader import read_messages
from drivers.wire.rtde_fields import NOT_FOUND, OUTPUT_FIELDS
from drivers.wire.rtde_protocol import (
    MAX_RECIPE_NAMES_BYTES,
    EmptyRequest,
    FrameDecoder,
    MessageType,
    SetupOutputs,
    SetupReply,
)
from mocks.cli import EXIT_RECORDING_FAILED, TEST_DISK_BYTES_ENV
from mocks.controller import HOME_Q_RAD, Controller, SafetyMode
from mocks.dashboard import Dashboard
from mocks.recording import MockJournal, NullRecorder
from mocks.rtde_connection import recipe_overflow
from mocks.safety import MAX_IMPLIED_JOINT_ACCELERATION_RAD_S2, ServoSetpointChecker
from mocks.script_framing import ProgramFramer, ProgramRejected
from mocks.script_host import MAX_STEPS_PER_CYCLE, ScriptProgram
from mocks.servers import MAX_UNSENT_BYTES_PER_CLIENT
from planner.controllers import CONTROLLERS
from urscript.file_rules import MAX_PROGRAM_BYTES
from urscript.rtde_program import RtdeCommand, RtdeProgramState, RtdeRegisters, render_rtde_program

from .mockproc import TIMEOUT_UNIT_S, running_mock, stop
from .test_drivers_helpers import wait_for
from .test_mock_controller import Rig, Sink
from .test_mock_rtde_server import RawClient

MT = MessageType
HOME = np.array(HOME_Q_RAD)


def dashboard_ask(reader: object, sock: socket.socket, command: str) -> tuple[bytes, float]:
    """Send one dashboard command; its answer line and how long it took, s."""
    started = time.monotonic()
    sock.sendall(command.encode() + b"\n")
    answer: bytes = reader.readline()  # type: ignore[attr-defined]
    return answer, time.monotonic() - started


# ------------------------------------------------- M1: one safety check, every source
def test_servoj_jump_outside_the_joint_range_via_the_script_port_protective_stops() -> None:
    """``servoj([10]*6)`` sent as URScript: a protective stop, not a robot at 10 rad."""
    import rtde_receive

    with running_mock("--controller", "cb3") as mock:
        receive = rtde_receive.RTDEReceiveInterface(mock.host)
        try:
            with socket.create_connection((mock.host, 30002), timeout=TIMEOUT_UNIT_S) as sock:
                sock.sendall(b"servoj([10,10,10,10,10,10], t=0.008)\n")
            wait_for(receive.isProtectiveStopped, TIMEOUT_UNIT_S, "protective stop")
            time.sleep(0.2)  # the robot would have moved by now
            assert receive.getSafetyMode() == SafetyMode.PROTECTIVE_STOP
            actual = np.array(receive.getActualQ())
            target = np.array(receive.getTargetQ())
        finally:
            receive.disconnect()
    np.testing.assert_array_equal(actual, HOME)
    np.testing.assert_array_equal(target, HOME)
    assert np.all(np.abs(actual) <= 2 * math.pi)
    text = mock.stderr_text()
    assert "Invalid setpoints: joint 0 position 10 rad is outside the joint range" in text


def _program_rig(source: str, name: str = "p") -> tuple[Controller, Sink, ScriptProgram]:
    """A cb3 controller running ``source`` with the interpreter, no lost ticks."""
    sink = Sink()
    controller = Controller(CONTROLLERS["cb3"], sink)
    program = ScriptProgram(controller, MockJournal(NullRecorder()), source, name)
    controller.start_program(name, program.step, program.cancel)
    program.start()
    return controller, sink, program


@pytest.fixture
def no_lost_ticks(monkeypatch: pytest.MonkeyPatch) -> None:
    from mocks import script_host

    monkeypatch.setattr(script_host, "INTERPRETER_WAIT_FRACTION", 1000.0)


def _tick(controller: Controller, n: int, start_ns: int = 0) -> int:
    for k in range(1, n + 1):
        controller.tick(start_ns + k * 8_000_000)
    return start_ns + n * 8_000_000


@pytest.mark.usefixtures("no_lost_ticks")
@pytest.mark.parametrize(
    ("body", "quantity"),
    [
        ("q[0] = q[0] + 0.5\n  servoj(q, t=0.008)", "speed"),  # 62.5 rad/s in one tick
        ("while True:\n    q[0] = q[0] + 0.01\n    servoj(q, t=0.008)\n  end",
         "acceleration"),  # a velocity step from rest that persists: 156 rad/s^2
        ("q[0] = 7.0\n  movej(q, a=1.0, v=1.0)", "position"),  # moves up to 2 pi, no further
        ("q[0] = q[0] + 1.0\n  movej(q, a=500, v=50)", "acceleration"),  # 250 rad/s^2
    ],
)  # fmt: skip
def test_every_urscript_motion_goes_through_the_safety_check(body: str, quantity: str) -> None:
    """servoj and movej of a URScript program: a violating target is never adopted."""
    source = f"def p():\n  q = get_actual_joint_positions()\n  {body}\n  sync()\nend\n"
    controller, sink, program = _program_rig(source)
    try:
        for k in range(1, 2000):
            controller.tick(k * 8_000_000)
            assert abs(controller.target_q[0]) <= 2 * math.pi
            if controller.protective_stopped:
                break
    finally:
        controller.stop_program("test over", decelerate=False)
    assert program.join(TIMEOUT_UNIT_S)
    assert controller.safety_mode == SafetyMode.PROTECTIVE_STOP
    stops = [text for kind, text in sink.events if kind == "protective_stop"]
    assert len(stops) == 1 and f" {quantity} " in stops[0], stops
    if quantity == "position":
        assert 2 * math.pi - 0.01 < controller.target_q[0] <= 2 * math.pi
    elif "while" in body:  # judged when the step persists: the second setpoint is refused
        np.testing.assert_array_equal(controller.target_q, HOME + [0.01, 0, 0, 0, 0, 0])
    else:
        np.testing.assert_array_equal(controller.target_q, HOME)


def _stops(rig: Rig) -> list[str]:
    return [text for kind, text in rig.sink.events if kind == "protective_stop"]


def test_moves_and_speedj_of_ur_rtde_go_through_the_safety_check() -> None:
    """moveJ out of the joint range, moveJ with an absurd acceleration, speedJ running away."""
    rig = Rig("cb3")
    rig.tick()
    rig.send(1, [7.0, *HOME[1:]] + [1.0, 1.4], i1=0)  # beyond 2 pi: stopped at the limit
    for _ in range(1500):
        rig.tick()
        assert rig.c.target_q[0] <= 2 * math.pi
        if rig.c.protective_stopped:
            break
    (text,) = _stops(rig)
    assert " position " in text and 6.2 < rig.c.target_q[0] <= 2 * math.pi

    rig = Rig("cb3")
    rig.tick()
    rig.send(1, [0.5, *HOME[1:]] + [3.0, 200.0], i1=0)  # a = 200 rad/s^2
    rig.tick(3)
    (text,) = _stops(rig)
    assert " acceleration " in text
    np.testing.assert_array_equal(rig.c.target_q, HOME)

    rig = Rig("cb3")
    rig.tick()
    rig.send(9, [10.0, 0, 0, 0, 0, 0, 5.0, 0.008])  # speedJ towards 10 rad/s at 5 rad/s^2
    for _ in range(500):
        rig.tick()
        assert abs(rig.c.target_qd[0]) <= rig.c.safety.limits.speed_limit_rad_s[0]
        if rig.c.protective_stopped:
            break
    (text,) = _stops(rig)
    assert " speed " in text


@pytest.mark.usefixtures("no_lost_ticks")
def test_register_program_setpoints_go_through_the_safety_check() -> None:
    """The RTDE setpoint program accepts a 3 rad/s step (its own limit: 3.15 rad/s); the
    controller's check does not: 3 rad/s from rest in one tick is 375 rad/s^2."""
    regs = RtdeRegisters(24)
    program_text = render_rtde_program(controller="cb3")
    names = [f"input_double_register_{i}" for i in regs.setpoint_double_registers]
    seq, cmd = (f"input_int_register_{regs.sequence_input_int_register}",
                f"input_int_register_{regs.command_input_int_register}")  # fmt: skip
    state = f"output_int_register_{regs.state_output_int_register}"
    sink = Sink()
    controller = Controller(CONTROLLERS["cb3"], sink)

    def feed(q: np.ndarray, sequence: int, command: int, now_ns: int) -> None:
        values: dict[str, object] = dict(zip(names, q.tolist(), strict=True))
        values[seq], values[cmd] = sequence, command
        controller.apply_inputs(values, now_ns)

    feed(HOME, 100, RtdeCommand.WAIT, 0)
    program = ScriptProgram(controller, MockJournal(NullRecorder()), program_text, "rtde")
    controller.start_program("rtde", program.step, program.cancel)
    program.start()
    try:
        now = 0
        for _ in range(20):
            now = _tick(controller, 1, now)
            feed(HOME, 100, RtdeCommand.WAIT, now)
        assert controller.values[state] == RtdeProgramState.READY
        step = np.array([3.0 * 0.008, 0, 0, 0, 0, 0])  # 3 rad/s from rest, sustained
        for k in range(1, 4):
            feed(HOME + k * step, 100 + k, RtdeCommand.SERVO, now)
            now = _tick(controller, 1, now)
    finally:
        controller.stop_program("test over", decelerate=False)
    assert program.join(TIMEOUT_UNIT_S)
    assert controller.safety_mode == SafetyMode.PROTECTIVE_STOP
    # the step is judged when it persists: the first setpoint was adopted, the second refused
    np.testing.assert_array_equal(controller.target_q, HOME + step)
    (stop_text,) = [t for k, t in sink.events if k == "protective_stop"]
    assert "acceleration" in stop_text
    assert f"exceeds {MAX_IMPLIED_JOINT_ACCELERATION_RAD_S2:g} rad/s^2" in stop_text


def test_a_held_or_extrapolated_target_of_a_program_stream_is_tolerated() -> None:
    """A program stream at 1 rad/s that holds one tick (a late input) passes; the same
    velocity step from rest, sustained, does not; a client's own stream gets no such slack."""
    dt = 0.008
    v = np.array([1.0, 0, 0, 0, 0, 0])  # 1 rad/s: a one-tick hold is a 125 rad/s^2 step
    checker = ServoSetpointChecker(np.full(6, 3.14))
    checker.reset(np.zeros(6), v)
    held = [v * dt, v * dt, 2 * v * dt, 3 * v * dt]  # moving, held once, moving on
    assert all(checker.check(q, dt, tolerate_undone_steps=True) is None for q in held)
    checker.reset(np.zeros(6))
    assert checker.check(v * dt, dt, tolerate_undone_steps=True) is None  # provisional
    violation = checker.check(2 * v * dt, dt, tolerate_undone_steps=True)  # it persisted
    assert violation is not None and violation.quantity == "acceleration"
    checker.reset(np.zeros(6), v)
    assert checker.check(v * dt, dt) is None
    assert checker.check(v * dt, dt) is not None  # a client's own sequence: judged at once


# ---------------------------------------------- M2: a program that never yields
def test_loop_without_sync_is_stopped_with_a_runtime_error_and_the_mock_keeps_serving() -> None:
    with running_mock("--controller", "e-series") as mock:
        with socket.create_connection((mock.host, 29999), timeout=TIMEOUT_UNIT_S) as dash:
            reader = dash.makefile("rb")
            reader.readline()
            with socket.create_connection((mock.host, 30002), timeout=TIMEOUT_UNIT_S) as sock:
                sock.sendall(b"def spin():\n  x = 0\n  while True:\n    x = x + 1\n  end\nend\n")
            wait_for(lambda: "runtime_error: spin" in mock.stderr_text(), TIMEOUT_UNIT_S,
                     "runtime error")  # fmt: skip
            answer, took_s = dashboard_ask(reader, dash, "programState")
            assert answer == b"STOPPED spin\n" and took_s < 1.0
        started = time.monotonic()
        assert stop(mock) == 0
        assert time.monotonic() - started < 1.0
    text = mock.stderr_text()
    assert f"runtime too much behind: more than {MAX_STEPS_PER_CYCLE} steps" in text
    assert "program_stop: spin: runtime error: runtime too much behind" in text
    assert text.count("runtime_error") == 1


def test_a_program_that_keeps_the_controller_behind_does_not_freeze_the_mock() -> None:
    """Each cycle takes several 2 ms ticks (within the step budget): the control loop runs
    permanently late, and the dashboard, RTDE and SIGTERM are still served promptly."""
    heavy = (b"def heavy():\n  while True:\n    i = 0\n    while i < 8000:\n      i = i + 1\n"
             b"    end\n    sync()\n  end\nend\n")  # fmt: skip
    with running_mock("--controller", "e-series") as mock:
        watcher = RawClient(mock.host)
        watcher.request(SetupOutputs(500.0, ("timestamp",)).pack())
        watcher.request(EmptyRequest(MT.CONTROL_PACKAGE_START).pack())
        with socket.create_connection((mock.host, 30002), timeout=TIMEOUT_UNIT_S) as sock:
            sock.sendall(heavy)
        wait_for(lambda: "program_start: heavy" in mock.stderr_text(), TIMEOUT_UNIT_S, "start")
        time.sleep(0.5)
        with socket.create_connection((mock.host, 29999), timeout=TIMEOUT_UNIT_S) as dash:
            reader = dash.makefile("rb")
            reader.readline()
            for command, expected in (("programState", b"PLAYING heavy\n"),
                                      ("robotmode", b"Robotmode: RUNNING\n")):  # fmt: skip
                answer, took_s = dashboard_ask(reader, dash, command)
                assert answer == expected and took_s < 1.0, (answer, took_s)
        assert len(watcher.timestamps_for(0.5)) > 10  # RTDE output still flows
        watcher.close()
        started = time.monotonic()
        assert stop(mock) == 0
        assert time.monotonic() - started < 1.0
    assert "runtime_error" not in mock.stderr_text()


# ---------------------------------------------- M3: a program over the size limit
def test_framer_rejects_an_oversize_program_whole_in_any_chunking() -> None:
    big = b"def big():\n" + b"".join(b"  x = %d\n" % i for i in range(40)) + b"end\n"
    stream = big + b"stopj(2)\n" + b"y" * 150 + b"\n" + b'textmsg("after")\n'
    for size in (1, 7, 64, len(stream)):
        framer = ProgramFramer(max_program_bytes=100)
        items: list[str | ProgramRejected] = []
        for i in range(0, len(stream), size):
            items.extend(framer.feed(stream[i : i + size]))
        items.extend(framer.finish())
        assert [type(i) for i in items] == [ProgramRejected, str, ProgramRejected, str], size
        assert items[0].first_line == "def big():"  # type: ignore[union-attr]
        assert items[1] == "stopj(2)\n" and items[3] == 'textmsg("after")\n'
        assert framer.discarded == 2
    assert ProgramFramer().max_program_bytes == MAX_PROGRAM_BYTES


def test_oversize_program_is_rejected_whole_with_one_error_and_the_next_one_runs(
    tmp_path: Path,
) -> None:
    body = b"def big():\n" + b"".join(b"  x = %d\n" % i for i in range(850_000)) + b"end\n"
    assert len(body) > MAX_PROGRAM_BYTES
    with running_mock("--record", str(tmp_path / "rec.mcap")) as mock:
        with socket.create_connection((mock.host, 30002), timeout=TIMEOUT_UNIT_S) as sock:
            sock.sendall(body)
            sock.sendall(b'textmsg("still here")\n')
            wait_for(lambda: "text_message: still here" in mock.stderr_text(),
                     2 * TIMEOUT_UNIT_S, "the next program")  # fmt: skip
        mock.process.send_signal(signal.SIGINT)
        assert mock.process.wait(TIMEOUT_UNIT_S) == 0
    text = mock.stderr_text()
    assert text.count("program_rejected") == 1
    assert f"'def big():' rejected: larger than {MAX_PROGRAM_BYTES} bytes" in text
    assert text.count("program_start") == 1  # only the one-liner after it
    assert "Traceback" not in text and "RecordingClosedError" not in text


# ----------------------------------------------- M4: an output recipe that cannot be sent
def test_recipe_overflow_limits() -> None:
    assert recipe_overflow(("timestamp", "actual_q"), OUTPUT_FIELDS) is None
    fits = ("actual_q",) * (MAX_RECIPE_NAMES_BYTES // 9)  # "actual_q," is 9 bytes
    assert recipe_overflow(fits, OUTPUT_FIELDS) is None
    index, reason = recipe_overflow(("actual_q",) * 1400, OUTPUT_FIELDS)  # type: ignore[misc]
    assert index == len(fits) and "2048 bytes" in reason


def test_oversize_output_recipe_is_refused_at_setup_and_others_keep_their_output() -> None:
    import rtde_receive

    with running_mock("--controller", "cb3") as mock:
        good = RawClient(mock.host)
        good.request(SetupOutputs(125.0, ("timestamp",)).pack())
        good.request(EmptyRequest(MT.CONTROL_PACKAGE_START).pack())
        bad = RawClient(mock.host)
        reply = bad.request(SetupOutputs(125.0, ("actual_q",) * 1400).pack())
        assert isinstance(reply, SetupReply) and reply.recipe_id == 0
        assert len(reply.types) == 1400 and NOT_FOUND in reply.types
        with pytest.raises(RuntimeError, match="not found by the controller"):
            rtde_receive.RTDEReceiveInterface(mock.host, 125.0, ["actual_q"] * 1400)
        stamps = good.timestamps_for(0.5)
        assert len(stamps) > 30 and stamps == sorted(stamps)
        with socket.create_connection((mock.host, 29999), timeout=TIMEOUT_UNIT_S) as dash:
            reader = dash.makefile("rb")
            reader.readline()
            assert dashboard_ask(reader, dash, "robotmode")[0] == b"Robotmode: RUNNING\n"
        for client in (good, bad):
            client.close()
    assert "rtde_setup_refused" in mock.stderr_text()


# ------------------------------------------------------ M5: a client that stops reading
def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_client_that_stops_reading_is_dropped_and_memory_stays_bounded() -> None:
    with running_mock("--controller", "e-series") as mock:
        good = RawClient(mock.host)
        good.request(SetupOutputs(500.0, ("timestamp", "actual_q")).pack())
        good.request(EmptyRequest(MT.CONTROL_PACKAGE_START).pack())
        stalled = socket.socket()
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stalled.settimeout(TIMEOUT_UNIT_S)
        stalled.connect((mock.host, 30004))
        names = ("actual_q",) * (MAX_RECIPE_NAMES_BYTES // 9)  # 227 x 48 bytes at 500 Hz
        stalled.sendall(SetupOutputs(500.0, names).pack())
        frames = []
        decoder = FrameDecoder()
        while not frames:
            frames = decoder.feed(stalled.recv(65536))
        stalled.sendall(EmptyRequest(MT.CONTROL_PACKAGE_START).pack())  # never read again
        rss_before = _rss_kib(mock.process.pid)
        deadline = time.monotonic() + 2 * TIMEOUT_UNIT_S
        while "client_dropped" not in mock.stderr_text():
            assert time.monotonic() < deadline, "the stalled client was never dropped"
            good.timestamps_for(0.05)
        for _ in range(20):  # 2 s more: without a bound this would queue another 10 MB
            assert len(good.timestamps_for(0.1)) > 10
        growth_kib = _rss_kib(mock.process.pid) - rss_before
        stalled.close()
        good.close()
    assert growth_kib < 2 * MAX_UNSENT_BYTES_PER_CLIENT // 1024 + 4096, growth_kib
    text = mock.stderr_text()
    assert text.count("client_dropped") == 1
    assert f"bytes unsent (limit {MAX_UNSENT_BYTES_PER_CLIENT} bytes)" in text


# ---------------------------------------------------- M6: control characters on 29999
def test_dashboard_line_with_an_embedded_carriage_return_gets_one_line() -> None:
    dashboard = Dashboard(Controller(CONTROLLERS["cb3"], MockJournal(NullRecorder())))
    for line in ("play\rstop", "load a\rb.urp", "x\x00y", "stop\x1b[2J"):
        text = dashboard.handle(line).text
        assert text.startswith("could not understand: '") and "\r" not in text
        assert "\n" not in text and "\x00" not in text and "\x1b" not in text
    assert dashboard.handle("play\rstop").text == "could not understand: 'play\\x0dstop'"
    with running_mock() as mock:
        with socket.create_connection((mock.host, 29999), timeout=TIMEOUT_UNIT_S) as dash:
            reader = dash.makefile("rb")
            reader.readline()
            answer, _ = dashboard_ask(reader, dash, "play\rstop")
            assert answer == b"could not understand: 'play\\x0dstop'\n"
            assert dashboard_ask(reader, dash, "robotmode")[0] == b"Robotmode: RUNNING\n"
    assert "Traceback" not in mock.stderr_text()


# ------------------------------------------------------------ disk full while recording
@contextlib.contextmanager
def small_disk(tmp_path: Path, size_bytes: int) -> Iterator[tuple[Path, str]]:
    """A directory holding at most ``size_bytes``: a real tmpfs when this process may mount
    one (root), else the mock's documented test facility (:data:`TEST_DISK_BYTES_ENV`).

    Yields the directory and the mechanism (``"tmpfs"`` or ``"simulated"``).
    """
    mount_point = tmp_path / "small"
    mount_point.mkdir()
    mounted = False
    if os.geteuid() == 0 and shutil.which("mount"):
        result = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size_bytes}", "tmpfs", str(mount_point)],
            capture_output=True, timeout=TIMEOUT_UNIT_S, check=False,
        )  # fmt: skip
        mounted = result.returncode == 0
    try:
        yield mount_point, "tmpfs" if mounted else "simulated"
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(mount_point)], timeout=TIMEOUT_UNIT_S, check=False)


def test_disk_full_while_recording_stops_the_mock_loudly_and_keeps_the_recording(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    size = 96 * 1024
    with small_disk(tmp_path, size) as (directory, mechanism):
        if mechanism == "simulated":
            monkeypatch.setenv(TEST_DISK_BYTES_ENV, str(size))
        record = directory / "rec.mcap"
        with running_mock("--controller", "e-series", "--record", str(record)) as mock:
            watcher = RawClient(mock.host)
            watcher.request(SetupOutputs(500.0, ("timestamp",)).pack())
            watcher.request(EmptyRequest(MT.CONTROL_PACKAGE_START).pack())
            code = mock.process.wait(6 * TIMEOUT_UNIT_S)  # fills up in a few seconds
            while watcher.sock.recv(65536):  # closed cleanly: EOF after the queued data,
                pass  # not a connection reset (which would raise here)
            watcher.close()
        assert code == EXIT_RECORDING_FAILED
        text = mock.stderr_text()
        assert "urtraj mock: recording failed: disk full" in text
        assert "Traceback" not in text
        assert record.stat().st_size <= size
        recording = read_messages(record, ["/robot/joint_states", "/events"])
    assert not recording.complete
    states = [m for m in recording.messages if m.topic == "/robot/joint_states"]
    assert len(states) > 100
    stamps = [m.log_time_ns for m in states]
    assert stamps == sorted(stamps)


def test_a_recording_on_a_full_disk_at_start_is_refused_with_the_same_status(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(TEST_DISK_BYTES_ENV, "10")
    result = subprocess.run(
        [sys.executable, "-m", "mocks", "--host", "127.0.0.1", "--modbus-port", "0",
         "--record", str(tmp_path / "rec.mcap"), "--duration-s", "5"],
        capture_output=True, text=True, timeout=4 * TIMEOUT_UNIT_S, check=False,
        cwd=Path(__file__).resolve().parent.parent,
    )  # fmt: skip
    assert result.returncode == EXIT_RECORDING_FAILED
    assert (
        result.stderr.strip()
        .splitlines()[-1]
        .startswith("urtraj mock: recording failed: disk full")
    )
    assert "Traceback" not in result.stderr and "urtraj mock ready" not in result.stdout


def test_a_recorder_that_runs_out_of_room_cuts_back_to_its_last_flush(tmp_path: Path) -> None:
    """Also when the summary at close is what does not fit: the flushed data stays readable."""
    from drivers.wire.mcap_writer import McapRecorder, RecordingWriteError

    failures: list[RecordingWriteError] = []

    def write(path: Path, capacity: int | None) -> McapRecorder:
        # one fixed wall-clock offset: both files must have the same bytes (sizes)
        rec = McapRecorder(path, capacity_bytes=capacity, on_failure=failures.append,
                           wall_offset_ns=1_765_000_000 * 10**9)  # fmt: skip
        for i in range(10):
            rec.record_event(1_000_000_000 + i, "tick", f"event {i}")
        rec.flush()
        return rec

    probe = write(tmp_path / "probe.mcap", None)
    flushed = probe.path.stat().st_size
    probe.close()
    rec = write(tmp_path / "full.mcap", flushed + 20)
    with pytest.raises(RecordingWriteError, match="recording failed: disk full") as info:
        rec.close()
    assert info.value.kept_bytes == flushed and failures == [info.value]
    assert (tmp_path / "full.mcap").stat().st_size == flushed
    with pytest.raises(RecordingWriteError):
        rec.record_event(2_000_000_000, "late", "refused, not corrupting")
    rec.close()  # idempotent after the failure
    recording = read_messages(tmp_path / "full.mcap", ["/events"])
    assert not recording.complete
    assert [m.message["message"] for m in recording.messages] == [f"event {i}" for i in range(10)]


def test_a_program_cycle_that_loses_its_tick_is_journaled(monkeypatch: pytest.MonkeyPatch) -> None:
    """A cycle that has not reached its next tick call within the tick's wait loses the tick
    (as on a controller). That is the mock's interpreter running late, so it is journaled
    (WARNING ``cycle_overrun``): at once, then at most once a second of controller time with
    the count since, and the rest when the program ends. Here no cycle is waited for."""
    from mocks import script_host

    monkeypatch.setattr(script_host, "INTERPRETER_WAIT_FRACTION", 0.0)
    journal = MockJournal(NullRecorder())
    overruns: list[str] = []
    journal.listeners.append(lambda kind, text: overruns.append(text) if kind == "cycle_overrun"
                             else None)  # fmt: skip
    controller = Controller(CONTROLLERS["cb3"], Sink())
    source = "def spin():\n  while True:\n    sync()\n  end\nend\n"
    program = ScriptProgram(controller, journal, source, "spin")
    controller.start_program("spin", program.step, program.cancel)
    program.start()
    try:
        _tick(controller, 300)  # 2.4 s of controller time
        assert overruns and overruns[0].startswith("spin: 1 program cycle(s) did not reach")
    finally:
        controller.stop_program("test over", decelerate=False)
    assert program.join(TIMEOUT_UNIT_S)
    counts = [int(text.split(": ", 1)[1].split()[0]) for text in overruns]
    total = int(overruns[-1].rsplit("(", 1)[1].split()[0])
    assert sum(counts) == total == program._lost_ticks > 10, overruns
    assert 2 <= len(overruns) <= 2.4 / 1.0 + 2, overruns
    assert journal.counts["event:cycle_overrun"] == len(overruns)
