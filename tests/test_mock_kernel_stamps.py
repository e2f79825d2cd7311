"""An input package's arrival time is the kernel's receive time
(:attr:`mocks.servers.RtdeProtocol.kernel_stamps`), not when the tick thread got to it.

A raw socket pair shows the stamp is the receive time, not the read time. Then an in-process
:class:`mocks.runtime.MockRuntime` on ephemeral loopback ports and a raw RTDE client (plain
sockets: no ur_rtde, no GIL held): a package sent while the tick thread is busy in a tick
(made slow for the test) is handled after that tick, yet its arrival time is when it was
sent. Without kernel stamps (the fallback), the arrival is when the tick thread read it.
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Mapping

import pytest

from drivers.wire.rtde_fields import INPUT_FIELDS, Recipe
from drivers.wire.rtde_protocol import (
    DataPackage,
    EmptyRequest,
    FrameDecoder,
    MessageType,
    RequestProtocolVersion,
    SetupInputs,
    SetupOutputs,
)
from mocks import servers
from mocks.recording import MockJournal, NullRecorder
from mocks.runtime import MockRuntime, Ports
from mocks.servers import kernel_arrival_ns
from planner.controllers import CONTROLLERS
from tests.inprocess import serve_runtime
from tests.mockproc import TIMEOUT_UNIT_S

HOLD_S = 0.08
"""How long the slow tick lasts, s (40 periods: below the catch-up bound)."""
INPUT_NAMES = ("input_int_register_40", "input_double_register_40")


def test_kernel_arrival_is_the_receive_time_not_the_read_time() -> None:
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    with server, socket.create_connection(server.getsockname()) as client:
        ours, _ = server.accept()
        with ours:
            ours.setsockopt(socket.SOL_SOCKET, servers.SO_TIMESTAMPNS, 1)
            time.sleep(0.05)  # the kernel turns receive stamps on shortly after the first ask
            sent_ns = time.monotonic_ns()
            client.sendall(b"x" * 96)
            time.sleep(HOLD_S)
            data, ancillary, _, _ = ours.recvmsg(4096, socket.CMSG_SPACE(16))
            read_ns = time.monotonic_ns()
    arrival = kernel_arrival_ns(ancillary)
    assert data == b"x" * 96 and arrival is not None
    assert sent_ns <= arrival + 1_000_000  # clock offsets taken ~1 us apart
    assert read_ns - arrival >= 0.9 * HOLD_S * 1e9
    assert kernel_arrival_ns([]) is None


def _replies(sock: socket.socket, decoder: FrameDecoder, n: int) -> list[int]:
    types: list[int] = []
    sock.settimeout(TIMEOUT_UNIT_S)
    while len(types) < n:
        types.extend(f.message_type for f in decoder.feed(sock.recv(65536)))
    return types


def _stream_one_package(kernel: bool, monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """Connect, set up, start, send one package during a slow tick; times (monotonic ns)."""
    if not kernel:
        monkeypatch.setattr(servers, "kernel_stamps_supported", lambda: False)
    spec = CONTROLLERS["e-series"]
    runtime = MockRuntime(spec, MockJournal(NullRecorder()))
    arrived: list[tuple[Mapping[str, object], int, int]] = []
    handled, slow_tick, in_slow_tick = threading.Event(), threading.Event(), threading.Event()

    def on_rtde_input(values: Mapping[str, object], arrival_ns: int) -> None:
        arrived.append((values, arrival_ns, time.monotonic_ns()))
        handled.set()

    tick_once = runtime._tick_once

    def slow_tick_once(deadline_ns: int, period_ns: int) -> None:
        if slow_tick.is_set():
            slow_tick.clear()
            in_slow_tick.set()
            time.sleep(HOLD_S)  # the tick thread is busy: nobody reads the socket
        tick_once(deadline_ns, period_ns)

    runtime.on_rtde_input = on_rtde_input  # type: ignore[method-assign]
    runtime._tick_once = slow_tick_once  # type: ignore[method-assign]
    times: dict[str, int] = {}

    def client(port: int) -> None:
        with socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT_UNIT_S) as sock:
            decoder = FrameDecoder()
            sock.sendall(RequestProtocolVersion(2).pack())
            sock.sendall(SetupOutputs(500.0, ("timestamp",)).pack())
            sock.sendall(SetupInputs(INPUT_NAMES).pack())
            sock.sendall(EmptyRequest(MessageType.CONTROL_PACKAGE_START).pack())
            _replies(sock, decoder, 4)
            conn = next(iter(runtime.rtde_connections))
            times["kernel_stamps"] = int(conn.kernel_stamps)
            recipe = Recipe(1, INPUT_NAMES, tuple(INPUT_FIELDS[n] for n in INPUT_NAMES))
            package = DataPackage(1, recipe.pack_values({INPUT_NAMES[0]: 7, INPUT_NAMES[1]: 0.5}))
            slow_tick.set()
            assert in_slow_tick.wait(TIMEOUT_UNIT_S)
            times["sent"] = time.monotonic_ns()
            sock.sendall(package.pack())
            assert handled.wait(TIMEOUT_UNIT_S)

    ports = Ports(rtde=0, dashboard=0, script=())
    serve_runtime(runtime, ports, lambda bound: client(bound[0]), 4 * TIMEOUT_UNIT_S)
    assert len(arrived) == 1 and arrived[0][0] == {INPUT_NAMES[0]: 7, INPUT_NAMES[1]: 0.5}
    times["arrival"], times["handled"] = arrived[0][1], arrived[0][2]
    return times


def test_an_input_package_keeps_its_kernel_arrival_time_while_a_tick_runs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    if not servers.kernel_stamps_supported():
        pytest.skip("no SO_TIMESTAMPNS on this platform: the fallback test covers it")
    t = _stream_one_package(True, monkeypatch)
    assert t["kernel_stamps"] == 1
    assert t["sent"] <= t["arrival"] + 1_000_000  # clock offsets taken ~1 us apart
    assert t["handled"] - t["arrival"] >= 0.5 * HOLD_S * 1e9  # when it came, not when read


def test_without_kernel_stamps_the_arrival_is_the_read_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    t = _stream_one_package(False, monkeypatch)
    assert t["kernel_stamps"] == 0
    assert t["arrival"] - t["sent"] >= 0.5 * HOLD_S * 1e9  # read after the slow tick


PAUSE_S = 0.005
"""A preemption of the tick thread between its clock readings, s."""


def _realtime_stamp_now() -> tuple[list[tuple[int, int, bytes]], int]:
    """Ancillary data of a read whose kernel receive time is now (``CLOCK_REALTIME``), and
    now on the monotonic clock (ns)."""
    now, now_monotonic = time.time_ns(), time.monotonic_ns()
    stamp = struct.pack("@qq", now // 1_000_000_000, now % 1_000_000_000)
    return [(socket.SOL_SOCKET, servers.SO_TIMESTAMPNS, stamp)], now_monotonic


def test_a_thread_preempted_between_its_clock_readings_keeps_the_receive_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Preempted after the monotonic reading and before the realtime one, the thread would
    take its pause for part of the clocks' offset, and date the package that much early."""
    ancillary, received = _realtime_stamp_now()
    real_time_ns = time.time_ns
    pauses = [PAUSE_S]

    def preempted_time_ns() -> int:
        if pauses:
            time.sleep(pauses.pop())
        return real_time_ns()

    monkeypatch.setattr(servers.time, "time_ns", preempted_time_ns)
    arrival = kernel_arrival_ns(ancillary)
    assert arrival is not None and not pauses  # the pause happened inside the measurement
    assert abs(arrival - received) < 0.2 * PAUSE_S * 1e9  # not dated PAUSE_S early


