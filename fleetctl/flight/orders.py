"""What the mission tells the fleet during a flight, and what that leaves behind: setpoints for the
vehicles still in the formation, Hold and Land through the fleet fan-out (failures logged per
vehicle), vehicles released from the formation, and the ones told to land."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from fleetctl.config.actions import FleetAction, VehicleAction
from fleetctl.flight import fanout
from fleetctl.flight.events import EventLog
from fleetctl.flight.failsafe import Failsafe
from fleetctl.vehicle import Vehicle

__all__ = ["FleetOrders"]

# PX4 v1.15 refuses a mode whose requirements fail with this text (commander's
# UserModeIntention::change); Hold (AUTO_LOITER) needs a global position (ModeUtil/mode_requirements.cpp)
PX4_MODE_UNAVAILABLE = "is currently not available"
_FLEET_ACTION_RANK = {FleetAction.CONTINUE: 0, FleetAction.HOLD: 1, FleetAction.LAND: 2}  # the stronger wins


class FleetOrders:
    def __init__(self, vehicles: Sequence[Vehicle], events: EventLog) -> None:
        n = len(vehicles)
        self.vehicles = list(vehicles)
        self.events = events
        self.released = np.zeros(n, bool)  # out of the formation: no more setpoints
        self.landing = np.zeros(n, bool)  # told to land
        self.commanded_s = np.full(n, -np.inf)  # when each was last told to hold or land
        self.commanded_down_m_s = np.zeros(n)  # the vertical velocity last sent (0: none, or a stop)
        self._failures_said: set[tuple[str, str, str]] = set()  # (vehicle, action, reason): said once

    async def send(self, command: NDArray[np.float64], yaw: NDArray[np.float64], active: NDArray[np.bool_]) -> None:
        """Velocity setpoints (NED, m/s) and yaw (deg) to the ``active`` vehicles.

        A setpoint is stored and queued, not waited for (``Vehicle.set_velocity_ned``), so the sends
        are awaited in turn, not as a task each (N tasks and two more turns of the event loop a tick).
        One that fails does not keep the others from theirs; the first failure is raised after."""
        failure: Exception | None = None
        sent = active & ~self.released
        self.commanded_down_m_s = np.where(sent, command[:, 2], 0.0)
        for v, c, y, a in zip(self.vehicles, command, yaw, sent, strict=True):
            if a:
                try:
                    await v.set_velocity_ned(float(c[0]), float(c[1]), float(c[2]), float(y))
                except Exception as exc:  # noqa: BLE001 - raised below, after the others' setpoints
                    failure = failure or exc
        if failure is not None:
            raise failure

    async def stop(self, vehicles: Sequence[Vehicle]) -> None:
        """A zero-velocity setpoint at the current heading: what MAVSDK then resends by itself
        (it repeats the last offboard setpoint until offboard is stopped) is harmless."""
        for v in vehicles:
            self.commanded_down_m_s[self.vehicles.index(v)] = 0.0
        self.report(await fanout.fan_out(vehicles, "zero setpoint", _zero_setpoint))

    async def stop_where(self, chosen: NDArray[np.bool_]) -> None:
        """A zero setpoint to each chosen vehicle not released (those whose position stopped while
        the failsafes tell a lost link from a lost position): not its last velocity, resent by MAVSDK."""
        chosen = chosen & ~self.released
        if chosen.any():
            await self.stop([v for v, c in zip(self.vehicles, chosen, strict=True) if c])

    async def hold(self, vehicles: Sequence[Vehicle]) -> None:
        await self.stop(vehicles)
        self.report(await fanout.hold_all(vehicles))
        self._commanded(vehicles)

    async def land(self, vehicles: Sequence[Vehicle]) -> None:
        """Land the ones in the air; disarm the ones still on the ground (PX4 would only disarm
        them after COM_DISARM_PRFLT)."""
        await self.stop(vehicles)
        grounded = [v for v in vehicles if not v.telemetry().in_air]
        flying = [v for v in vehicles if v not in grounded]
        self.report(await fanout.land_all(flying))
        self.report(await fanout.disarm_all(grounded))
        self._commanded(vehicles)
        for v in vehicles:
            self.landing[self.vehicles.index(v)] = True

    def _commanded(self, vehicles: Sequence[Vehicle]) -> None:
        now = self.events.clock.now()
        for v in vehicles:
            self.commanded_s[self.vehicles.index(v)] = now

    async def carry_out(self, decisions: Sequence[Failsafe]) -> FleetAction:
        """Log each failsafe decision and do what it says to its vehicle; returns what the fleet
        must do now (land beats hold beats continue). The caller moves the phase on."""
        fleet_action = FleetAction.CONTINUE
        with self.events.batch():  # many vehicles failing alike: one line for the operator
            for d in decisions:
                vehicle = None if d.vehicle is None else self.vehicles[d.vehicle]
                self.events(d.level, d.text, vehicle.id if vehicle else None, kind=d.kind)
                if d.release and vehicle is not None:
                    self.released[self.vehicles.index(vehicle)] = True
                    await self.stop([vehicle])
                if d.vehicle_action is VehicleAction.LAND and vehicle is not None:
                    await self.land([vehicle])
                elif d.vehicle_action is VehicleAction.HOLD and vehicle is not None:
                    await self.hold([vehicle])
                fleet_action = max(fleet_action, d.fleet_action, key=_FLEET_ACTION_RANK.__getitem__)
        return fleet_action

    def report(self, result: fanout.FleetResult) -> None:
        """An event per vehicle that failed a fleet action, once for each reason (a Hold is retried,
        ``supervision.py``). PX4 refusing Hold because it has no position is said as that."""
        for r in result.failed:
            reason = r.error.reason if r.error else "?"
            if (r.vehicle_id, result.action, reason) in self._failures_said:
                continue
            self._failures_said.add((r.vehicle_id, result.action, reason))
            if result.action == "hold" and PX4_MODE_UNAVAILABLE in reason:
                self.events("warning", "PX4 refuses Hold without a position (GNSS lost?): PX4's own failsafe flies "
                            "it; Hold is asked again while it stays in Offboard", r.vehicle_id, kind="hold_refused")
            else:
                self.events("error", f"{result.action} failed: {reason}", r.vehicle_id)


async def _zero_setpoint(v: Vehicle) -> None:
    heading = v.telemetry().heading_deg
    await v.set_velocity_ned(0.0, 0.0, 0.0, heading if math.isfinite(heading) else 0.0)
