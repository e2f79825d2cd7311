"""The running mock: an asyncio loop with the servers, and a tick thread for the control tick.

:class:`MockRuntime` owns the :class:`~mocks.controller.Controller`, binds the standard UR ports
on one loopback address and ticks the controller at its control rate (8 ms CB3, 2 ms
e-Series) in a thread of its own. The thread waits for the next absolute monotonic deadline in
``select()`` on the RTDE sockets (a microsecond timeout, where the event loop's timers wake up
to 1 ms late); a tick that is late runs as soon as possible and the schedule catches up, so the
controller time never drifts from the wall clock. An RTDE input package that arrives first is
read by the same thread as it comes (:meth:`mocks.servers.RtdeProtocol.read_ready`) and taken
by the tick before whose next deadline it arrived (:mod:`mocks.input_order`: a tick more than
a period late takes only its own period's packages). After each tick the thread writes every
started RTDE connection's due data package straight to its socket
(:class:`mocks.servers.DirectSender`); the event loop accepts and closes connections and
serves the dashboard, the script ports and Modbus.

Where the kernel reports receive times (Linux ``SO_TIMESTAMPNS``), an input package's arrival
time is the kernel's receive time (:attr:`mocks.servers.RtdeProtocol.kernel_stamps`), not the
moment the tick thread woke: a package that comes while a tick runs keeps its own time.

One lock (:attr:`MockRuntime.lock`, a :class:`mocks.input_order.ControllerLock`) serializes the
tick thread and the event loop's callbacks, so a tick sees every input package either entirely
or not at all; the event loop's actions (a program arriving, a dashboard command) come after
the packages already read, which are applied first.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import os
import select
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from drivers.wire.errors import RtdeProtocolError
from drivers.wire.mcap_records import EventLevel, RecordingWriteError
from drivers.wire.rtde_protocol import TextMessage
from planner.calibration import ArmCalibration
from planner.controllers import ControllerGeneration
from planner.robot import RobotModel

from .controller import Controller
from .dashboard import Dashboard
from .input_order import ALWAYS_DUE_NS, ControllerLock, PendingInputs
from .loopback import check_loopback
from .primary_state import ScriptPortOutput, roles_of_ports
from .recording import MockJournal, event_level
from .rtde_connection import InputOwnership
from .servers import DashboardProtocol, RtdeProtocol, ScriptProtocol
from .urcontrol import UrRtdeControlScript, deliver_input, is_ur_rtde_control_script

if TYPE_CHECKING:
    from urscript.errors import ScriptError

    from .script_host import ScriptProgram

RTDE_PORT = 30004
DASHBOARD_PORT = 29999
SCRIPT_PORTS = (30001, 30002, 30003)
CLIENT_TEXT_EVENTS = frozenset({"protective_stop", "watchdog", "rejected_setpoint",
                                "script_error", "runtime_error", "program_rejected",
                                "text_message"})  # fmt: skip
"""Events also sent as RTDE text messages (``M``) to started clients, the way the controller
reports them, at the RTDE level of their severity (:func:`mocks.recording.event_level`)."""
RTDE_TEXT_LEVELS = {EventLevel.ERROR: 1, EventLevel.WARNING: 2, EventLevel.INFO: 3}
"""RTDE text message levels (UR's guide: 0 exception, 1 error, 2 warning, 3 info)."""
INPUT_EVENTS_PER_S = 20.0
"""Average rate of ``rtde_input`` events (packages that are no control-script command), 1/s."""
MAX_STORED_PROGRAMS = 64
"""Programs (other than ur_rtde's script) kept in memory, newest last, as ``(port, source)``."""
MAX_CATCH_UP_TICKS = 50
"""When the loop stalls longer than this many ticks, the missed ticks are skipped, not replayed."""
STALE_SET_PAUSE_S = 0.0005
"""Pause after a wait on a descriptor set that was closed meanwhile (then waits anew), s."""
SELECT_FD_LIMIT = 1024
"""``FD_SETSIZE``: ``select`` takes descriptors below it only."""
TICK_THREAD_JOIN_S = 5.0
"""Longest wait for the tick thread to end once asked (it sleeps at most one period), s."""
LOG = logging.getLogger("urtraj.mock")


@dataclass(frozen=True)
class Ports:
    """TCP ports the mock binds (the standard UR ports unless a test asks otherwise)."""

    rtde: int = RTDE_PORT
    dashboard: int = DASHBOARD_PORT
    script: tuple[int, ...] = SCRIPT_PORTS


class MockRuntime:
    """Servers + controller + tick loop of one mock controller."""

    def __init__(
        self, spec: ControllerGeneration, journal: MockJournal,
        calibration: ArmCalibration | None = None, robot: RobotModel | None = None,
        programs_dir: Path | None = None,
    ) -> None:  # fmt: skip
        """``robot``: the nominal arm (default the generation's default robot); a
        ``calibration`` (for that arm) makes the controller's kinematics the calibrated ones."""
        self.journal = journal
        nominal = spec.default_robot if robot is None else robot
        arm = nominal if calibration is None else calibration.apply(nominal)
        self.controller = Controller(spec, journal, arm)
        self.script_output = ScriptPortOutput(self.controller, calibration)
        if self.script_output.realtime_layout is None:
            version = ".".join(str(v) for v in spec.version[:2])
            journal.event("not_modelled", f"the real-time interface layout of {version} is not "
                          "modelled: 30003 accepts programs but sends no state")  # fmt: skip
        self.dashboard = Dashboard(self.controller, programs_dir, self._run_loaded_program)
        self.ownership = InputOwnership()
        self.rtde_connections: set[RtdeProtocol] = set()
        self.dashboard_connections: set[DashboardProtocol] = set()
        self.script_connections: set[ScriptProtocol] = set()
        self.stored_programs: deque[tuple[int, str]] = deque(maxlen=MAX_STORED_PROGRAMS)
        self.script: UrRtdeControlScript | None = None
        self.program_runner: Callable[[str, int], bool] | None = self._run_with_interpreter
        self.save_programs_dir: Path | None = None
        self.pending_inputs = PendingInputs(self._apply_input)
        """Input packages read that no tick has taken yet (while the tick loop runs)."""
        self.lock = ControllerLock(self._catch_up)
        """Serializes the tick thread and the event loop's callbacks (see the module doc)."""
        self._readers: dict[int, RtdeProtocol] = {}
        """RTDE connections the tick thread reads, by descriptor (replaced whole, never
        changed in place, so the tick thread can wait on a snapshot without the lock)."""
        self._wake_r, self._wake_w = os.pipe()
        self._wait_set: tuple[dict[int, RtdeProtocol], int, list[int], int] = (
            {},
            self._wake_r,
            [self._wake_r],
            self._wake_r,
        )
        """What the tick thread waits on, replaced whole: :attr:`_readers`, the wake pipe's
        descriptor, every descriptor, the largest."""
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self.stop_event = asyncio.Event()
        self.stop_reason = ""
        self._next_connection_id = 1
        self._servers: list[asyncio.base_events.Server] = []
        self._host, self._ports = "127.0.0.1", Ports()
        self._script_roles = (self._ports.script, roles_of_ports(self._ports.script))
        """The script ports and their roles (:func:`roles_of_ports`), looked up every tick."""
        self._loop: asyncio.AbstractEventLoop | None = None
        self._precompiled: tuple[str, tuple[str, ScriptProgram | ScriptError] | None] | None = None
        """The program :meth:`precompile` compiled last, ``(source, what _compile gave)``."""
        self._input_budget = 2 * INPUT_EVENTS_PER_S
        self._input_budget_ns = time.monotonic_ns()
        self._inputs_not_journaled = 0
        journal.listeners.append(self._event_to_clients)
        journal.failure_listeners.append(self._recording_failed)

    def _recording_failed(self, error: RecordingWriteError) -> None:
        """The recording failed (any thread): stop serving; the CLI exits with its status."""
        reason = f"recording failed: {error.reason}"
        if self._loop is None:
            self.request_stop(reason)
        else:
            self._loop.call_soon_threadsafe(self.request_stop, reason)

    def _event_to_clients(self, kind: str, text: str) -> None:
        """Forward selected events as RTDE text messages (thread-safe)."""
        if kind not in CLIENT_TEXT_EVENTS or self._loop is None:
            return
        level = RTDE_TEXT_LEVELS.get(event_level(kind), 3)
        message = TextMessage(text.encode()[:255].decode(errors="ignore"), "Controller", level)
        frame = message.pack()

        def send() -> None:
            with self.lock:
                for conn in list(self.rtde_connections):
                    if conn.conn.started:
                        conn.send(frame)

        self._loop.call_soon_threadsafe(send)

    # ------------------------------------------------------------------ inputs
    def on_rtde_input(self, values: Mapping[str, object], arrival_ns: int) -> None:
        """A validated input package from any RTDE connection (under :attr:`lock`).

        It is applied at once, unless the tick thread is more than a period behind: then the
        control tick before whose next deadline it arrived (``arrival_ns``, monotonic ns)
        applies it (:class:`mocks.input_order.PendingInputs`).
        """
        self.pending_inputs.add(values, arrival_ns)

    def _apply_input(self, values: Mapping[str, object], arrival_ns: int) -> None:
        """Journal (when no control-script command) and apply one input package."""
        script = self.script
        if script is None or script.command_register not in values:
            self._journal_input(values, arrival_ns)
        deliver_input(self.controller, script, values, arrival_ns)

    def on_rtde_input_dropped(self, names: tuple[str, ...], reason: str) -> None:
        """An input package of wrong size was dropped: if it carried a control-script command,
        the script fails (runtime error) so that ur_rtde's waiting call returns False or raises
        instead of hanging until its timeout (ur_rtde 1.6.5 sends getForwardKinematics(q,
        tcp_offset) in a recipe too small for its 12 values)."""
        self.pending_inputs.apply_all()  # the packages that came before it
        script = self.script
        if script is None or self.controller.program is None:
            return
        if f"input_int_register_{script.off}" in names:
            text = f"rtde_control: a command package was dropped ({reason})"
            self.journal.event("runtime_error", text)
            self.controller.stop_program(f"runtime error: {text}")

    def _journal_input(self, values: Mapping[str, object], arrival_ns: int) -> None:
        """Journal a package that is no control-script command (e.g. RTDEIOInterface writes).

        Only packages that change a value are journaled, at most :data:`INPUT_EVENTS_PER_S`
        per second on average (bursts of twice that), so a 500 Hz register stream cannot
        flood the recording; the number left out is journaled with the next one.
        """
        c = self.controller
        if all(c.values.get(k) == v for k, v in values.items()):
            return
        elapsed_s = (arrival_ns - self._input_budget_ns) / 1e9
        self._input_budget_ns = arrival_ns
        self._input_budget = min(
            2 * INPUT_EVENTS_PER_S, self._input_budget + elapsed_s * INPUT_EVENTS_PER_S
        )
        if self._input_budget < 1:
            self._inputs_not_journaled += 1
            return
        self._input_budget -= 1
        text = ", ".join(f"{k}={v}" for k, v in values.items())
        if self._inputs_not_journaled:
            text += f" ({self._inputs_not_journaled} earlier packages not journaled)"
            self._inputs_not_journaled = 0
        self.journal.event("rtde_input", text)

    def on_program(self, source: str, port: int) -> None:
        """A complete program arrived on a script port."""
        c = self.controller
        if self.save_programs_dir is not None:
            n = len(list(self.save_programs_dir.glob("program_*.script"))) + 1
            (self.save_programs_dir / f"program_{n:04d}_port{port}.script").write_text(source)
        if not c.ready_to_run:  # powered off, brakes engaged, or protective stop
            mode = "PROTECTIVE_STOP" if c.protective_stopped else c.robot_mode.name
            self.journal.event("program_rejected", f"port {port}: robot is not ready ({mode})")
            return
        if is_ur_rtde_control_script(source):
            self.script = UrRtdeControlScript(c, self.journal, source)
            self.journal.event("program_received", f"ur_rtde control script on {port}")
            c.start_program("rtde_control", self.script.step)
            return
        self.stored_programs.append((port, source))
        if self.program_runner is not None and self.program_runner(source, port):
            return
        first = source.splitlines()[0] if source else ""
        self.journal.event("program_stored", f"port {port}: {first[:80]}")

    def _run_loaded_program(self, source: str, name: str) -> bool:
        """The dashboard's ``play`` of a loaded program: run it as if sent on a script port."""
        if self.program_runner is None or not self.program_runner(source, 0):
            return False
        self.controller.program_name = name
        return True

    def precompile(self, source: str) -> None:
        """Parse and compile a program that has just arrived on a script port, before
        :attr:`lock` is taken for :meth:`on_program` (the event loop's thread): compiling a
        long program takes tens of milliseconds (a 1,000-line servoj program ~40-80 ms), and
        the controller's loop runs on meanwhile, as it does while a controller compiles;
        under the lock, the tick thread would stall and then catch up or skip ticks.
        :meth:`_run_with_interpreter` takes the result (a program it is not given it compiles
        itself, under the lock: a program the dashboard plays)."""
        if self.program_runner != self._run_with_interpreter or is_ur_rtde_control_script(source):
            self._precompiled = None
            return
        self._precompiled = (source, self._compile(source))

    def _compile(self, source: str) -> tuple[str, ScriptProgram | ScriptError] | None:
        """``(name, program)`` of ``source`` compiled (one-line programs wrapped in a
        function), ``(name, error)`` when the compiler refuses it, None without the
        interpreter."""
        try:
            from urscript.errors import ScriptError

            from .script_host import ScriptProgram
        except ImportError:
            return None
        first = source.lstrip().split("\n", 1)[0]
        if not first.startswith(("def ", "sec ")):  # a one-line program: wrap it
            source = f"def urtraj_line():\n  {source.strip()}\nend\n"
            first = "def urtraj_line():"
        name = first.split()[1].split("(")[0]
        program = ScriptProgram(self.controller, self.journal, source, name)
        try:  # refused before it starts, like the controller's compiler
            program.compile()
        except ScriptError as exc:
            return name, exc
        return name, program

    def _run_with_interpreter(self, source: str, port: int) -> bool:
        """Run a URScript program with :mod:`urscript`'s interpreter (False if unavailable).

        ``port`` 0: a program the dashboard loaded and played."""
        prepared, self._precompiled = self._precompiled, None
        compiled = prepared[1] if prepared is not None and prepared[0] == source else None
        if compiled is None:
            compiled = self._compile(source)
        if compiled is None:
            return False
        name, program = compiled
        if isinstance(program, Exception):  # the compiler's refusal
            self.journal.event("script_error", f"{name}: {program}")
            return True
        self.script = None
        self.controller.start_program(name, program.step, program.cancel)
        origin = f"on {port}" if port else "from the dashboard"
        self.journal.event("program_received", f"URScript program {name} {origin}")
        program.start()
        return True

    def rtde_readers_changed(self) -> None:
        """Refresh the tick thread's sets of RTDE sockets and wake it (under :attr:`lock`)."""
        readers = {c.read_fd: c for c in self.rtde_connections if c.read_fd >= 0}
        fds = [self._wake_r, *readers]
        self._readers = readers
        self._wait_set = (readers, self._wake_r, fds, max(fds))
        self._wake_tick_thread()

    def _wake_tick_thread(self) -> None:
        if self._wake_w < 0:
            return
        try:
            os.write(self._wake_w, b"\0")
        except (BlockingIOError, OSError):
            pass  # already woken (the pipe is full), or closed

    def call_locked(self, function: Callable[..., object], *args: object) -> None:
        """``function(*args)`` under :attr:`lock` (signal handlers that act on the controller)."""
        with self.lock:
            function(*args)

    def request_stop(self, reason: str) -> None:
        self.stop_reason = self.stop_reason or reason
        self.stop_event.set()

    # ------------------------------------------------------ script-port state
    def script_greeting(self, port: int) -> bytes:
        """Primary and secondary ports greet with the version message; real-time does not."""
        role = roles_of_ports(self._ports.script).get(port)
        return self.script_output.version_message if role in ("primary", "secondary") else b""

    def _send_script_port_state(self, controller_time_ns: int) -> None:
        """After a tick: the real-time packet to 30003 clients (written by this thread), and
        every 0.1 s of controller time the robot state message to 30001/30002 clients (by the
        event loop); each packed once, only if someone listens."""
        out = self.script_output
        state_due = out.state_due(controller_time_ns)  # the 10 Hz clock runs without clients
        if not self.script_connections:
            return
        roles = self._script_roles
        if roles[0] != self._ports.script:  # restarted on other ports (tests)
            roles = self._script_roles = (self._ports.script, roles_of_ports(self._ports.script))
        state = realtime = b""
        writes: list[tuple[ScriptProtocol, bytes]] = []
        for conn in list(self.script_connections):
            role = roles[1].get(conn.port)
            if role == "realtime":  # every tick: straight to the socket (ScriptProtocol)
                if out.realtime_layout is not None and conn.realtime_writable():
                    realtime = realtime or out.realtime_packet()
                    conn.write_realtime(realtime)
            elif role in ("primary", "secondary") and state_due and conn.accepts_state():
                state = state or out.state_message()
                writes.append((conn, state))
        if writes and self._loop is not None:  # the asyncio transports: written by the loop
            self._loop.call_soon_threadsafe(_write_states, writes)

    def drop_connections(self) -> None:
        """Abort every client socket (emulates a network loss)."""
        with self.lock:
            self._drop_connections()

    def _drop_connections(self) -> None:
        for group in (self.rtde_connections, self.dashboard_connections, self.script_connections):
            for conn in list(group):
                conn.drop()  # type: ignore[attr-defined]
        self.journal.event("drop_connections", "all client sockets aborted")

    async def restart_servers(self, offline_s: float) -> None:
        """Emulate a controller restart: stop listening, abort clients, listen again later.

        While offline, connection attempts are refused (as during a reboot), so a client's
        automatic reconnection fails instead of racing with the restart.
        """
        for server in self._servers:
            server.close()
        with self.lock:
            self._drop_connections()
            self.controller.stop_program("controller restart", decelerate=False)
        for server in self._servers:
            await server.wait_closed()
        self._servers.clear()
        await asyncio.sleep(offline_s)
        await self.start(self._host, self._ports)
        self.journal.event("servers_restarted", f"listening again after {offline_s:g} s")

    # ----------------------------------------------------------------- serving
    async def start(self, host: str, ports: Ports = Ports()) -> None:
        """Bind every server on ``host`` (127.0.0.0/8 only)."""
        check_loopback(host)
        self._host, self._ports = host, ports
        loop = asyncio.get_running_loop()
        self._loop = loop

        def rtde_factory() -> RtdeProtocol:
            conn_id = self._next_connection_id
            self._next_connection_id += 1
            return RtdeProtocol(self, conn_id)

        self._servers.append(await loop.create_server(rtde_factory, host, ports.rtde))
        self._servers.append(
            await loop.create_server(lambda: DashboardProtocol(self), host, ports.dashboard)
        )
        for port in ports.script:
            factory = functools.partial(ScriptProtocol, self, port)
            self._servers.append(await loop.create_server(factory, host, port))

    async def run_ticks(self) -> None:
        """Tick the controller on its schedule (in the tick thread) until :attr:`stop_event`
        is set or this coroutine is cancelled; an exception in a tick ends it with that
        exception (the CLI then stops the mock: "control loop failed")."""
        loop = asyncio.get_running_loop()
        failed: asyncio.Future[None] = loop.create_future()
        halt = threading.Event()

        def report(exc: BaseException) -> None:
            if not failed.done():
                failed.set_exception(exc)

        def run() -> None:
            try:
                self._tick_loop(halt)
            except Exception as exc:  # noqa: BLE001 (re-raised by run_ticks below)
                LOG.debug("tick thread failed", exc_info=exc)
                loop.call_soon_threadsafe(report, exc)

        thread = threading.Thread(target=run, name="mock-tick", daemon=True)
        stopped = asyncio.ensure_future(self.stop_event.wait())
        thread.start()
        try:
            await asyncio.wait((failed, stopped), return_when=asyncio.FIRST_COMPLETED)
            if failed.done():
                failed.result()
        finally:
            halt.set()
            self._wake_tick_thread()
            stopped.cancel()
            await loop.run_in_executor(None, thread.join, TICK_THREAD_JOIN_S)

    def _tick_loop(self, halt: threading.Event) -> None:
        """The tick thread: wait for each absolute deadline (reading RTDE input meanwhile),
        then tick under :attr:`lock`. A thread behind its deadlines (a tick longer than the
        period) does not wait, but still reads the input that has arrived before each tick:
        a late controller still takes every package (and watchdog kick) the clients sent,
        each by the tick of its period (:meth:`on_rtde_input`)."""
        period_ns = round(self.controller.dt_s * 1e9)
        deadline = time.monotonic_ns() + period_ns
        pending = self.pending_inputs
        raw_lock = self.lock.raw  # this thread never catches up with itself
        journal = self.journal
        with self.lock:
            self.lock.tick_thread = journal.tick_thread = threading.get_ident()
        try:
            waited = False
            while not halt.is_set():
                pending.due_before_ns = deadline + period_ns  # what the next tick takes
                now = time.monotonic_ns()
                if now < deadline:
                    self._wait_and_read((deadline - now) / 1e9)
                    waited = True
                    continue
                if not waited:  # behind schedule: still take the input that has arrived, so
                    self._wait_and_read(0.0)  # a late tick never starves the clients (watchdog)
                waited = False
                with raw_lock:
                    if now - deadline > MAX_CATCH_UP_TICKS * period_ns:
                        missed = (now - deadline) // period_ns
                        self.journal.event("tick_overrun", f"skipped {missed} control ticks")
                        deadline += missed * period_ns
                    journal.tick_time_ns = deadline  # the tick's events carry its time
                    try:
                        if pending:  # what arrived before the next tick's deadline
                            pending.apply_due(deadline + period_ns)
                        self._tick_once(deadline, period_ns)
                    finally:
                        journal.tick_time_ns = None
                deadline += period_ns
        finally:  # a package read and not yet taken is applied now (and recorded)
            with self.lock:
                pending.due_before_ns = ALWAYS_DUE_NS
                self.lock.tick_thread = journal.tick_thread = None
                pending.apply_all()

    def _wait_and_read(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for RTDE input (or a wake-up) and handle what arrived.

        The wait ends on the tick's deadline: ``select`` takes its timeout in microseconds
        (``poll`` and ``epoll`` in whole milliseconds; see :func:`_readable`).
        """
        readers, wake, fds, top = self._wait_set
        if wake != self._wake_r:  # the pipe was closed meanwhile (shutdown)
            fds = [self._wake_r, *readers]
            top = max(fds)
        try:
            ready = _readable(fds, top, timeout_s)
        except (OSError, ValueError):  # a descriptor closed meanwhile: the next set is new
            time.sleep(min(timeout_s, STALE_SET_PAUSE_S))  # never a busy loop
            return
        if ready:
            arrival_ns = time.monotonic_ns()
            with self.lock.raw:  # the tick thread's: no catch-up (ControllerLock)
                self._read(readers, ready, arrival_ns)

    def _read(self, readers: dict[int, RtdeProtocol], ready: list[int], arrival_ns: int) -> None:
        """Read the descriptors ``ready`` (under :attr:`lock`); ``arrival_ns`` (monotonic ns):
        when they were found ready, the arrival time of a read the kernel does not date."""
        for fd in ready:
            if fd == self._wake_r:
                try:
                    os.read(self._wake_r, 4096)
                except BlockingIOError:
                    pass
                continue
            conn = readers.get(fd)
            if conn is not None and conn.read_fd == fd:  # not closed (and reused) meanwhile
                conn.read_ready(arrival_ns)

    def _catch_up(self) -> None:
        """Before an action of another thread than the tick thread (under :attr:`lock`): read
        the RTDE input that has arrived and apply every package not yet taken, so that the
        action comes after them (:class:`mocks.input_order.ControllerLock`)."""
        readers = self._readers
        if readers:
            fds = list(readers)
            try:
                ready = _readable(fds, max(fds), 0.0)
            except (OSError, ValueError):  # a descriptor closed meanwhile
                ready = []
            if ready:
                self._read(readers, ready, time.monotonic_ns())
        self.pending_inputs.apply_all()

    def _tick_once(self, deadline_ns: int, period_ns: int) -> None:
        """One control tick at monotonic ``deadline_ns``: controller, journal, outputs."""
        c = self.controller
        c.tick(deadline_ns)
        # clients that only read (receive interfaces) first, then those that also write
        # (control interfaces): a client acting on this tick's news (a move's DONE) finds the
        # same tick's state in its receive interface, not the one of the tick before
        for conn in sorted(self.rtde_connections, key=_writes_inputs):
            try:
                conn.send_outputs_if_due()
            except RtdeProtocolError as exc:  # a package that cannot be sent: drop the client
                self.journal.event("protocol_violation", f"{conn.label}: {exc}")
                conn.drop()
        self._send_script_port_state(c.tick_count * period_ns)
        # recorded after the clients have their packages: the recorder encodes a batch of
        # states and setpoints every few ticks (drivers.wire.mcap_writer.DEFERRED_BATCH_RECORDS)
        v = c.values
        self.journal.state(deadline_ns, v["actual_q"], v["target_q"], v["target_qd"],  # type: ignore[arg-type]
                           v["actual_TCP_pose"])  # type: ignore[arg-type]  # fmt: skip

    async def close(self) -> None:
        """Stop the program, close every server and client socket."""
        with self.lock:
            self.controller.stop_program("mock shutting down", decelerate=False)
        for server in self._servers:
            server.close()
        for group in (self.rtde_connections, self.dashboard_connections, self.script_connections):
            for conn in list(group):
                if conn.transport is not None:  # type: ignore[attr-defined]
                    conn.transport.close()  # type: ignore[attr-defined]
        for server in self._servers:
            await server.wait_closed()
        self._servers.clear()
        with self.lock:  # the tick thread has ended (run_ticks returned before close)
            for fd in (self._wake_r, self._wake_w):
                os.close(fd)
            self._wake_r = self._wake_w = -1


def _readable(fds: list[int], top: int, timeout_s: float) -> list[int]:
    """The descriptors of ``fds`` (the largest is ``top``) readable within ``timeout_s`` s.

    ``select`` takes its timeout in microseconds; beyond ``FD_SETSIZE`` descriptors ``poll``
    waits the whole milliseconds and ``time.sleep`` the rest. Raises ``OSError`` or
    ``ValueError`` when a descriptor was closed meanwhile.
    """
    if top < SELECT_FD_LIMIT:
        return select.select(fds, [], [], timeout_s)[0]
    poller = select.poll()
    for fd in fds:
        poller.register(fd, select.POLLIN)
    whole_ms = int(timeout_s * 1e3)
    ready = [fd for fd, _ in poller.poll(whole_ms)] if whole_ms or not timeout_s else []
    if not ready and timeout_s:
        time.sleep(max(0.0, timeout_s - whole_ms / 1e3))
    return ready


def _writes_inputs(conn: RtdeProtocol) -> bool:
    """Whether an RTDE connection has set up an input recipe (the order of outputs)."""
    return bool(conn.conn.input_recipes)


def _write_states(writes: list[tuple[ScriptProtocol, bytes]]) -> None:
    """Write script-port state messages (the event loop's thread: asyncio transports)."""
    for conn, message in writes:
        conn.send_state(message)
