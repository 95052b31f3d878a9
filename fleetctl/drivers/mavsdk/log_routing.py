"""MAVSDK's own log lines go to Python's ``logging`` (logger ``mavsdk``), not straight to stderr.

The native library prints every debug line ("Discovered component ...", each status text) to
stderr by default, which buries fleetctl's own messages on the operator's screen. ``mavsdk
.log_subscribe`` (mavsdk/logging.py: a callback returning True suppresses the default output)
hands them to us; they are logged at their level, so the default WARNING threshold hides the
chatter and ``logging.basicConfig(level=logging.DEBUG)`` brings it back. Status texts from PX4
reach the flight log through the backend (MavsdkVehicle.drain_status_texts), not through here.
"""

from __future__ import annotations

import logging

import mavsdk

__all__ = ["route_mavsdk_logs"]

LOGGER = logging.getLogger("mavsdk")
LEVELS = {
    mavsdk.LogLevel.DEBUG: logging.DEBUG,
    mavsdk.LogLevel.INFO: logging.INFO,
    mavsdk.LogLevel.WARN: logging.WARNING,
    mavsdk.LogLevel.ERROR: logging.ERROR,
}
_routed = False


def _forward(level: mavsdk.LogLevel, message: str, file: str | None, line: int) -> bool:
    LOGGER.log(LEVELS.get(level, logging.INFO), "%s", message)
    return True  # suppress the library's own printing


def route_mavsdk_logs() -> None:
    """Install the forwarding once per process (called by connect_fleet)."""
    global _routed
    if not _routed:
        mavsdk.log_subscribe(_forward)
        _routed = True
