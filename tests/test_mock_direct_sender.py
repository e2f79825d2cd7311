"""The tick thread's writer to RTDE clients (:class:`mocks.servers.DirectSender`): bytes from
two threads arrive whole and in order, what the kernel does not take waits in a backlog that
later writes and :meth:`flush` drain, and a client whose backlog passes the bound is dropped
with one ``client_dropped`` event (no sockets beyond a local pair, no mock process)."""

from __future__ import annotations

import asyncio
import socket
import struct
import threading

from mocks.servers import MAX_UNSENT_BYTES_PER_CLIENT, DirectSender
from tests.mockproc import TIMEOUT_UNIT_S


class Journal:
    def __init__(self) -> None:
        self.events: list[tuple[str, str]] = []

    def event(self, kind: str, text: str) -> None:
        self.events.append((kind, text))


class Host:
    def __init__(self) -> None:
        self.journal = Journal()


class Sender(DirectSender):
    def __init__(self) -> None:
        self.runtime = Host()  # type: ignore[assignment]
        self.label = "rtde #1 from test"


class PairTransport(asyncio.Transport):
    """The asyncio side of the pair: only what DirectSender asks of a transport."""

    def __init__(self, sock: socket.socket) -> None:
        super().__init__()
        self.sock = sock
        self.aborted = threading.Event()

    def get_extra_info(self, name: str, default: object = None) -> object:
        return self.sock if name == "socket" else default

    def is_closing(self) -> bool:
        return self.aborted.is_set()

    def abort(self) -> None:
        self.aborted.set()


def _receive_all(sock: socket.socket, n_bytes: int) -> bytes:
    sock.settimeout(TIMEOUT_UNIT_S)
    chunks, got = [], 0
    while got < n_bytes:
        chunk = sock.recv(1 << 20)
        assert chunk, "the sender closed early"
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def test_two_threads_write_whole_packages_in_order_through_the_backlog() -> None:
    async def run() -> None:
        ours, theirs = socket.socketpair()
        ours.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
        ours.setblocking(False)
        sender, transport = Sender(), PairTransport(ours)
        sender.start_sending(transport)
        size = 1000  # 600 packages, 600 kB: far past SO_SNDBUF, below the drop bound
        packages = [struct.pack("<I", k) + bytes([k % 251]) * (size - 4) for k in range(600)]
        half = len(packages) // 2
        worker = threading.Thread(target=lambda: [sender.send(p) for p in packages[:half]])
        worker.start()  # the tick thread's packages and the event loop's replies, at once
        for p in packages[half:]:
            sender.send(p)
        worker.join(TIMEOUT_UNIT_S)
        assert sender._backlog, "the kernel took everything: the backlog was never exercised"
        received = bytearray()
        theirs.settimeout(TIMEOUT_UNIT_S)
        while len(received) < size * len(packages):
            received += theirs.recv(1 << 20)
            sender.flush()  # the tick thread's per-tick retry
        chunks = [bytes(received[i : i + size]) for i in range(0, len(received), size)]
        order = [struct.unpack("<I", c[:4])[0] for c in chunks]
        assert [packages[k] for k in order] == chunks  # every package whole, none interleaved
        assert sorted(order) == list(range(len(packages)))
        for mine in (range(half), range(half, len(packages))):  # each thread's order kept
            assert [k for k in order if k in mine] == list(mine)
        assert not sender._backlog and not transport.aborted.is_set()
        assert sender.runtime.journal.events == []  # type: ignore[attr-defined]
        sender.stop_sending()
        sender.send(b"after the loss")  # dropped silently: the descriptor is about to close
        ours.close()
        theirs.close()

    asyncio.run(run())


def test_a_client_that_stops_reading_is_dropped_once_at_the_bound() -> None:
    async def run() -> None:
        ours, theirs = socket.socketpair()
        ours.setblocking(False)
        sender, transport = Sender(), PairTransport(ours)
        sender.start_sending(transport)
        package = b"x" * 4096
        for _ in range(2 * MAX_UNSENT_BYTES_PER_CLIENT // len(package) + 64):
            sender.send(package)  # never read
        await asyncio.sleep(0)  # the abort is handed to the event loop
        await asyncio.sleep(0)
        assert transport.aborted.is_set()
        events = sender.runtime.journal.events  # type: ignore[attr-defined]
        assert [kind for kind, _ in events] == ["client_dropped"]
        assert f"(limit {MAX_UNSENT_BYTES_PER_CLIENT} bytes)" in events[0][1]
        assert not sender._backlog  # its memory is released at once
        ours.close()
        theirs.close()

    asyncio.run(run())
