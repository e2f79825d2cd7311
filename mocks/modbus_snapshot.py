"""Glue between the mock's controller and :mod:`mocks.modbus_server` (another module's server)."""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING

from .errors import MockError
from .modbus_server import ModbusSnapshot, serve_modbus

if TYPE_CHECKING:
    from .runtime import MockRuntime

LISTEN_TIMEOUT_S = 5.0
"""Longest wait for the Modbus server to listen before the mock gives up, seconds."""


def snapshot(runtime: MockRuntime) -> ModbusSnapshot:
    """The controller's current joints (rad, rad/s), TCP pose (m, rad) and robot mode."""
    c = runtime.controller
    with runtime.lock:  # one tick's values, not a mix of two (the tick runs in its thread)
        return ModbusSnapshot(
            q_rad=tuple(c.actual_q.tolist()),
            qd_rad_s=tuple(c.actual_qd.tolist()),
            tcp_pose_rotvec=tuple(c.tcp_pose.tolist()),
            robot_mode=int(c.robot_mode),
        )


async def modbus_task(runtime: MockRuntime, host: str, port: int) -> asyncio.Task[None]:
    """Start ``serve_modbus`` and return once it listens; it stops with the runtime.

    Raises :class:`MockError` when the server fails to start (e.g. the port is taken).
    """
    listening: asyncio.Future[int] = asyncio.get_running_loop().create_future()

    def on_listening(bound: int) -> None:
        if not listening.done():
            listening.set_result(bound)

    task = asyncio.create_task(
        serve_modbus(
            host, port, lambda: snapshot(runtime), runtime.stop_event, on_listening=on_listening
        )
    )
    waiters: set[asyncio.Future[object]] = {task, listening}  # type: ignore[arg-type]
    done, _ = await asyncio.wait(
        waiters, timeout=LISTEN_TIMEOUT_S, return_when=asyncio.FIRST_COMPLETED
    )
    if listening not in done:
        task.cancel()
        reason = task.exception() if task in done else "timeout"
        raise MockError(f"Modbus server on {host}:{port} did not start: {reason}")
    return task
