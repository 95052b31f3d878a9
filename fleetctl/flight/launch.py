"""Before the first tick: connect (or take the links already connected), write the log's header,
refuse a goto goal outside the geofence, arm, start offboard. Each step goes through the fleet
fan-out (``fanout.py``, one rule per action); a step that fails on any vehicle raises
:class:`MissionAborted` naming the vehicles and why, after the fan-out's rule has run."""

from __future__ import annotations

import math

import numpy as np

from fleetctl.config import FleetConfig
from fleetctl.control.goal import Mode
from fleetctl.control.goto import goal_outside_fence, swarm_centre_deg
from fleetctl.control.step import LawState
from fleetctl.flight import fanout
from fleetctl.flight.inputs import mean_position_deg
from fleetctl.flight.narration import Narrator
from fleetctl.flight.orders import FleetOrders
from fleetctl.flight.plan import FleetHandle, FlightPlan, MissionAborted
from fleetctl.flightlog import FlightLogWriter
from fleetctl.geo import LocalFrame

__all__ = ["Launch"]


class Launch:
    def __init__(self, fleet: FleetHandle, config: FleetConfig, plan: FlightPlan, log: FlightLogWriter,
                 narrator: Narrator, orders: FleetOrders) -> None:  # fmt: skip
        self.fleet, self.config, self.plan, self.log = fleet, config, plan, log
        self.vehicles = list(fleet.vehicles)
        self._events = orders.events
        self._narrator = narrator
        self._orders = orders

    async def connect(self) -> LocalFrame | None:
        """Connect, write the header; returns the log's origin frame (None if unknown)."""
        if self.fleet.connected:
            result = fanout.FleetResult("connect", ())
        else:
            result = await fanout.connect_all(self.vehicles, self.config.mission.connect_timeout_s)
        lat, lon = mean_position_deg([v.telemetry() for v in self.vehicles])
        origin = self.fleet.origin or {"lat": lat, "lon": lon}
        goal = self.plan.goal
        self.log.header(
            mode=goal.mode,
            backend=self.fleet.backend,
            config=self.config.as_dict(),
            origin=origin,
            started=self._events.started_utc,
            vehicles=[v.id for v in self.vehicles],
            goal=None if goal.mode is not Mode.GOTO else {"lat": goal.lat_deg, "lon": goal.lon_deg},
            **self.plan.header,
        )
        self._narrator.status_texts()
        if not result.ok:
            self._orders.report(result)
            await fanout.close_all(self.vehicles)
            raise MissionAborted(f"could not connect: {result.blame()}")
        self._check_goal_inside_geofence()
        return LocalFrame(origin["lat"], origin["lon"]) if math.isfinite(origin["lat"]) else None

    async def arm(self) -> tuple[LawState, LocalFrame]:
        """Arm every vehicle; returns the laws' first state and the takeoff frame (the fence's centre)."""
        await self._abort_unless_ok(await fanout.arm_all(self.vehicles), "arming failed")
        tel = [v.telemetry() for v in self.vehicles]
        return LawState.initial(np.array([t.heading_deg for t in tel])), LocalFrame(*mean_position_deg(tel))

    async def start_offboard(self) -> None:
        started = await fanout.start_offboard_all(self.vehicles, self.fleet.clock)
        await self._abort_unless_ok(started, "offboard refused")
        self._events("info", "armed and in offboard; climbing")

    def _check_goal_inside_geofence(self) -> None:
        goal = self.plan.goal
        if goal.mode is not Mode.GOTO:
            return
        tel = [v.telemetry() for v in self.vehicles]
        centre = swarm_centre_deg([t.lat_deg for t in tel], [t.lon_deg for t in tel])
        message = goal_outside_fence(centre, (goal.lat_deg, goal.lon_deg), self.config.safety.geofence_radius_m)
        if message is not None:
            self._events("error", message + "; not arming")
            raise MissionAborted(message)

    async def _abort_unless_ok(self, result: fanout.FleetResult, what: str) -> None:
        self._narrator.status_texts()
        if not result.ok:
            self._orders.report(result)
            raise MissionAborted(f"{what}: {result.blame()}; {result.consequence}")