def test_an_offset_measured_only_while_preempted_keeps_the_last_good_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    good = servers.realtime_offset_ns()
    real_time_ns = time.time_ns

    def always_preempted() -> int:
        time.sleep(0.001)
        return real_time_ns()

    monkeypatch.setattr(servers.time, "time_ns", always_preempted)
    assert servers.realtime_offset_ns(good) == good
    widest = servers.realtime_offset_ns()  # no good one to keep: the narrowest of the tries
    assert abs(widest - good) < 0.01 * 1e9


def test_no_read_is_dated_before_the_previous_read_of_its_connection(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """One TCP stream's bytes come in order: a clock step between two reads must not put the
    second package before the first (compare orders a run's setpoints by arrival)."""
    runtime = MockRuntime(CONTROLLERS["e-series"], MockJournal(NullRecorder()))
    conn = servers.RtdeProtocol(runtime, 1)
    ours, theirs = socket.socketpair()
    with ours, theirs:
        ours.setblocking(False)
        conn._read_sock, conn.read_fd, conn.kernel_stamps = ours, ours.fileno(), True
        conn.transport = object()  # type: ignore[assignment]
        got: list[int] = []
        monkeypatch.setattr(conn, "_data_received", lambda data, ns: got.append(ns))
        stamps = iter([5_000_000, 3_000_000, 7_000_000])  # the second one after a step back
        monkeypatch.setattr(servers, "kernel_arrival_ns", lambda anc, offset=None: next(stamps))
        for _ in range(3):
            theirs.sendall(b"x")
            time.sleep(0.01)
            conn.read_ready(time.monotonic_ns())
    assert got == [5_000_000, 5_000_000, 7_000_000]
