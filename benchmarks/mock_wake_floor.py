"""Benchmark: what the mock's wake structure costs with no controller in it (the floor).

``benchmarks/mock_servoj.py`` measures the whole mock. This script measures the part of that
figure no Python code in the mock can remove: a server process whose tick thread does what
the mock's tick thread does around its work, and nothing else. A driver process (not
measured) plays the clients: over loopback TCP it sends one 6-double input package every
period from its own absolute-deadline loop (as ur_rtde's ``initPeriod``/``waitPeriod`` does)
and reads two output connections (a control and a receive client). The server, per period:

``two-wake`` (the mock's structure, exact arrival times)
    wakes on the input package, reads it at once with ``recvmsg`` and its kernel receive
    time (``SO_TIMESTAMPNS``), unpacks it; wakes on the tick deadline, packs and writes one
    output package to each output connection, keeps one state tuple;
``one-wake`` (arrival times lost when two packages wait together)
    wakes only on the tick deadline and reads what has arrived before it, then the same.

It prints the server's CPU (user + system of every thread, ``/proc/PID/stat``, over the wall
time) in % of one core, the wake-ups per second it made, and the load average::

    python benchmarks/mock_wake_floor.py [--mode two-wake|one-wake|both] [--rate-hz 500]
        [--duration-s 10] [--runs 3] [--host 127.0.0.2]

No controller, safety check, recording or RTDE parsing runs in the server: the difference
between this floor and ``mock_servoj.py``'s figure is what all of those cost together.
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import statistics
import struct
import subprocess
import sys
import threading
import time

SO_TIMESTAMPNS = 35
"""Linux ``SO_TIMESTAMPNS``: each read reports the kernel receive time of its last byte."""
INPUT = struct.Struct(">HB6d")
"""An input package: size, type, six doubles (an RTDE data package's shape, 51 bytes)."""
OUTPUT = struct.Struct(">HB" + "d" * 48)
"""An output package: size, type, 48 doubles (what ur_rtde's receive recipe asks, ~387 bytes)."""


def _clock_ticks_s() -> float:
    return 1.0 / os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) * _clock_ticks_s()


def serve(mode: str, rate_hz: float, host: str, port_file: str) -> None:
    """The measured server: accept three connections (input, two outputs), then tick."""
    listener = socket.socket()
    listener.bind((host, 0))
    listener.listen(3)
    with open(port_file, "w") as f:
        f.write(str(listener.getsockname()[1]))
    conns = [listener.accept()[0] for _ in range(3)]
    inp, out_a, out_b = conns
    inp.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    inp.setblocking(False)
    for c in (out_a, out_b):
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    period_ns = round(1e9 / rate_hz)
    states: list[tuple[int, tuple[float, ...]]] = []
    latest: tuple[float, ...] = (0.0,) * 6
    arrivals: list[int] = []
    ancillary = socket.CMSG_SPACE(16)
    fds = [inp.fileno()] if mode == "two-wake" else []
    deadline = time.monotonic_ns() + period_ns
    tick = 0
    while True:
        now = time.monotonic_ns()
        if now < deadline:
            ready = select.select(fds, [], [], (deadline - now) / 1e9)[0]
            if not ready:
                continue
        try:  # at arrival (two-wake) or before the tick (one-wake)
            while True:
                data, anc, _, _ = inp.recvmsg(65536, ancillary)
                if not data:
                    return
                for _, _, stamp in anc:
                    sec, nsec = struct.unpack("@qq", stamp)
                    arrivals.append(sec * 1_000_000_000 + nsec)
                for off in range(0, len(data) - INPUT.size + 1, INPUT.size):
                    latest = INPUT.unpack_from(data, off)[2:]
                if mode == "two-wake":
                    break
        except BlockingIOError:
            pass
        if now < deadline:
            continue
        tick += 1
        package = OUTPUT.pack(OUTPUT.size, 85, *(latest * 8))
        try:
            out_a.send(package)
            out_b.send(package)
        except OSError:
            return
        states.append((deadline, latest))
        deadline += period_ns


