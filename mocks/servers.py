"""asyncio adapters: sockets for RTDE (30004), dashboard (29999) and script ports (30001-3).

Each adapter only moves bytes; the protocol state lives in :mod:`mocks.rtde_connection`,
:mod:`mocks.dashboard` and :mod:`mocks.script_framing`, and the host (:class:`ServerHost`, in
practice :class:`mocks.runtime.MockRuntime`) applies what they decode to the controller.

The dashboard and script ports are plain asyncio protocols. An RTDE connection is accepted and
closed by asyncio, but its bytes are read and written by the runtime's tick thread
(:class:`RtdeProtocol`, :class:`DirectSender`): at 500 Hz the event loop would otherwise wake
for every input package and every output package. Every callback holds the host's lock.
"""

from __future__ import annotations

import asyncio
import os
import select
import socket
import struct
import sys
import threading
import time
from collections.abc import Mapping
from typing import Protocol

from drivers.wire.rtde_protocol import ControllerVersion

from .controller import Controller
from .dashboard import BANNER, Action, Dashboard
from .input_order import ControllerLock
from .recording import MockJournal
from .rtde_connection import (
    ClientText,
    InputOwnership,
    InputReceived,
    PacketDropped,
    ProtocolViolation,
    RecipeConfigured,
    Reply,
    RtdeServerConnection,
    StreamingChanged,
)
from .script_framing import ProgramFramer, ProgramRejected


class ServerHost(Protocol):
    """What the adapters need from the running mock (:class:`mocks.runtime.MockRuntime`).

    The adapters register themselves in the connection sets, hand decoded inputs and programs
    to the host, and read the controller's outputs; they never import the runtime.
    """

    controller: Controller
    journal: MockJournal
    dashboard: Dashboard
    lock: ControllerLock
    """Held by whoever changes the controller or the connection sets: the tick thread for a
    tick, the adapters below for each callback (the event loop's thread, which takes the
    input that has arrived first: :mod:`mocks.input_order`)."""
    ownership: InputOwnership
    rtde_connections: set[RtdeProtocol]
    dashboard_connections: set[DashboardProtocol]
    script_connections: set[ScriptProtocol]

    def on_rtde_input(self, values: Mapping[str, object], arrival_ns: int) -> None:
        """A validated input package (name -> value) that arrived at ``arrival_ns``."""

    def on_rtde_input_dropped(self, names: tuple[str, ...], reason: str) -> None:
        """An input package of the recipe ``names`` was dropped (wrong size)."""

    def on_program(self, source: str, port: int) -> None:
        """A complete program arrived on script port ``port``."""

    def precompile(self, source: str) -> None:
        """Compile a program that arrived, before :attr:`lock` is taken for
        :meth:`on_program` (the event loop's thread)."""

    def request_stop(self, reason: str) -> None:
        """Stop the mock (the dashboard's ``shutdown``)."""

    def script_greeting(self, port: int) -> bytes:
        """What script port ``port`` sends on connect (the version message, or nothing)."""

    def rtde_readers_changed(self) -> None:
        """An RTDE connection started or stopped reading (its :attr:`RtdeProtocol.read_fd`);
        called under :attr:`lock`."""


MAX_STATE_BACKLOG_BYTES = 256 * 1024
"""A primary or secondary client with more unsent bytes than this gets no state until it
reads (a real-time client gets none while its socket takes no more: :class:`ScriptProtocol`)."""
STATE_SOCKET_SNDBUF_BYTES = 64 * 1024
"""Kernel send buffer of a script-port socket (~50 real-time packets, 0.1 s at 500 Hz)."""
MAX_DASHBOARD_LINE_BYTES = 4096
"""A dashboard line longer than this closes the connection (no real command is that long)."""

MAX_UNSENT_BYTES_PER_CLIENT = 1024 * 1024
"""Data the mock queues for one client beyond what the kernel's socket buffer holds, bytes.

A client that stops reading fills its socket buffer, then this queue; when it exceeds 1 MiB
(about 1.5 s of a 500 Hz stream of 1.3 kB packages, far more than a reading client ever lags)
the client is dropped with a ``client_dropped`` event, so the mock's memory stays bounded and
every other client keeps being served.
"""


