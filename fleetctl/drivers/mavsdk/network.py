"""One ``Mavsdk`` for the whole fleet: a connection per vehicle URL, the vehicles told apart by
their MAVLink system ids, and optionally a ground station the fleet is forwarded to.

One instance, not one per vehicle: every instance brings its own threads (the io
context, the callback thread: 201 threads at N = 64) and its own hand-over of each callback into
Python, and a process with 32 or more instances aborts at exit (docs/mavsdk-fleet.md, "The native
crash"). MAVSDK sends a message aimed at a system only on the connection that system was heard on
(``MavsdkImpl::deliver_message`` skips connections without that system id), so one instance does
not send every vehicle's setpoints to every vehicle.

One instance also merges two vehicles that report the same system id into one system: the ids
are learned first, per URL, by ``probe.py``, and ``connect_fleet`` refuses a clash before any
connection is added here.

Forwarding (``--forward URL``): MAVSDK forwards a message received on one connection to every
*other* connection added with ``ForwardingOption.ON`` (``MavsdkImpl::forward_message``). Only the
ground station's connection has it on, so every vehicle's messages reach the ground station and
nothing crosses from one vehicle to another, nor from the ground station to a vehicle: the ground
station watches, fleetctl alone commands (docs/mavsdk-fleet.md "Forwarding").
"""

from __future__ import annotations

import asyncio
import sys
import time
from typing import Any

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkConnectionError
from mavsdk.asyncio.enums import ForwardingOption

from fleetctl.vehicle import ConnectError

__all__ = ["MavsdkNetwork"]

POLL_S = 0.1  # how often the systems are looked at while one is awaited
# MAVSDK queues at most 100 callbacks and drops the rest (mavsdk_impl.cpp call_user_callback_located).
# Its one callback thread takes the GIL for each; with CPython's default 5 ms switch interval, while
# the loop computes a tick it gets the GIL once per 5 ms, and at N = 64 (4000 callbacks a second)
# the queue overflowed. Measured with python -m bench realpath (docs/mavsdk-fleet.md).
GIL_SWITCH_INTERVAL_S = 0.0005


class MavsdkNetwork:
    """One ``Mavsdk`` instance; each link opened on it :meth:`acquire` s it, and the instance is
    destroyed when the last one :meth:`release` s it (so no callback outlives it)."""

    def __init__(self) -> None:
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL_S))
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        self._users = 0

    async def add(self, vehicle_id: str, url: str) -> None:
        """Listen at ``url`` (a vehicle's)."""
        await self._connect(vehicle_id, url, ForwardingOption.OFF)

    async def forward_to(self, url: str) -> None:
        """Forward every vehicle's messages to a ground station at ``url`` (a MAVSDK connection URL)."""
        await self._connect("fleet", url, ForwardingOption.ON)

    async def _connect(self, who: str, url: str, forwarding: ForwardingOption) -> None:
        try:
            await self.mavsdk.add_any_connection(url, forwarding)
        except MavsdkConnectionError as exc:
            raise ConnectError(who, f"cannot open {url}: {exc}") from exc

    async def system(self, vehicle_id: str, url: str, system_id: int | None, timeout_s: float) -> Any:
        """The autopilot with ``system_id`` (None: the first autopilot) once its heartbeat is heard
        (MAVSDK makes a system of any first message; its autopilot type comes with the heartbeat,
        which also makes it connected), within ``timeout_s``."""
        if system_id is None:
            found = await self.mavsdk.first_autopilot(timeout_s=timeout_s)
            if found is None:
                raise ConnectError(vehicle_id, f"no autopilot appeared on {url} within {timeout_s:g} s")
            return found
        deadline = time.monotonic() + timeout_s
        while True:
            for system in await self.mavsdk.get_systems():
                if await system.get_system_id() == system_id and await system.is_connected():
                    return system
            if time.monotonic() > deadline:
                raise ConnectError(
                    vehicle_id, f"{url}: system id {system_id} was heard but MAVSDK saw no autopilot "
                    f"with it within {timeout_s:g} s"
                )
            await asyncio.sleep(POLL_S)

    def acquire(self) -> None:
        self._users += 1

    def release(self) -> None:
        self._users -= 1
        if self._users <= 0:
            self.mavsdk.destroy()
