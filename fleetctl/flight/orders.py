"""What the mission tells the fleet during a flight, and what that leaves behind: setpoints for the
vehicles still in the formation, Hold and Land through the fleet fan-out (failures logged per
vehicle), vehicles released from the formation, and the ones told to land."""

from __future__ import annotations

import asyncio
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from fleetctl.flight import fanout
from fleetctl.flight.events import EventLog
from fleetctl.flight.failsafe import Failsafe
from fleetctl.vehicle import Vehicle

__all__ = ["FleetOrders"]


class FleetOrders:
    def __init__(self, vehicles: Sequence[Vehicle], events: EventLog) -> None:
        n = len(vehicles)
        self.vehicles = list(vehicles)
        self.events = events
        self.released = np.zeros(n, bool)  # out of the formation: no more setpoints
        self.landing = np.zeros(n, bool)  # told to land; the land phase awaits their touchdown

    def unreleased(self) -> list[Vehicle]:
        return [v for v, r in zip(self.vehicles, self.released, strict=True) if not r]

    async def send(self, command: NDArray[np.float64], yaw: NDArray[np.float64], active: NDArray[np.bool_]) -> None:
        """Velocity setpoints (NED, m/s) and yaw (deg) to the ``active`` vehicles."""
        await asyncio.gather(
            *(
                v.set_velocity_ned(float(c[0]), float(c[1]), float(c[2]), float(y))
                for v, c, y, a in zip(self.vehicles, command, yaw, active & ~self.released, strict=True)
                if a
            )
        )

    async def hold(self, vehicles: Sequence[Vehicle] | None = None) -> None:
        """Hold the given vehicles (default: every one still in the formation)."""
        self.report(await fanout.hold_all(self.unreleased() if vehicles is None else vehicles))

    async def land(self, vehicles: Sequence[Vehicle] | None = None) -> None:
        """Land the given vehicles (default: every one still in the formation)."""
        vehicles = self.unreleased() if vehicles is None else list(vehicles)
        self.report(await fanout.land_all(vehicles))
        for v in vehicles:
            self.landing[self.vehicles.index(v)] = True

    async def carry_out(self, decisions: Sequence[Failsafe]) -> str:
        """Log each failsafe decision and do what it says to its vehicle; returns what the fleet
        must do now ("land" beats "hold"), "" for nothing. The caller moves the phase on."""
        fleet_action = ""
        for d in decisions:
            vehicle = None if d.vehicle is None else self.vehicles[d.vehicle]
            self.events(d.level, d.text, vehicle.id if vehicle else None)
            if d.release and d.vehicle is not None:
                self.released[d.vehicle] = True
            if d.vehicle_action == "land" and vehicle is not None:
                await self.land([vehicle])
            if d.fleet_action == "land" or (d.fleet_action == "hold" and fleet_action != "land"):
                fleet_action = d.fleet_action
        return fleet_action

    def report(self, result: fanout.FleetResult) -> None:
        """An error event per vehicle that failed a fleet action."""
        for r in result.failed:
            self.events("error", f"{result.action} failed: {r.error.reason if r.error else '?'}", r.vehicle_id)
