"""An in-process :class:`mocks.runtime.MockRuntime` served on ephemeral loopback ports (tests).

For tests whose client is plain sockets (no ur_rtde, which must never share a process with
the mock: :mod:`tests.mockproc`), and which look inside the runtime while it serves.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from mocks.runtime import MockRuntime, Ports


def serve_runtime(
    runtime: MockRuntime, ports: Ports, client: Callable[[list[int]], None], timeout_s: float
) -> None:
    """Start ``runtime`` on 127.0.0.1 with ``ports`` (0: ephemeral) and its tick loop, run
    ``client`` in a thread with the bound ports (RTDE, dashboard, then each script port,
    in that order, as :meth:`MockRuntime.start` binds them; at most ``timeout_s`` s), then
    stop and close the runtime."""

    async def run() -> None:
        await runtime.start("127.0.0.1", ports)
        bound = [server.sockets[0].getsockname()[1] for server in runtime._servers]
        ticks = asyncio.ensure_future(runtime.run_ticks())
        try:
            await asyncio.wait_for(asyncio.to_thread(client, bound), timeout_s)
        finally:
            runtime.request_stop("test done")
            await ticks
            await runtime.close()

    asyncio.run(run())