def _drive(host: str, port: int, rate_hz: float, duration_s: float) -> None:
    """The clients: send an input package every period, read and drop the outputs."""
    inp = socket.create_connection((host, port))
    inp.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    outs = [socket.create_connection((host, port)) for _ in range(2)]
    stop = threading.Event()

    def drain(c: socket.socket) -> None:
        c.settimeout(0.5)
        while not stop.is_set():
            try:
                if not c.recv(65536):
                    return
            except TimeoutError:
                continue
            except OSError:
                return

    readers = [threading.Thread(target=drain, args=(c,), daemon=True) for c in outs]
    for r in readers:
        r.start()
    period_s = 1.0 / rate_hz
    start = time.monotonic()
    k = 0
    while time.monotonic() - start < duration_s:
        inp.send(INPUT.pack(INPUT.size, 85, *([0.1 * k] * 6)))
        k += 1
        time.sleep(max(0.0, start + k * period_s - time.monotonic()))
    stop.set()
    for c in (inp, *outs):
        c.close()


def run_once(mode: str, rate_hz: float, duration_s: float, host: str) -> tuple[float, float]:
    """One measurement: the server's CPU in % of one core and its context switches per s."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        port_file = os.path.join(tmp, "port")
        cmd = [sys.executable, __file__, "--serve", mode, "--rate-hz", str(rate_hz),
               "--host", host, "--port-file", port_file]  # fmt: skip
        server = subprocess.Popen(cmd)
        try:
            for _ in range(500):
                if os.path.exists(port_file) and open(port_file).read():
                    break
                time.sleep(0.01)
            port = int(open(port_file).read())
            driver = threading.Thread(target=_drive, args=(host, port, rate_hz, duration_s))
            driver.start()
            time.sleep(1.0)  # settle: connections made, first packages through
            cpu0, wall0 = _cpu_s(server.pid), time.monotonic()
            switches0 = _switches(server.pid)
            time.sleep(duration_s - 2.0)
            cpu1, wall1 = _cpu_s(server.pid), time.monotonic()
            switches1 = _switches(server.pid)
            driver.join()
        finally:
            server.kill()
            server.wait()
    wall = wall1 - wall0
    return 100.0 * (cpu1 - cpu0) / wall, (switches1 - switches0) / wall


def _switches(pid: int) -> int:
    """Voluntary context switches of every thread of ``pid`` (each is one wake-up)."""
    total = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{tid}/status") as f:
            for line in f:
                if line.startswith("voluntary_ctxt_switches"):
                    total += int(line.split()[1])
    return total


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mode", choices=("two-wake", "one-wake", "both"), default="both")
    parser.add_argument("--rate-hz", type=float, default=500.0)
    parser.add_argument("--duration-s", type=float, default=10.0)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--host", default="127.0.0.2")
    parser.add_argument("--serve", choices=("two-wake", "one-wake"), help=argparse.SUPPRESS)
    parser.add_argument("--port-file", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.serve:
        serve(args.serve, args.rate_hz, args.host, args.port_file)
        return 0
    if args.duration_s < 4 or args.rate_hz <= 0 or args.runs < 1:
        parser.error("--duration-s must be >= 4 s, --rate-hz > 0 Hz, --runs >= 1")
    modes = ("two-wake", "one-wake") if args.mode == "both" else (args.mode,)
    for mode in modes:
        cpus = []
        for _ in range(args.runs):
            cpu, wakes = run_once(mode, args.rate_hz, args.duration_s, args.host)
            cpus.append(cpu)
            load = " ".join(f"{x:.2f}" for x in os.getloadavg())
            print(f"{mode}: server CPU {cpu:.1f}% of one core, {wakes:.0f} wake-ups/s "
                  f"({args.rate_hz:g} Hz); load average {load}")  # fmt: skip
        print(f"{mode}: median of {args.runs} runs {statistics.median(cpus):.1f}% "
              f"(min {min(cpus):.1f}, max {max(cpus):.1f})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
