"""The fleet's real sensors as one :class:`SensorSource`: a serial reader per laser and UWB port.

From a :class:`FleetConfig`: one TeraRanger Evo reader for each vehicle whose ``laser`` is a
pyserial URL (``laser = "mavlink"`` is read by the vehicle backend from PX4's DISTANCE_SENSOR,
not here), and one LinkTrack reader for each vehicle with a ``uwb`` URL.

UWB columns: a range reported by vehicle i's module to remote node id ``r`` lands in
``uwb_m[i, k]`` with k the index of the vehicle whose ``uwb_node`` is ``r``, or k = N when ``r`` is
``[target].uwb_node``. A range to a node id the fleet file does not know is ignored and counted
(``unknown_nodes``: a module configured with another id, or a stranger on the channel); so is a
negative or non-finite distance (``invalid_ranges``) and a range a module reports to itself. A
frame whose local node id differs from the vehicle's configured ``uwb_node`` is still used (the
port says which vehicle the module sits on) and counted as ``local_node_mismatches``.

Stamps are arrival times on the injected ``now`` clock (monotonic by default, the mission's
``WallClock``); the readers decode on their own threads, and :meth:`SerialSensors.frame` takes
what they decoded since the previous call (call it from one thread: the loop). Rates are measured
over the readings of the last :data:`RATE_WINDOW_S` seconds from their arrival stamps, so they do
not count time spent connecting.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from types import TracebackType
from typing import Generic, TypeVar

from fleetctl.config import FleetConfig
from fleetctl.sensors.base import LaserReading, SensorFrame, UwbRange
from fleetctl.sensors.linktrack import NodeFrame
from fleetctl.sensors.serial_port import PortCounters, ReaderOptions, SerialReader, evo_reader, linktrack_reader

__all__ = ["MAVLINK_LASER", "RATE_WINDOW_S", "PortStatus", "SerialSensors"]

MAVLINK_LASER = "mavlink"  # ``laser = "mavlink"``: PX4's DISTANCE_SENSOR, read by the vehicle backend
RATE_WINDOW_S = 2.0

R = TypeVar("R")


@dataclass(frozen=True, slots=True)
class PortStatus:
    """One port as the monitor shows it. ``kind`` is ``"laser"`` or ``"uwb"``.

    ``age_s``: since the newest reading arrived (``inf`` if none yet). ``ranges`` (UWB only): the
    newest range to every remote node the module reported, known ids or not, by node id.
    """

    vehicle_id: str
    vehicle_index: int
    kind: str
    url: str
    connected: bool
    last_error: str | None
    counters: PortCounters
    rate_hz: float
    age_s: float
    latest_laser: LaserReading | None = None
    ranges: tuple[UwbRange, ...] = ()
    unknown_nodes: int = 0
    unknown_node_ids: tuple[int, ...] = ()
    invalid_ranges: int = 0
    local_node_mismatches: int = 0


@dataclass(eq=False)
class _Port(Generic[R]):
    reader: SerialReader[R]
    vehicle_id: str
    vehicle_index: int
    kind: str
    stamps_s: deque[float] = field(default_factory=deque)
    latest_laser: LaserReading | None = None
    ranges: dict[int, UwbRange] = field(default_factory=dict)
    unknown_nodes: int = 0
    unknown_node_ids: set[int] = field(default_factory=set)
    invalid_ranges: int = 0
    local_node_mismatches: int = 0

    def note(self, stamp_s: float) -> None:
        self.stamps_s.append(stamp_s)
        self._forget_before(stamp_s - RATE_WINDOW_S)  # bounded even if nobody asks for the rate

    def _forget_before(self, t_s: float) -> None:
        stamps = self.stamps_s
        while stamps and stamps[0] < t_s:
            stamps.popleft()

    def rate_hz(self, now_s: float) -> float:
        self._forget_before(now_s - RATE_WINDOW_S)
        stamps = self.stamps_s
        if len(stamps) < 2 or stamps[-1] <= stamps[0]:
            return 0.0
        return (len(stamps) - 1) / (stamps[-1] - stamps[0])

    def status(self, now_s: float) -> PortStatus:
        r = self.reader
        return PortStatus(
            vehicle_id=self.vehicle_id,
            vehicle_index=self.vehicle_index,
            kind=self.kind,
            url=r.url,
            connected=r.connected,
            last_error=r.last_error,
            counters=r.counters,
            rate_hz=self.rate_hz(now_s),
            age_s=now_s - r.latest_stamp_s,
            latest_laser=self.latest_laser,
            ranges=tuple(self.ranges[node] for node in sorted(self.ranges)),
            unknown_nodes=self.unknown_nodes,
            unknown_node_ids=tuple(sorted(self.unknown_node_ids)),
            invalid_ranges=self.invalid_ranges,
            local_node_mismatches=self.local_node_mismatches,
        )


class SerialSensors:
    """Every serial laser and UWB module of a fleet; ``await start()``, read :meth:`frame`, ``await close()``."""

    def __init__(
        self,
        config: FleetConfig,
        *,
        now: Callable[[], float] = time.monotonic,
        options: ReaderOptions | None = None,
        send_evo_init: bool = True,
    ) -> None:
        self._now = now
        ids = config.vehicle_ids
        n = len(ids)
        self.n_vehicles = n
        self.vehicle_ids = ids
        self.column_of_node: dict[int, int] = {v.uwb_node: i for i, v in enumerate(config.vehicles) if v.uwb_node >= 0}
        self.column_of_node[config.target.uwb_node] = n
        self._own_node = [v.uwb_node for v in config.vehicles]
        self._laser_ports: list[_Port[LaserReading]] = [
            _Port(evo_reader(v.laser, now=now, send_init=send_evo_init, options=options), v.id, i, "laser")
            for i, v in enumerate(config.vehicles)
            if v.laser and v.laser != MAVLINK_LASER
        ]
        self._uwb_ports: list[_Port[NodeFrame]] = [
            _Port(linktrack_reader(v.uwb, now=now, options=options), v.id, i, "uwb")
            for i, v in enumerate(config.vehicles)
            if v.uwb
        ]
        empty = SensorFrame.empty(n)
        self._laser_m, self._laser_stamp_s = empty.laser_m, empty.laser_stamp_s
        self._uwb_m, self._uwb_stamp_s = empty.uwb_m, empty.uwb_stamp_s

    # --- lifecycle -----------------------------------------------------------------------

    async def start(self) -> None:
        """Start every reader; each keeps (re)connecting its port in the background until :meth:`close`."""
        for port in self._ports():
            await port.reader.start()

    async def close(self) -> None:
        """Stop every reader and close its port; safe to call twice."""
        await asyncio.gather(*(port.reader.close() for port in self._ports()))

    async def __aenter__(self) -> SerialSensors:
        await self.start()
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.close()

    # --- what the loop and the monitor read ------------------------------------------------

    def frame(self) -> SensorFrame:
        """The newest reading of every sensor (copies); never blocks."""
        self._update()
        return SensorFrame(
            laser_m=self._laser_m.copy(),
            laser_stamp_s=self._laser_stamp_s.copy(),
            uwb_m=self._uwb_m.copy(),
            uwb_stamp_s=self._uwb_stamp_s.copy(),
        )

    def ports(self) -> list[PortStatus]:
        """Every port, lasers first then UWB modules, each in vehicle order."""
        self._update()
        now_s = self._now()
        return [port.status(now_s) for port in self._ports()]

    # --- internals -------------------------------------------------------------------------

    def _ports(self) -> list[_Port]:
        return [*self._laser_ports, *self._uwb_ports]

    def _update(self) -> None:
        for lport in self._laser_ports:
            i = lport.vehicle_index
            for reading in lport.reader.drain():
                lport.note(reading.stamp_s)
                lport.latest_laser = reading
                self._laser_m[i] = reading.distance_m if reading.is_distance else math.nan
                self._laser_stamp_s[i] = reading.stamp_s
        for uport in self._uwb_ports:
            for node_frame in uport.reader.drain():
                uport.note(node_frame.stamp_s)
                self._take_node_frame(uport, node_frame)

    def _take_node_frame(self, port: _Port[NodeFrame], node_frame: NodeFrame) -> None:
        i = port.vehicle_index
        own = self._own_node[i]
        if own >= 0 and node_frame.local_node != own:
            port.local_node_mismatches += 1
        stamp_s = node_frame.stamp_s
        for r in node_frame.ranges:
            port.ranges[r.remote_node] = UwbRange(node_frame.local_node, r.remote_node, r.distance_m, stamp_s)
            k = self.column_of_node.get(r.remote_node)
            if k is None:
                port.unknown_nodes += 1
                port.unknown_node_ids.add(r.remote_node)
                continue
            if k == i or not math.isfinite(r.distance_m) or r.distance_m < 0.0:
                port.invalid_ranges += 1
                continue
            self._uwb_m[i, k] = r.distance_m
            self._uwb_stamp_s[i, k] = stamp_s
