"""Where the mock reports what happens: an optional MCAP recording plus the log.

:class:`MockJournal` is the one object the controller, the script emulation and the servers
report to. It forwards setpoints, per-tick state and events to a :class:`Recorder` (the
project's :class:`drivers.wire.mcap_writer.McapRecorder`, or :class:`NullRecorder` when the mock
runs without ``--record``) and writes events to the ``urtraj.mock`` logger.

A recording that fails (disk full, I/O error) stops the recording, not the caller: the journal
keeps what was written (the recorder cuts the file back to its last complete flush), logs the
failure once, tells its :attr:`MockJournal.failure_listeners` (the runtime then stops the mock
with a distinct exit status) and drops every later record. Records that arrive after
:meth:`MockJournal.close` (a program thread ending late) are dropped too.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

from drivers.wire.mcap_records import EventLevel, RecordingClosedError, RecordingWriteError

LOG = logging.getLogger("urtraj.mock")

QUIET_EVENT_KINDS = frozenset({"command"})
"""Event kinds recorded but not logged (one per non-setpoint command: too chatty)."""

EVENT_LEVELS: dict[str, EventLevel] = {
    # the robot stopped or refused to do what it was asked: ERROR
    "protective_stop": EventLevel.ERROR,
    "watchdog": EventLevel.ERROR,
    "script_error": EventLevel.ERROR,
    "runtime_error": EventLevel.ERROR,
    "program_rejected": EventLevel.ERROR,
    "unsupported": EventLevel.ERROR,  # a command the mock does not emulate
    "protocol_violation": EventLevel.ERROR,
    "rtde_setup_refused": EventLevel.ERROR,
    # something went wrong but the controller carried on: WARNING
    "rejected_setpoint": EventLevel.WARNING,
    "client_dropped": EventLevel.WARNING,
    "dropped_packet": EventLevel.WARNING,
    "slow_client": EventLevel.WARNING,
    "tick_overrun": EventLevel.WARNING,
    "cycle_overrun": EventLevel.WARNING,  # a URScript cycle that lost its tick (mocks.script_host)
    "not_modelled": EventLevel.WARNING,  # accepted, recorded, but without a physical model
}
"""Severity of each event kind on ``/events`` (``foxglove.Log`` level); any other kind
(connections, program start/stop, setups, dashboard commands, ...) is INFO."""


_LOG_LEVELS = {EventLevel.WARNING: logging.WARNING, EventLevel.ERROR: logging.ERROR}


def event_level(kind: str) -> EventLevel:
    """The ``/events`` level of event ``kind``: :data:`EVENT_LEVELS`, else INFO."""
    return EVENT_LEVELS.get(kind, EventLevel.INFO)


class Recorder(Protocol):
    """The subset of :class:`drivers.wire.mcap_writer.McapRecorder` the mock uses."""

    def record_command(
        self, command: str, q_rad: Sequence[float], arrival_ns: int, *, source: str = "",
        extra: dict[str, Any] | None = None,
    ) -> None: ...  # fmt: skip

    def record_state(
        self, monotonic_ns: int, *, actual_q: Sequence[float], target_q: Sequence[float],
        target_qd: Sequence[float], tcp_pose_rotvec: Sequence[float],
    ) -> None: ...  # fmt: skip

    def record_event(
        self, monotonic_ns: int, kind: str, text: str, *, level: EventLevel = EventLevel.INFO
    ) -> None: ...

    def close(self) -> None: ...


class NullRecorder:
    """Records nothing (the mock without ``--record``)."""

    def record_command(
        self, command: str, q_rad: Sequence[float], arrival_ns: int, *, source: str = "",
        extra: dict[str, Any] | None = None,
    ) -> None:  # fmt: skip
        return None

    def record_state(
        self, monotonic_ns: int, *, actual_q: Sequence[float], target_q: Sequence[float],
        target_qd: Sequence[float], tcp_pose_rotvec: Sequence[float],
    ) -> None:  # fmt: skip
        return None

    def record_event(
        self, monotonic_ns: int, kind: str, text: str, *, level: EventLevel = EventLevel.INFO
    ) -> None:
        return None

    def close(self) -> None:
        return None


def open_recorder(
    path: str | Path | None, metadata: dict[str, str], *,
    on_failure: Callable[[RecordingWriteError], None] | None = None,
    capacity_bytes: int | None = None,
) -> Recorder:  # fmt: skip
    """An MCAP recorder writing ``path``, or a :class:`NullRecorder` when ``path`` is None.

    ``on_failure`` is called once when a write fails (from any thread); ``capacity_bytes``
    simulates a device of that size (tests of a full disk).
    """
    if path is None:
        return NullRecorder()
    from drivers.wire.mcap_writer import McapRecorder  # imported only when recording

    recorder: Recorder = McapRecorder(
        path, metadata=metadata, on_failure=on_failure, capacity_bytes=capacity_bytes
    )
    return recorder


class MockJournal:
    """Fan-in of everything the mock reports: recorder + log, one clock (monotonic ns).

    Args:
        recorder: where to record; ``record_state_every_n_ticks`` thins the per-tick state.
    """

    def __init__(self, recorder: Recorder, *, record_state_every_n_ticks: int = 1) -> None:
        if record_state_every_n_ticks < 1:
            raise ValueError("record_state_every_n_ticks must be >= 1")
        self.recorder = recorder
        self._state_every = record_state_every_n_ticks
        self._ticks = 0
        self.tick_thread: int | None = None
        """The tick thread's ``threading.get_ident()`` while it runs."""
        self.tick_time_ns: int | None = None
        """The controller time (monotonic ns) of the control tick the tick thread runs now."""
        self.counts: dict[str, int] = {}
        self.listeners: list[Callable[[str, str], None]] = []
        """Called with ``(kind, text)`` for every event, on the reporting thread."""
        self.failure_listeners: list[Callable[[RecordingWriteError], None]] = []
        """Called once with the error when the recording fails, on the failing thread."""
        self.failure: RecordingWriteError | None = None
        """Why the recording stopped early, or None."""
        self._closed = False
        self._failure_lock = threading.Lock()

    def recording_failed(self, error: RecordingWriteError) -> None:
        """The recorder could not write: stop recording, report once (thread-safe)."""
        with self._failure_lock:
            if self.failure is not None:
                return
            self.failure = error
        LOG.error("%s", error)
        for listener in self.failure_listeners:
            listener(error)

    def _record(self, write: Callable[..., None], *args: Any, **kwargs: Any) -> None:
        if self.failure is not None or self._closed:
            return
        try:
            write(*args, **kwargs)
        except RecordingWriteError as exc:
            self.recording_failed(exc)
        except RecordingClosedError:
            if not self._closed:
                raise

    def command(
        self, name: str, values: tuple[float, ...], arrival_ns: int, extra: dict[str, Any],
        source: str = "rtde",
    ) -> None:  # fmt: skip
        """A setpoint exactly as received (``values``: rad, or m/rad for poses)."""
        self.counts[name] = self.counts.get(name, 0) + 1
        if self.failure is not None or self._closed:
            return
        try:  # _record, inline (a servo stream records one command every tick)
            self.recorder.record_command(name, values, arrival_ns, source=source, extra=extra)
        except RecordingWriteError as exc:
            self.recording_failed(exc)
        except RecordingClosedError:
            if not self._closed:
                raise

    def event(self, kind: str, text: str, *, at_ns: int | None = None) -> None:
        """Something a user should be able to find in the recording (and the log), at monotonic
        time ``at_ns`` (ns). By default: inside a control tick on the tick thread, the tick's
        controller time (:attr:`tick_time_ns`, as the tick's state and holds have; the two
        clocks differ while ticks run late), else now."""
        self.counts[f"event:{kind}"] = self.counts.get(f"event:{kind}", 0) + 1
        level = event_level(kind)
        if kind not in QUIET_EVENT_KINDS:
            LOG.log(_LOG_LEVELS.get(level, logging.INFO), "%s: %s", kind, text)
        when_ns = at_ns
        if when_ns is None:
            tick_ns = self.tick_time_ns
            in_tick = tick_ns is not None and threading.get_ident() == self.tick_thread
            when_ns = tick_ns if in_tick else time.monotonic_ns()
        self._record(self.recorder.record_event, when_ns, kind, text, level=level)
        for listener in self.listeners:
            listener(kind, text)

    def state(
        self, log_time_ns: int, actual_q: Sequence[float], target_q: Sequence[float],
        target_qd: Sequence[float], tcp_pose_rotvec: Sequence[float],
    ) -> None:  # fmt: skip
        """The simulated robot after one control tick."""
        self._ticks += 1
        if self._ticks % self._state_every:
            return
        if self.failure is not None or self._closed:
            return
        try:  # _record, inline (once a tick)
            self.recorder.record_state(log_time_ns, actual_q=actual_q, target_q=target_q,
                                       target_qd=target_qd,
                                       tcp_pose_rotvec=tcp_pose_rotvec)  # fmt: skip
        except RecordingWriteError as exc:
            self.recording_failed(exc)
        except RecordingClosedError:
            if not self._closed:
                raise

    def close(self) -> None:
        """Finalize the recording (nothing more is recorded afterwards)."""
        if self._closed:
            return
        self._closed = True
        if self.failure is None:
            try:
                self.recorder.close()
            except RecordingWriteError as exc:  # the summary did not fit on the disk
                self.recording_failed(exc)
