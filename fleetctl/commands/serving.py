"""Commands that serve until they are stopped (``emulate``, ``radio``): Ctrl-C or SIGTERM sets the
stop event the service waits on, so that it closes its sockets and says what it did."""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections.abc import Awaitable, Callable

from fleetctl.config import ConfigError

__all__ = ["serve_until_stopped"]


def serve_until_stopped(serve: Callable[[asyncio.Event], Awaitable[None]], what: str) -> None:
    """Run ``serve(stop)`` until it returns; a port that cannot be had is a ConfigError naming ``what``."""

    async def main() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        with contextlib.suppress(NotImplementedError, RuntimeError):  # not on Windows' loop, not off the main thread
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.add_signal_handler(sig, stop.set)
        await serve(stop)

    try:
        asyncio.run(main())
    except OSError as exc:
        raise ConfigError(f"{what}: {exc}") from None
