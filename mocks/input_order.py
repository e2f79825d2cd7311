"""RTDE input packages in controller time, and the lock that keeps them in the clients' order.

The controller samples its inputs once a control tick. The mock's tick thread reads the RTDE
sockets between its ticks; when it falls behind (a loaded PC), it reads, after the stall,
every package that came during it and then runs the late ticks one after another. Applying
them all before the first late tick would record the mock's stall as the client's: the
first package taken by a tick that came before it, the others ``overwritten``, then the late
ticks ``hold``. :class:`PendingInputs` keeps each package until the tick it belongs to: a tick
takes the packages that arrived before the next tick's deadline
(:meth:`PendingInputs.apply_due`). A tick on time, or late by less than a period, so takes
every package read before it, and such a package is applied as it is read; after a stall of
several periods, each replayed tick takes only its own period's packages.

The event loop acts in wall time meanwhile: a program arrives on a script port, a dashboard
command, a connection closes. Each came after every package its client had sent before, so
:class:`ControllerLock`, the runtime's one lock, first takes what has arrived on the RTDE
sockets and applies every pending package when any thread but the tick thread takes it.
ur_rtde's path moves depend on that order: they stop the control script, clear the command
register and upload a new script; a new script that found the stop command still in the
register would end at its first tick, and ur_rtde 1.6.5 waits for it to run without a
timeout.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from types import TracebackType

Apply = Callable[[Mapping[str, object], int], None]
"""Applies one input package: ``(values, arrival_ns)``, arrival in monotonic ns."""


ALWAYS_DUE_NS = 2**63 - 1
"""Later than every monotonic time (ns): no tick loop runs, every package is applied at once."""


class PendingInputs:
    """Input packages the tick thread has read and no tick has taken yet, in arrival order.

    A package that arrived before :attr:`due_before_ns` is applied at once when none waits:
    the next tick would take it anyway. The tick loop sets that to the deadline after the next
    tick's, so only a thread more than a period behind keeps packages. Used under the
    runtime's lock only.
    """

    def __init__(self, apply: Apply) -> None:
        self._apply = apply
        self._items: list[tuple[Mapping[str, object], int]] = []
        self.due_before_ns = ALWAYS_DUE_NS
        """The deadline after the next tick's (monotonic ns), while the tick loop runs."""

    def __bool__(self) -> bool:
        return bool(self._items)

    def add(self, values: Mapping[str, object], arrival_ns: int) -> None:
        """One validated package that arrived at ``arrival_ns`` (monotonic ns)."""
        items = self._items
        if not items:
            if arrival_ns < self.due_before_ns:
                self._apply(values, arrival_ns)
            else:
                items.append((values, arrival_ns))
        elif arrival_ns < items[-1][1]:  # two connections' reads: keep arrival order
            at = len(items)
            while at and items[at - 1][1] > arrival_ns:
                at -= 1
            items.insert(at, (values, arrival_ns))
        else:
            items.append((values, arrival_ns))

    def apply_due(self, before_ns: int) -> None:
        """Apply, in arrival order, the packages that arrived before ``before_ns`` (monotonic
        ns: the next tick's deadline); the later ones wait for a later tick."""
        items = self._items
        if not items or items[0][1] >= before_ns:
            return
        n = 1
        while n < len(items) and items[n][1] < before_ns:
            n += 1
        due, self._items = items[:n], items[n:]
        for values, arrival_ns in due:
            self._apply(values, arrival_ns)

    def apply_all(self) -> None:
        """Apply every pending package, in arrival order (an action that came after them)."""
        due, self._items = self._items, []
        for values, arrival_ns in due:
            self._apply(values, arrival_ns)


class ControllerLock:
    """A re-entrant lock that serializes the tick thread and the event loop's callbacks.

    Taken by any thread but :attr:`tick_thread` while the tick loop runs, it first calls
    ``catch_up`` (under the lock): read what has arrived on the RTDE sockets, then apply every
    pending input package, because what that thread does next came after them.
    """

    def __init__(self, catch_up: Callable[[], None]) -> None:
        self._lock = threading.RLock()
        self._catch_up = catch_up
        self.tick_thread: int | None = None
        """The tick thread's ``threading.get_ident()`` while it runs."""
        self._depth = 0
        """How many times the holder has entered (changed only by the holder)."""

    @property
    def raw(self) -> threading.RLock:
        """The lock itself, without the catch-up: for the tick thread's hot path."""
        return self._lock

    def __enter__(self) -> ControllerLock:
        self._lock.acquire()
        self._depth += 1
        tick_thread = self.tick_thread
        if self._depth == 1 and tick_thread is not None and threading.get_ident() != tick_thread:
            try:
                self._catch_up()
            except BaseException:
                self._depth -= 1
                self._lock.release()
                raise
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._depth -= 1
        self._lock.release()
