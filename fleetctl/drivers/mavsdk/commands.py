"""When a command to PX4 is tried again, and when its missing answer is taken as done.

MAVSDK sends a COMMAND_LONG (arm, disarm, the mode changes) again when no COMMAND_ACK came within
0.5 s, three times, then gives up with TIMEOUT (cpp/src/mavsdk/core/mavlink_command_sender.hpp
``DEFAULT_RETRIES = 3``; ``MavsdkImpl::DEFAULT_TIMEOUT_S = 0.5``, mavsdk_impl.hpp;
``MavlinkCommandSender::receive_timeout`` resends). A DENIED or TEMPORARILY_REJECTED answer ends it
at once (``handle_command_ack``). On a lossy link a TIMEOUT does not say the command failed: the
command may have been carried out and only its answers lost. Each of these commands puts PX4 in a
state the vehicle's heartbeat then reports (armed, the mode), and asking for the state PX4 is in
already is answered ACCEPTED, so :func:`command_until` waits a moment for that state after a
TIMEOUT, takes it as done when it shows, and else sends the command again. A refusal is tried
again only where the caller says PX4 may change its mind (a fresh PX4 denies its first arm).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from fleetctl.vehicle import CommandRejected, CommandTimeout

__all__ = ["STATE_SETTLE_S", "Retry", "command_until"]

STATE_SETTLE_S = 1.5  # PX4's HEARTBEAT (armed, mode) comes at 1 Hz: one may be lost or on its way


@dataclass(frozen=True, slots=True)
class Retry:
    """``attempts`` in all; ``refusals``: a CommandRejected is tried again after ``delay_s`` too."""

    attempts: int = 2
    refusals: bool = False
    delay_s: float = 1.0
    settle_s: float = STATE_SETTLE_S


async def command_until(send: Callable[[], Awaitable[None]], reached: Callable[[], bool], retry: Retry) -> None:
    """``send()`` until it is answered, or the vehicle shows ``reached()`` after a timeout; the
    last error, with how many attempts it took, when neither happens (module docstring)."""
    for attempt in range(1, retry.attempts + 1):
        try:
            await send()
            return
        except CommandTimeout as exc:
            if await _shows(reached, retry.settle_s):
                return
            error: CommandTimeout | CommandRejected = exc
        except CommandRejected as exc:
            if not retry.refusals:
                raise
            error = exc
            if attempt < retry.attempts:
                await asyncio.sleep(retry.delay_s)
    if retry.attempts > 1:
        error.reason += f" (after {retry.attempts} attempts)"
        error.args = (f"{error.args[0]} (after {retry.attempts} attempts)",)
    raise error


async def _shows(reached: Callable[[], bool], within_s: float) -> bool:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + within_s
    while not reached():
        if loop.time() >= deadline:
            return False
        await asyncio.sleep(0.05)
    return True