class BoundedSender:
    """Writes to one client and drops the client when it stops reading (bounded buffers).

    The transport's high-water mark is :data:`MAX_UNSENT_BYTES_PER_CLIENT`: asyncio calls
    :meth:`pause_writing` once more than that is queued, and the connection is then aborted.
    """

    runtime: ServerHost
    transport: asyncio.Transport | None
    label = "client"

    def start_sending(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        transport.set_write_buffer_limits(high=MAX_UNSENT_BYTES_PER_CLIENT)  # type: ignore[attr-defined]

    def send(self, data: bytes) -> None:
        """Queue ``data`` for the client (nothing once the connection is closing)."""
        transport = self.transport
        if transport is not None and not transport.is_closing():
            transport.write(data)

    def pause_writing(self) -> None:  # asyncio: more than the high-water mark is queued
        transport = self.transport
        if transport is None or transport.is_closing():
            return
        unsent = transport.get_write_buffer_size()
        self.runtime.journal.event(
            "client_dropped",
            f"{self.label} stopped reading: {unsent} bytes unsent "
            f"(limit {MAX_UNSENT_BYTES_PER_CLIENT} bytes)",
        )
        transport.abort()

    def resume_writing(self) -> None:
        return None


class DirectSender:
    """Writes to one client from any thread: the tick thread's output packages, the event
    loop's replies; drops the client when it stops reading (bounded buffers).

    Bytes go to the socket with a non-blocking ``send`` on its descriptor, in order, under one
    lock: no event-loop wake-up per package. What the kernel does not take waits in a backlog
    that the next send (or :meth:`flush`, every control tick) retries; a backlog above
    :data:`MAX_UNSENT_BYTES_PER_CLIENT` drops the client with a ``client_dropped`` event, as
    :class:`BoundedSender` does. The asyncio transport keeps reading and closing the socket.
    """

    runtime: ServerHost
    transport: asyncio.Transport | None
    label = "client"

    def start_sending(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        sock = transport.get_extra_info("socket")
        self._fd = -1 if sock is None else sock.fileno()
        self._backlog = bytearray()
        self._send_lock = threading.Lock()
        self._loop = asyncio.get_running_loop()

    def stop_sending(self) -> None:
        """The connection is lost: no write after this (the descriptor closes next)."""
        with self._send_lock:
            self._fd = -1
            self._backlog.clear()

    def send(self, data: bytes) -> None:
        """Queue ``data`` for the client (nothing once the connection is closing or lost)."""
        transport = self.transport
        if transport is None or transport.is_closing():
            return
        with self._send_lock:
            if self._fd < 0:
                return
            if self._backlog:
                self._backlog += data
                self._flush_locked()
                return
            sent = self._write_locked(data)
            if sent < len(data):
                self._backlog += memoryview(data)[sent:]
                self._check_backlog_locked()

    def flush(self) -> None:
        """Retry the backlog (the tick thread, once per control tick)."""
        if self._backlog:
            with self._send_lock:
                if self._fd >= 0 and self._backlog:
                    self._flush_locked()

    def _flush_locked(self) -> None:
        sent = self._write_locked(self._backlog)
        del self._backlog[:sent]
        self._check_backlog_locked()

    def _write_locked(self, data: bytes | bytearray) -> int:
        try:
            return os.write(self._fd, data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:  # the peer is gone: the transport reports the loss
            self._fd = -1
            self._backlog.clear()
            return len(data)

    def _check_backlog_locked(self) -> None:
        if len(self._backlog) <= MAX_UNSENT_BYTES_PER_CLIENT:
            return
        unsent = len(self._backlog)
        self._fd = -1
        self._backlog.clear()
        self.runtime.journal.event(
            "client_dropped",
            f"{self.label} stopped reading: {unsent} bytes unsent "
            f"(limit {MAX_UNSENT_BYTES_PER_CLIENT} bytes)",
        )
        transport = self.transport
        if transport is not None:
            self._loop.call_soon_threadsafe(transport.abort)


READ_CHUNK_BYTES = 65536
"""Most bytes read from an RTDE socket at once."""
SO_TIMESTAMPNS = 35
"""Linux ``SO_TIMESTAMPNS`` (= ``SCM_TIMESTAMPNS``; the ``socket`` module does not export it):
each read reports when the kernel received its last byte, ``struct timespec`` in
``CLOCK_REALTIME``."""
_TIMESPEC = struct.Struct("@qq")
_ANCILLARY_BYTES = socket.CMSG_SPACE(_TIMESPEC.size)


def kernel_stamps_supported() -> bool:
    """Whether this system reports kernel receive times with :data:`SO_TIMESTAMPNS`: Linux on
    an architecture whose socket option numbers are the generic ones (x86, ARM, RISC-V...)."""
    import platform

    machine = platform.machine().lower()
    generic = not machine.startswith(("alpha", "parisc", "sparc", "mips", "hppa"))
    return sys.platform.startswith("linux") and generic


MAX_CLOCK_BRACKET_NS = 20_000
"""Widest pair of monotonic readings around a realtime reading that measures the clocks'
offset, ns: a thread preempted between the readings (a loaded machine) would measure its own
pause into the offset, and shift a receive time by as much (even before the previous one)."""
CLOCK_BRACKET_TRIES = 4
"""Measurements of the offset before the last good one is kept instead."""


def realtime_offset_ns(previous_ns: int | None = None) -> int:
    """``CLOCK_REALTIME - CLOCK_MONOTONIC`` now, ns: a realtime reading less the midpoint of
    the monotonic readings just before and after it, taken again while the two are more than
    :data:`MAX_CLOCK_BRACKET_NS` apart (the thread was preempted among them), up to
    :data:`CLOCK_BRACKET_TRIES` times; then ``previous_ns`` (the last offset measured well)
    is returned, or without one the narrowest measurement. Both clocks run at the same,
    NTP-slewed, rate: the offset changes only when the realtime clock is stepped."""
    best_width, best_ns = -1, 0
    for _ in range(CLOCK_BRACKET_TRIES):
        before = time.monotonic_ns()
        real = time.time_ns()
        after = time.monotonic_ns()
        width = after - before
        offset_ns = real - (before + after) // 2
        if width <= MAX_CLOCK_BRACKET_NS:
            return offset_ns
        if best_width < 0 or width < best_width:
            best_width, best_ns = width, offset_ns
    return best_ns if previous_ns is None else previous_ns


def kernel_arrival_ns(
    ancillary: list[tuple[int, int, bytes]], offset_ns: int | None = None
) -> int | None:
    """The kernel receive time of a read, on the monotonic clock (ns), from its ancillary
    data, or None when it carries none. The kernel stamps ``CLOCK_REALTIME``; ``offset_ns``
    is the clocks' offset (:func:`realtime_offset_ns`, measured now when not given). A time
    after now (a clock step between arrival and read) is clamped to now."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            sec, nsec = _TIMESPEC.unpack_from(data)
            if offset_ns is None:
                offset_ns = realtime_offset_ns()
            now_ns = time.monotonic_ns()
            stamp_ns = sec * 1_000_000_000 + nsec - offset_ns
            return stamp_ns if stamp_ns <= now_ns else now_ns
    return None


class RtdeProtocol(DirectSender, asyncio.Protocol):
    """One RTDE client connection.

    Its bytes are read by the tick thread, not the event loop: the connection pauses the
    transport's reading and hands a duplicate of the socket's descriptor (:attr:`read_fd`) to
    the runtime, whose tick thread waits on the RTDE sockets until the next tick's deadline
    and calls :meth:`read_ready` when one has data, with the time it woke as the arrival
    time (or the kernel's receive time, :attr:`kernel_stamps`). An input package therefore
    costs one wake-up of one thread, with no event-loop turn and no hand-over between
    threads. End of stream and errors go back to the event loop, which closes the transport
    (:meth:`connection_lost` then releases the descriptor).
    """

    def __init__(self, runtime: ServerHost, connection_id: int) -> None:
        self.runtime = runtime
        spec = runtime.controller.spec
        self.conn = RtdeServerConnection(
            connection_id, ControllerVersion(*spec.version), spec.control_rate_hz,
            runtime.ownership,
        )  # fmt: skip
        self.transport: asyncio.Transport | None = None
        self.peer = ""
        self.read_fd = -1
        """The tick thread's descriptor of this socket (a duplicate), -1 when not reading."""
        self._read_sock: socket.socket | None = None
        self.kernel_stamps = False
        """Reads carry the kernel's receive time (:data:`SO_TIMESTAMPNS`): the arrival time of
        an input package is when it reached the socket, not when the tick thread read it."""
        self._clock_offset_ns: int | None = None
        """The last :func:`realtime_offset_ns` (the kernel's times to the monotonic clock)."""
        self._last_arrival_ns = 0
        """The arrival time of the last read (monotonic ns): a read's bytes came after the
        previous read's (one TCP stream), so no arrival time is earlier."""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        with self.runtime.lock:
            self._connection_made(transport)

    def connection_lost(self, exc: Exception | None) -> None:
        self.stop_sending()
        with self.runtime.lock:
            self._connection_lost()

    def data_received(self, data: bytes) -> None:
        arrival_ns = time.monotonic_ns()
        with self.runtime.lock:
            self._data_received(data, arrival_ns)

    def _connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.start_sending(transport)
        self.peer = str(transport.get_extra_info("peername"))
        self.label = f"rtde #{self.conn.connection_id} from {self.peer}"
        self.runtime.rtde_connections.add(self)
        self.runtime.journal.event("connect", f"rtde #{self.conn.connection_id} from {self.peer}")
        sock = transport.get_extra_info("socket")
        if sock is not None:  # the tick thread reads from now on (see the class doc)
            transport.pause_reading()  # type: ignore[attr-defined]
            reader = socket.socket(fileno=os.dup(sock.fileno()))
            reader.setblocking(False)
            if kernel_stamps_supported():
                try:
                    reader.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
                    self.kernel_stamps = True
                except OSError:
                    self.kernel_stamps = False
            self._read_sock = reader
            self.read_fd = reader.fileno()
            self.runtime.rtde_readers_changed()

    def _stop_reading(self) -> None:
        """Release the tick thread's descriptor (under the runtime lock)."""
        if self.read_fd >= 0:
            if self._read_sock is not None:
                self._read_sock.close()
                self._read_sock = None
            self.read_fd = -1
            self.runtime.rtde_readers_changed()

    def read_ready(self, arrival_ns: int) -> None:
        """The socket has data (the tick thread, under the runtime lock): read and handle it;
        at the end of the stream or an error, stop reading and let the event loop close. The
        packages' arrival time is the kernel's receive time when the read carries one
        (:attr:`kernel_stamps`), else ``arrival_ns`` (monotonic ns, when the tick thread
        woke). Packages that waited together share the later time (the kernel merges
        segments queued unread, and their stamps with them); no read's time is before the
        previous read's."""
        reader = self._read_sock
        if self.read_fd < 0 or reader is None:
            return
        data: bytes | None
        try:
            data, ancillary, _, _ = reader.recvmsg(READ_CHUNK_BYTES, _ANCILLARY_BYTES)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = None
        if data:
            if self.kernel_stamps:
                self._clock_offset_ns = offset = realtime_offset_ns(self._clock_offset_ns)
                arrival_ns = kernel_arrival_ns(ancillary, offset) or arrival_ns
            if arrival_ns < self._last_arrival_ns:  # a clock step: keep the stream's order
                arrival_ns = self._last_arrival_ns
            self._last_arrival_ns = arrival_ns
            self._data_received(data, arrival_ns)
            return
        self._stop_reading()
        transport = self.transport
        if transport is not None:
            self._loop.call_soon_threadsafe(transport.close if data == b"" else transport.abort)

    def _connection_lost(self) -> None:
        self._stop_reading()
        self.runtime.rtde_connections.discard(self)
        self.conn.close()
        self.runtime.journal.event(
            "disconnect", f"rtde #{self.conn.connection_id} from {self.peer}"
        )

    def _data_received(self, data: bytes, arrival_ns: int) -> None:
        transport = self.transport
        if transport is None:
            return
        values = self.conn.input_values(data)  # one whole input package: the streaming case
        if values is not None:
            self.runtime.on_rtde_input(values, arrival_ns)
            return
        for event in self.conn.receive_data(data, arrival_ns):
            if isinstance(event, InputReceived):  # the streaming case first
                self.runtime.on_rtde_input(event.values, event.arrival_ns)
            elif isinstance(event, Reply):
                self.send(event.data)
            elif isinstance(event, PacketDropped):
                self.runtime.journal.event(
                    "dropped_packet", f"rtde #{self.conn.connection_id}: {event.reason}"
                )
                if event.input_names:
                    self.runtime.on_rtde_input_dropped(event.input_names, event.reason)
            elif isinstance(event, ClientText):
                m = event.message
                self.runtime.journal.event("client_text", f"{m.source}: {m.message}")
            elif isinstance(event, StreamingChanged):
                self.runtime.journal.event(
                    "rtde_start" if event.started else "rtde_pause",
                    f"rtde #{self.conn.connection_id}",
                )
            elif isinstance(event, RecipeConfigured):
                rid = event.recipe.recipe_id if event.recipe else "refused"
                names = ",".join(event.names)
                if len(names) > 200:
                    names = f"{names[:200]}... ({len(event.names)} names)"
                self.runtime.journal.event(
                    "rtde_setup",
                    f"rtde #{self.conn.connection_id} {event.direction} {rid}: {names}",
                )
                if event.refusal:
                    self.runtime.journal.event(
                        "rtde_setup_refused",
                        f"rtde #{self.conn.connection_id} {event.direction}: {event.refusal}",
                    )
            elif isinstance(event, ProtocolViolation):
                self.runtime.journal.event(
                    "protocol_violation", f"rtde #{self.conn.connection_id}: {event.reason}"
                )
                self._stop_reading()
                self._loop.call_soon_threadsafe(transport.close)
                return

    def send_outputs_if_due(self) -> None:
        """Called once per control tick by the runtime (the tick thread)."""
        self.flush()
        if self.transport is not None and self.conn.output_due():
            self.send(self.conn.output_package(self.runtime.controller.values))

    def drop(self) -> None:
        """Cut the connection (tests of client reconnection; any thread)."""
        if self.transport is not None:
            self._loop.call_soon_threadsafe(self.transport.abort)


class DashboardProtocol(BoundedSender, asyncio.Protocol):
    """One dashboard client: banner, then one answer line per command line."""

    def __init__(self, runtime: ServerHost) -> None:
        self.runtime = runtime
        self.transport: asyncio.Transport | None = None
        self.buffer = b""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.start_sending(transport)
        self.label = f"dashboard client {transport.get_extra_info('peername')}"
        self.send((BANNER + "\n").encode())
        with self.runtime.lock:
            self.runtime.dashboard_connections.add(self)

    def connection_lost(self, exc: Exception | None) -> None:
        with self.runtime.lock:
            self.runtime.dashboard_connections.discard(self)

    def data_received(self, data: bytes) -> None:
        with self.runtime.lock:
            self._data_received(data)

    def _data_received(self, data: bytes) -> None:
        if self.transport is None:
            return
        self.buffer += data
        while b"\n" in self.buffer:
            line, self.buffer = self.buffer.split(b"\n", 1)
            answer = self.runtime.dashboard.handle(line.decode("utf-8", errors="replace"))
            self.runtime.journal.event("dashboard", f"{line.strip()!r} -> {answer.text!r}")
            self.send((answer.text + "\n").encode())
            if answer.action is Action.CLOSE:
                self.transport.close()
                return
            if answer.action is Action.SHUTDOWN:
                self.runtime.request_stop("dashboard shutdown")
                return
        if len(self.buffer) > MAX_DASHBOARD_LINE_BYTES:
            self.transport.close()

    def drop(self) -> None:
        if self.transport is not None:
            self.transport.abort()


def _writable(fd: int) -> bool:
    """Whether socket ``fd`` takes data now (``select``, where there is no ``poll``)."""
    try:
        return bool(select.select([], [fd], [], 0)[1])
    except (OSError, ValueError):  # closed meanwhile, or beyond FD_SETSIZE: try the write
        return True


class ScriptProtocol(asyncio.Protocol):
    """A client of a script port: every complete program it sends is run (or stored); the
    port's state output (version message, robot state, real-time packets) goes to it.

    The version message and the 10 Hz robot state go through the asyncio transport. The
    real-time packets (every control tick) are written by the tick thread straight to the
    socket (:meth:`realtime_writable`, :meth:`write_realtime`), without an event-loop turn per
    packet: a client that does not read (ur_rtde keeps 30003 open for its script and never
    reads it) fills its socket, and then gets no packets, skipped whole so the stream stays
    framed, until the socket takes data again; the first skip is journaled (``slow_client``).
    """

    def __init__(self, runtime: ServerHost, port: int) -> None:
        self.runtime = runtime
        self.port = port
        self.framer = ProgramFramer()
        self.transport: asyncio.Transport | None = None
        self.skipped_messages = 0
        self._fd = -1
        """The socket's descriptor for real-time packets, -1 once the connection is lost."""
        self._unsent = b""
        """The rest of a real-time packet the kernel took only partly (written first)."""
        self._blocked = False
        """The last real-time packet found the socket full: wait until it is writable."""
        self._poller: select.poll | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        with self.runtime.lock:
            self._connection_made(transport)

    def _connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        self.runtime.script_connections.add(self)
        sock = transport.get_extra_info("socket")
        if sock is not None:  # no kernel autotuning up to MBs for a client that never reads
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, STATE_SOCKET_SNDBUF_BYTES)
            self._fd = sock.fileno()
            if hasattr(select, "poll"):  # else select() below (no poll on Windows)
                self._poller = select.poll()
                self._poller.register(self._fd, select.POLLOUT)
        greeting = self.runtime.script_greeting(self.port)
        if greeting:
            transport.write(greeting)  # type: ignore[attr-defined]

    def connection_lost(self, exc: Exception | None) -> None:
        with self.runtime.lock:  # before asyncio closes the socket: no write after this
            self._fd = -1
            self._unsent = b""
            self.runtime.script_connections.discard(self)
            self._deliver(self.framer.finish())

    def data_received(self, data: bytes) -> None:
        for item in self.framer.feed(data):  # this connection's framer: this thread's alone
            if not isinstance(item, ProgramRejected):  # compiled while the ticks go on
                self.runtime.precompile(item)
            with self.runtime.lock:
                self._deliver([item])

    def _deliver(self, items: list[str | ProgramRejected]) -> None:
        for item in items:
            if isinstance(item, ProgramRejected):
                self.runtime.journal.event(
                    "program_rejected", f"port {self.port}: {item.describe()}"
                )
            else:
                self.runtime.on_program(item, self.port)

    def accepts_state(self) -> bool:
        """Whether the next state message should be written: not to a closed connection nor
        to a client that leaves too much unread (its messages are skipped whole, so the stream
        stays framed; the first skip is journaled)."""
        transport = self.transport
        if transport is None or transport.is_closing():
            return False
        if transport.get_write_buffer_size() > MAX_STATE_BACKLOG_BYTES:
            return self._skip()
        return True

    def realtime_writable(self) -> bool:
        """Whether the next real-time packet should be packed and written (the tick thread,
        under the runtime lock): the connection is open, the rest of a packet the kernel took
        only partly is written, and the socket takes data. Otherwise the packet is skipped
        (:meth:`accepts_state`'s counting and journaling)."""
        fd, transport = self._fd, self.transport
        if fd < 0 or transport is None or transport.is_closing():
            return False
        if self._unsent:
            self._unsent = self._unsent[self._write(fd, self._unsent) :]
            if self._unsent:
                return self._skip()
        elif self._blocked:
            if not (self._poller.poll(0) if self._poller else _writable(fd)):
                return self._skip()
            self._blocked = False
        return True

    def write_realtime(self, message: bytes) -> None:
        """Write one real-time packet straight to the socket (after :meth:`realtime_writable`,
        the tick thread): what the kernel does not take of it is written before the next; a
        full socket skips the packet whole."""
        fd = self._fd
        if fd < 0:
            return
        sent = self._write(fd, message)
        if sent == 0 and message:
            self._blocked = True
            self._skip()
        elif sent < len(message):
            self._unsent = message[sent:]

    def _write(self, fd: int, data: bytes) -> int:
        """Bytes of ``data`` the socket took (0 when full); a socket error (the peer is gone)
        stops the real-time writes, and the transport reports the loss."""
        try:
            return os.write(fd, data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:
            self._fd = -1
            self._unsent = b""
            return len(data)

    def _skip(self) -> bool:
        if not self.skipped_messages:
            self.runtime.journal.event(
                "slow_client", f"port {self.port}: client does not read, state skipped"
            )
        self.skipped_messages += 1
        return False

    def send_state(self, message: bytes) -> None:
        """Write one state message (after :meth:`accepts_state`; the event loop's thread)."""
        if self.transport is not None and not self.transport.is_closing():
            self.transport.write(message)

    def drop(self) -> None:
        if self.transport is not None:
            self.transport.abort()
