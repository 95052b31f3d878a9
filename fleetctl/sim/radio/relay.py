"""The radio as a UDP relay between each PX4's MAVLink API port and fleetctl, on the event loop.

Per vehicle (a :class:`Route`): the vehicle side binds the address PX4 sends to (PX4 SITL
instance i sends from 14580 + i to 127.0.0.1:14540 + i, /work/shared/px4-sitl/README.md), and
answers PX4 at the address PX4's datagrams come from; the ground side sends to the port fleetctl
listens on (its fleet file's ``udpin://127.0.0.1:<port>``), from a socket of its own, at which
MAVSDK then answers. Each datagram goes through its direction's :class:`Channel` and is sent at
the delivery time the channel drew (``loop.call_at``), in arrival order unless it reorders. Every
datagram offered, lost or not, is tallied by MAVLink message and wall-clock second (:class:`Traffic`).
"""

from __future__ import annotations

import asyncio
import socket
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from fleetctl.sim.radio.channel import Air, Channel, ChannelCounts
from fleetctl.sim.radio.spec import Direction, RadioSpec
from fleetctl.sim.radio.traffic import Traffic

__all__ = ["RadioRelay", "Route", "Routes", "open_relay"]

Address = tuple[str, int]


@dataclass(frozen=True, slots=True)
class Route:
    """One vehicle's link: PX4 sends to ``vehicle``, fleetctl listens at ``ground``."""

    name: str
    vehicle: Address
    ground: Address


class _Side(asyncio.DatagramProtocol):
    """One socket of a route; every datagram it receives goes to ``on_datagram``."""

    def __init__(self, on_datagram: Callable[[bytes, Address], None]) -> None:
        self.on_datagram = on_datagram
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: Any) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self.on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:  # nobody listening yet (ICMP unreachable): datagram gone
        pass


class RadioRelay:
    """The open relay: a pair of sockets and a channel per direction for each route."""

    def __init__(self, spec: RadioSpec, routes: Sequence[Route]) -> None:
        self.spec, self.routes = spec, tuple(routes)
        self.channels: dict[tuple[str, Direction], Channel] = {}
        self.traffic = {(r.name, d): Traffic() for r in self.routes for d in Direction}
        shared = self._air() if spec.shared else None
        for k, route in enumerate(self.routes):
            air = shared or self._air()
            for d, direction in enumerate(Direction):
                self.channels[(route.name, direction)] = Channel.seeded(spec.link(direction), 2 * k + d, air)
        self._transports: list[asyncio.DatagramTransport] = []
        self._queues: dict[tuple[str, Direction], deque[tuple[float, asyncio.DatagramTransport, bytes, Address]]] = {}
        self._sides: dict[str, tuple[asyncio.DatagramTransport, asyncio.DatagramTransport]] = {}
        self._px4: dict[str, Address] = {}  # where each PX4's datagrams come from: answers go there
        self._loop: asyncio.AbstractEventLoop | None = None

    def _air(self) -> Air | None:
        rate = self.spec.bytes_per_s
        return None if rate is None else Air(rate, self.spec.queue_ms / 1000)

    async def open(self) -> None:
        loop = self._loop = asyncio.get_running_loop()
        try:
            for route in self.routes:
                vehicle: _Side = _Side(lambda data, addr, r=route: self._from_px4(r, data, addr))
                ground: _Side = _Side(lambda data, addr, r=route: self._from_ground(r, data))
                vt, _ = await loop.create_datagram_endpoint(lambda v=vehicle: v, local_addr=route.vehicle,
                                                            family=socket.AF_INET)
                self._transports.append(vt)
                gt, _ = await loop.create_datagram_endpoint(lambda g=ground: g, local_addr=(route.ground[0], 0),
                                                            family=socket.AF_INET)
                self._transports.append(gt)
                self._sides[route.name] = (vt, gt)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        for t in self._transports:
            t.close()
        self._transports.clear()

    def counts(self, name: str, direction: Direction) -> ChannelCounts:
        return self.channels[(name, direction)].counts

    def _from_px4(self, route: Route, data: bytes, addr: Address) -> None:
        self._px4[route.name] = addr
        self._schedule(route, Direction.DOWN, data, route.ground)

    def _from_ground(self, route: Route, data: bytes) -> None:
        if (px4 := self._px4.get(route.name)) is not None:  # PX4 not heard yet: nowhere to send
            self._schedule(route, Direction.UP, data, px4)

    def _schedule(self, route: Route, direction: Direction, data: bytes, to: Address) -> None:
        assert self._loop is not None
        self.traffic[(route.name, direction)].add(time.time(), data)
        at = self.channels[(route.name, direction)].admit(self._loop.time(), len(data))
        if at is None:
            return
        vt, gt = self._sides[route.name]
        out = gt if direction is Direction.DOWN else vt
        if self.spec.link(direction).reorder:
            self._loop.call_at(at, _send, out, data, to)
            return
        # in order: one queue per direction, drained by one timer (the loop's timers with equal
        # times may fire in any order)
        queue = self._queues.setdefault((route.name, direction), deque())
        queue.append((at, out, data, to))
        if len(queue) == 1:
            self._loop.call_at(at, self._drain, queue)

    def _drain(self, queue: deque[tuple[float, asyncio.DatagramTransport, bytes, Address]]) -> None:
        assert self._loop is not None
        now = self._loop.time()
        while queue and queue[0][0] <= now:
            _, out, data, to = queue.popleft()
            _send(out, data, to)
        if queue:
            self._loop.call_at(queue[0][0], self._drain, queue)


def _send(transport: asyncio.DatagramTransport, data: bytes, to: Address) -> None:
    if not transport.is_closing():
        transport.sendto(data, to)


Routes = Sequence[Route]


async def open_relay(spec: RadioSpec, routes: Routes) -> RadioRelay:
    """A relay listening on every route's vehicle address; :meth:`RadioRelay.close` it."""
    relay = RadioRelay(spec, routes)
    await relay.open()
    return relay
