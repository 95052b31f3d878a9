"""The flight, phase by phase (``phase.py``), never leaving a vehicle in offboard without setpoints:

    CONNECT -> ARM -> CLIMB -> MISSION -> LAND (end action "land") | done (end action "hold")
                        |         +-> HELD (a failsafe, the first Ctrl-C) -> LAND (the second)
                        +-> done, holding (climb timeout)

Each tick (on t0 + k * period, ``schedule.py``): gather the inputs (``inputs.py``), run the phase's
laws (``control/step.py``), send the commands and carry out failsafe decisions (``orders.py``,
through ``fanout.py``), write the tick (``recorder.py``), then let the phase say what comes next.
Any exception while setpoints stream puts every vehicle in Hold, is logged, and propagates. The
vehicles are seen only through the ``Vehicle`` protocol: this module never imports a backend.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from fleetctl.config import FleetConfig
from fleetctl.control.goto import distance_to_goal_m, swarm_centre_deg
from fleetctl.control.step import ControlOutput, LawState, climb_step, control_step
from fleetctl.flight import fanout
from fleetctl.flight.control_params import control_params
from fleetctl.flight.events import EventLog, describe
from fleetctl.flight.failsafe import FailsafeMonitor
from fleetctl.flight.inputs import FleetInputs, TickInputs, mean_position_deg
from fleetctl.flight.narration import Narrator
from fleetctl.flight.orders import FleetOrders
from fleetctl.flight.phase import Phase
from fleetctl.flight.plan import FleetHandle, FlightPlan, MissionAborted, MissionResult
from fleetctl.flight.recorder import TickRecorder
from fleetctl.flight.schedule import TickSchedule
from fleetctl.flightlog import FlightLogWriter
from fleetctl.geo import LocalFrame

__all__ = ["FleetHandle", "FlightPlan", "Mission", "MissionAborted", "MissionResult"]


class Mission:
    def __init__(
        self,
        fleet: FleetHandle,
        config: FleetConfig,
        plan: FlightPlan,
        log: FlightLogWriter,
        on_tick: Callable[[dict[str, Any]], None] | None = None,
        on_event: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.fleet = fleet
        self.vehicles = list(fleet.vehicles)
        self.config = config
        self.plan = plan
        self.log = log
        self.interrupts = 0
        self.phase = Phase.CONNECT
        self.phase_since = math.nan
        self._params = control_params(config)
        self._period_s = 1.0 / config.mission.rate_hz
        self._events = EventLog(fleet.clock, log, on_event)
        self._narrator = Narrator(self._events, self.vehicles)
        self._inputs = FleetInputs(self.vehicles, fleet.sensors, config)
        self._recorder = TickRecorder(log, [v.id for v in self.vehicles], config, plan.goal, fleet.truth, on_tick)
        self._failsafes = FailsafeMonitor(config.safety, [v.id for v in self.vehicles])
        self._orders = FleetOrders(self.vehicles, self._events)
        self._laws: LawState | None = None
        self._start_frame: LocalFrame | None = None
        self._arrived_since = math.nan
        self._end_reason = ""
        self._schedule = TickSchedule(fleet.clock, self._period_s)

    @property
    def events(self) -> list[dict[str, Any]]:
        return self._events.events

    def interrupt(self) -> None:
        """Ctrl-C: the first holds every vehicle, the second lands them all."""
        self.interrupts += 1

    # --- the lifecycle ---------------------------------------------------------------------

    async def run(self) -> MissionResult:
        watchdog = self.fleet.watchdog
        try:
            await self._connect()
            await self._arm()
            await self._start_offboard()
            if watchdog is not None:
                watchdog.start()
            reason = await self._fly()
            return MissionResult(reason, self._schedule.ticks, self._schedule.missed, self.events)
        except BaseException as exc:
            if self.phase.streams_setpoints:
                self._events("error", f"flight aborted: {describe(exc)}; holding every vehicle")
                await fanout.hold_all(self.vehicles)
            raise
        finally:
            if watchdog is not None:
                watchdog.stop()
            self._narrator.watchdog_trips(watchdog)
            self._narrator.status_texts()

    async def _connect(self) -> None:
        if self.fleet.connected:
            result = fanout.FleetResult("connect", ())
        else:
            result = await fanout.connect_all(self.vehicles, self.config.mission.connect_timeout_s)
        lat, lon = mean_position_deg([v.telemetry() for v in self.vehicles])
        origin = self.fleet.origin or {"lat": lat, "lon": lon}
        if math.isfinite(origin["lat"]):
            self._recorder.origin_frame = LocalFrame(origin["lat"], origin["lon"])
        goal = self.plan.goal
        self.log.header(
            mode=goal.mode,
            backend=self.fleet.backend,
            config=self.config.as_dict(),
            origin=origin,
            vehicles=[v.id for v in self.vehicles],
            goal=None if goal.mode != "goto" else {"lat": goal.lat_deg, "lon": goal.lon_deg},
            **self.plan.header,
        )
        self._narrator.status_texts()
        if not result.ok:
            self._orders.report(result)
            await fanout.close_all(self.vehicles)
            raise MissionAborted(f"could not connect: {result.blame()}")
        self._check_goal_inside_geofence()

    def _check_goal_inside_geofence(self) -> None:
        goal = self.plan.goal
        if goal.mode != "goto":
            return
        tel = [v.telemetry() for v in self.vehicles]
        lat_c, lon_c = swarm_centre_deg([t.lat_deg for t in tel], [t.lon_deg for t in tel])
        distance = distance_to_goal_m(lat_c, lon_c, goal.lat_deg, goal.lon_deg)
        fence = self.config.safety.geofence_radius_m
        if distance > fence:
            message = f"the goal is {distance:.0f} m from the fleet, outside the geofence radius of {fence:g} m"
            self._events("error", message + "; not arming")
            raise MissionAborted(message)

    async def _arm(self) -> None:
        self.phase = Phase.ARM
        result = await fanout.arm_all(self.vehicles)
        await self._abort_unless_ok(result, "arming failed")
        tel = [v.telemetry() for v in self.vehicles]
        self._laws = LawState.initial(np.array([t.heading_deg for t in tel]))
        self._start_frame = LocalFrame(*mean_position_deg(tel))

    async def _start_offboard(self) -> None:
        result = await fanout.start_offboard_all(self.vehicles)
        await self._abort_unless_ok(result, "offboard refused")
        self._events("info", "armed and in offboard; climbing")

    async def _abort_unless_ok(self, result: fanout.FleetResult, what: str) -> None:
        self._narrator.status_texts()
        if not result.ok:
            self._orders.report(result)
            raise MissionAborted(f"{what}: {result.blame()}; {result.consequence}")

    # --- the ticks -------------------------------------------------------------------------

    async def _fly(self) -> str:
        self._schedule = schedule = TickSchedule(self.fleet.clock, self._period_s)  # t0: now
        self._enter(Phase.CLIMB, schedule.t0)
        while True:
            now = self.fleet.clock.now()
            tick_t0 = time.perf_counter()
            await self._operator(now)
            inputs = self._inputs.gather(now, self._orders.released)
            self._narrator.laser_fallbacks(inputs.laser_fallback, self.phase in (Phase.MISSION, Phase.HELD))
            output = await self._steer(now, inputs)
            compute_ms = (time.perf_counter() - tick_t0) * 1000.0
            late_ms = max(0.0, now - schedule.scheduled_s) * 1000.0
            sent = self._laws if self.phase.streams_setpoints else None
            self._recorder.record(now - self._events.t_start, self.phase, inputs, output, sent, late_ms, compute_ms)
            self._narrator.status_texts()
            if self.fleet.watchdog is not None:
                self.fleet.watchdog.kick()
                self._narrator.watchdog_trips(self.fleet.watchdog)
            if (reason := await self._next_phase(now, inputs, output)) is not None:
                return reason
            await schedule.next()

    async def _operator(self, now: float) -> None:
        if self.interrupts >= 1 and self.phase.streams_setpoints:
            self._events("warning", "operator interrupt: every vehicle to Hold (Ctrl-C again to land)")
            await self._orders.hold(self.vehicles)
            self._enter(Phase.HELD, now)
            self._end_reason = "interrupted"
        if self.interrupts >= 2 and self.phase is Phase.HELD:
            self._events("warning", "operator interrupt: landing every vehicle")
            await self._orders.land()
            self._enter(Phase.LAND, now)

    async def _steer(self, now: float, inputs: TickInputs) -> ControlOutput | None:
        """This phase's laws on this tick's inputs, and the commands sent."""
        assert self._laws is not None
        state = inputs.state
        if self.phase is Phase.CLIMB:
            command, self._laws = climb_step(state, self._laws, self._params, self._period_s)
            await self._orders.send(command, np.array(self._laws.yaw.setpoint_deg), state.active)
            return None
        if self.phase is not Phase.MISSION:
            return None
        output, self._laws = control_step(state, self._laws, self._params, self.plan.goal, self._period_s)
        self._end_reason = await self._apply_failsafes(now, inputs, output) or self._end_reason
        if self.phase is Phase.MISSION:
            await self._orders.send(output.command_ned_m_s, output.yaw_deg, state.active)
        self._narrator.pair_fallbacks(output.gnss_fallback)
        self._narrator.tracking(output.tracking_ranges_ok)
        return output

    async def _next_phase(self, now: float, inputs: TickInputs, output: ControlOutput | None) -> str | None:
        """After a tick: move on to the next phase, or end the flight with its reason."""
        mc = self.config.mission
        if self.phase is Phase.CLIMB:
            h_des = self.config.swarm.h_des
            state = inputs.state
            if np.all(np.abs(state.height_m[state.active] - h_des) < mc.climb_tolerance_m):
                self._enter(Phase.MISSION, now + self._period_s)
                self._events("info", f"at {h_des:g} m; {self.plan.goal.mode} begins")
            elif now - self.phase_since > mc.climb_timeout_s:
                self._events("error", "climb timed out; every vehicle to Hold")
                await self._orders.hold(self.vehicles)
                return "climb timeout"
        elif self.phase is Phase.MISSION and not self._end_reason:
            self._end_reason = self._mission_over(now, output)
            if self._end_reason:
                self._events("info", f"mission ended ({self._end_reason}); end action: {mc.end_action}")
                if mc.end_action == "hold":
                    await self._orders.hold(self.vehicles)
                    return self._end_reason
                await self._orders.land(self.vehicles)
                self._enter(Phase.LAND, now)
        elif self.phase is Phase.HELD:
            limit = self.plan.held_limit_s
            if limit is not None and now - self.phase_since >= limit:
                return self._end_reason
        elif self.phase is Phase.LAND:
            landing = self._orders.landing & inputs.linked
            tel = inputs.telemetry
            if all(not tel[i].armed and not tel[i].in_air for i in np.flatnonzero(landing)):
                self._events("info", "every vehicle landed and disarmed")
                return self._end_reason or "landed"
            if now - self.phase_since > mc.landed_timeout_s:
                self._events("error", "landing did not finish in time; check the vehicles")
                return self._end_reason or "landing timeout"
        return None

    def _mission_over(self, now: float, output: ControlOutput | None) -> str:
        """"arrived" (goto: within the arrival radius for arrival_hold_s), "duration", or ""."""
        mc = self.config.mission
        arrived = ""
        if self.plan.goal.mode == "goto" and output is not None:
            if output.goal_distance_m <= mc.arrival_radius_m:
                self._arrived_since = now if math.isnan(self._arrived_since) else self._arrived_since
                arrived = "arrived" if now - self._arrived_since >= mc.arrival_hold_s else ""
            else:
                self._arrived_since = math.nan
        if now - self.phase_since >= self.plan.duration_s - 1e-9:
            return arrived or "duration"
        return arrived

    # --- failsafes ---------------------------------------------------------------------------

    async def _apply_failsafes(self, now: float, inputs: TickInputs, output: ControlOutput) -> str:
        """Carry out this tick's failsafe decisions; returns the end reason if the mission ends."""
        assert self._start_frame is not None
        state = inputs.state
        ned = self._start_frame.to_ned(state.lat_deg, state.lon_deg)
        decisions = self._failsafes.check(
            now,
            inputs.telemetry,
            inputs.linked,
            self._orders.released,
            np.hypot(ned[:, 0], ned[:, 1]),
            state.height_m,
            state.gnss_distance_m,
            output.uwb_distance_m,
            output.tracking_ranges_ok if self.plan.goal.mode == "track" else None,
        )
        fleet_action = await self._orders.carry_out(decisions)
        if not fleet_action:
            return ""
        if fleet_action == "land":
            await self._orders.land()
            self._enter(Phase.LAND, now)
        else:
            await self._orders.hold()
            self._enter(Phase.HELD, now)
        return "failsafe: " + next(d.kind for d in decisions if d.fleet_action)

    def _enter(self, phase: Phase, since: float) -> None:
        self.phase = phase
        self.phase_since = since
