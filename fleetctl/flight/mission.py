"""The flight, phase by phase (``phase.py``), never leaving a vehicle in offboard without setpoints:

    CONNECT -> ARM -> CLIMB -> MISSION -> LAND (end action "land") | done (end action "hold")
                        |         +-> HELD (a failsafe, the first Ctrl-C) -> LAND (the second)
                        +-> done, holding (climb timeout)

Each tick (on t0 + k * period, ``schedule.py``): gather the inputs (``inputs.py``), run the phase's
laws (``control/step.py``), send the commands and carry out failsafe decisions (``orders.py``,
through ``fanout.py``), write the tick (``recorder.py``), then let the phase say what comes next.
Any exception while setpoints stream puts every vehicle in Hold, is logged, and propagates. The
vehicles are seen only through the ``Vehicle`` protocol: this module never imports a backend.

Over 300 lines: the phase machine is one state, each phase reading the tick's inputs and giving
the fleet's orders; the laws, failsafes, orders and ending live in their own modules already.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from fleetctl.config import FleetAction, FleetConfig
from fleetctl.control.goal import Mode
from fleetctl.control.lattice import load_assignment_solver
from fleetctl.control.step import ControlOutput, LawState, climb_step, control_step
from fleetctl.flight.control_params import control_params
from fleetctl.flight.ending import report_final_states, wait_disarmed_on_the_ground, wait_out_of_offboard
from fleetctl.flight.events import EventLog, describe
from fleetctl.flight.failsafe import FailsafeMonitor, SafetyInputs
from fleetctl.flight.inputs import FleetInputs, TickInputs
from fleetctl.flight.launch import Launch
from fleetctl.flight.link_watch import LinkWatch
from fleetctl.flight.narration import Narrator
from fleetctl.flight.orders import FleetOrders
from fleetctl.flight.phase import Phase
from fleetctl.flight.plan import FleetHandle, FlightPlan, MissionAborted, MissionResult
from fleetctl.flight.recorder import TickRecorder
from fleetctl.flight.schedule import TickSchedule
from fleetctl.flight.supervision import OffboardSupervisor, commandable, out_of_offboard_on_the_ground
from fleetctl.flightlog import FlightLogWriter
from fleetctl.geo import LocalFrame
from fleetctl.vehicle import Vehicle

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
        if self._params.swarm.law == "lattice":
            load_assignment_solver()
        self._period_s = 1.0 / config.mission.rate_hz
        self._events = EventLog(fleet.clock, log, on_event)
        self._narrator = Narrator(self._events, self.vehicles)
        self._inputs = FleetInputs(self.vehicles, fleet.sensors, config, locate_target=plan.goal.mode is Mode.TRACK)
        self._recorder = TickRecorder(log, [v.id for v in self.vehicles], plan.goal, fleet.truth, on_tick)
        self._failsafes = FailsafeMonitor(config.safety, [v.id for v in self.vehicles])
        self._orders = FleetOrders(self.vehicles, self._events)
        self._laws: LawState | None = None
        self._start_frame: LocalFrame | None = None
        self._supervisor = OffboardSupervisor(self.vehicles, self._orders, self._events)
        self._link_watch = LinkWatch(self.vehicles, self._events, config)
        self._arrived_since = math.nan
        self._mission_t0 = math.inf  # when the mission phase began
        self._interrupts_done = 0
        self._end_reason = ""
        self._schedule = TickSchedule(fleet.clock, self._period_s)
        self.vehicles_as_planned: bool | None = None  # the end report's verdict, once the flight ended

    @property
    def events(self) -> list[dict[str, Any]]:
        return self._events.events

    def interrupt(self) -> None:
        """Ctrl-C: the first holds every vehicle, the second lands them all."""
        self.interrupts += 1

    # --- the lifecycle ---------------------------------------------------------------------

    async def run(self) -> MissionResult:
        """Fly the plan. ``vehicles_as_planned`` is then what the end report found (None: nothing flew)."""
        watchdog = self.fleet.watchdog
        launch = Launch(self.fleet, self.config, self.plan, self.log, self._narrator, self._orders)
        try:
            self._inputs.origin_frame = await launch.connect()
            self.phase = Phase.ARM
            self._laws, self._start_frame = await launch.arm()
            await launch.start_offboard()
            self.phase = Phase.CLIMB
            gc.collect()  # then freeze what lives all flight: full collections scanned it in up to 0.3 s at N = 64
            gc.freeze()
            if watchdog is not None:
                watchdog.start()
            reason = await self._fly()
        except BaseException as exc:
            if self.phase.streams_setpoints:
                self._events("error", f"flight aborted: {describe(exc)}; holding every vehicle")
                await self._orders.hold(self.vehicles)
            raise
        finally:
            if watchdog is not None:
                watchdog.stop()
            self._narrator.watchdog_trips(watchdog)
            self._narrator.status_texts()
            self._narrator.library_lines(self.fleet.library_logs)
            if self.phase is Phase.ARM:
                await wait_disarmed_on_the_ground(self.vehicles, self.fleet.clock)
            elif self.phase is not Phase.CONNECT:
                await out_of_offboard_on_the_ground(self.vehicles, self._orders)
                await wait_out_of_offboard(self.vehicles, self.fleet.clock)
                hold_end = self.config.mission.end_action == FleetAction.HOLD and self.phase is Phase.MISSION
                self.vehicles_as_planned = report_final_states(
                    self.vehicles, self._events, self.config.safety.link_timeout_s, hold_end
                )
        return MissionResult(reason, self._schedule.ticks, self._schedule.missed, self.events)

    # --- the ticks -------------------------------------------------------------------------

    async def _fly(self) -> str:
        self._schedule = schedule = TickSchedule(self.fleet.clock, self._period_s)  # t0: now
        self._enter(Phase.CLIMB, schedule.t0)
        while True:
            now = self.fleet.clock.now()
            tick_t0 = time.perf_counter()
            inputs = self._inputs.gather(now, self._orders.released, self._orders.commanded_down_m_s)
            await self._operator(now, inputs)
            self._narrator.laser_fallbacks(inputs.laser_failed, self.phase in (Phase.MISSION, Phase.HELD))
            self._narrator.lasers_distrusted(inputs.heights.distrusted_now)
            self._narrator.uwb_distrusted(inputs.uwb_distrusted_now)
            output = await self._steer(now, inputs)
            flown = (inputs.state.active | inputs.unresolved) & ~self._orders.released & self.phase.streams_setpoints
            await self._supervisor.watch(now, inputs, flown, fleet_landing=self.phase is Phase.LAND)
            compute_ms = (time.perf_counter() - tick_t0) * 1000.0
            late_ms = max(0.0, now - schedule.scheduled_s) * 1000.0
            sent = self._laws if self.phase.streams_setpoints else None
            self._recorder.record(
                now - self._events.t_start, self.phase, inputs, output, sent, late_ms=late_ms, compute_ms=compute_ms
            )
            self._narrator.status_texts()
            self._link_watch.watch(now)
            self._narrator.library_lines(self.fleet.library_logs)
            if self.fleet.watchdog is not None:
                self.fleet.watchdog.kick()
                self._narrator.watchdog_trips(self.fleet.watchdog)
            else:
                self._narrator.late_tick(late_ms / 1000.0, self.config.safety.watchdog_timeout_s)
            if (reason := await self._next_phase(now, inputs, output)) is not None:
                return reason
            await schedule.next()

    async def _operator(self, now: float, inputs: TickInputs) -> None:
        """One Ctrl-C a tick: flying, every vehicle holds; holding, every vehicle lands."""
        if self._interrupts_done == self.interrupts:
            return
        self._interrupts_done += 1
        if self.phase.streams_setpoints:
            self._end_reason = "interrupted"
            await self._hold_fleet(now, inputs, "operator interrupt")
        elif self.phase is Phase.HELD:
            self._end_reason = self._end_reason or "interrupted"
            self._events("warning", "operator interrupt: landing every vehicle")
            await self._land_fleet(now, inputs)
        else:
            self._events("info", "operator interrupt: the fleet is landing already")

    async def _steer(self, now: float, inputs: TickInputs) -> ControlOutput | None:
        """This phase's laws and failsafes on this tick's inputs, and the commands sent."""
        assert self._laws is not None
        state = inputs.state
        if self.phase is Phase.CLIMB:
            climb, self._laws = climb_step(state, self._laws, self._params, self._period_s)
            if not await self._apply_failsafes(now, inputs, None):
                await self._orders.send(climb.command_ned_m_s, climb.yaw_deg, state.active)
                await self._orders.stop_where(inputs.unresolved)
            return None
        if self.phase is Phase.HELD:  # held by PX4, still watched: a draining battery lands its vehicle
            await self._orders.carry_out(self._failsafes.held(inputs))
        if self.phase is not Phase.MISSION:
            return None
        output, self._laws = control_step(state, self._laws, self._params, self.plan.goal, self._period_s)
        tracking = output.tracking_ranges_ok if self.plan.goal.mode is Mode.TRACK else None
        if not await self._apply_failsafes(now, inputs, tracking):
            await self._orders.send(output.command_ned_m_s, output.yaw_deg, state.active)
            await self._orders.stop_where(inputs.unresolved)
        self._narrator.pair_fallbacks(output.gnss_fallback)
        self._narrator.tracking(output.tracking_ranges_ok)
        return output

    async def _next_phase(self, now: float, inputs: TickInputs, output: ControlOutput | None) -> str | None:
        """After a tick: move on to the next phase, or end the flight with its reason."""
        mc, sf = self.config.mission, self.config.safety
        if self.phase is Phase.CLIMB:
            h_des = self.config.swarm.h_des
            state = inputs.state
            if np.all(np.abs(state.height_m[state.active] - h_des) < mc.climb_tolerance_m):
                self._enter(Phase.MISSION, now + self._period_s)
                self._mission_t0 = now + self._period_s
                self._events("info", f"at {h_des:g} m; {self.plan.goal.mode} begins")
            elif now - self.phase_since > mc.climb_timeout_s:
                self._end_reason = "climb timeout"
                await self._hold_fleet(now, inputs, "the climb timed out")
        elif self.phase is Phase.MISSION and not self._end_reason:
            self._end_reason = self._mission_over(now, output)
            if self._end_reason:
                self._events("info", f"mission ended ({self._end_reason}); end action: {mc.end_action}")
                if mc.end_action == FleetAction.HOLD:
                    await self._orders.hold(self._commandable(inputs))
                    return self._end_reason
                await self._land_fleet(now, inputs)
        elif self.phase is Phase.HELD:
            if now - self.phase_since >= sf.held_timeout_s:
                self._events("warning", f"held for {sf.held_timeout_s:g} s: landing every vehicle")
                await self._land_fleet(now, inputs)
            elif now - self._mission_t0 >= self.plan.duration_s - 1e-9:
                self._events("warning", "--duration is over while holding: landing every vehicle")
                await self._land_fleet(now, inputs)
        elif self.phase is Phase.LAND:
            tel = inputs.telemetry
            if all(not tel[i].armed and not tel[i].in_air for i in np.flatnonzero(commandable(inputs))):
                return self._end_reason or "landed"
            if now - self.phase_since > mc.landed_timeout_s:
                self._events("error", "landing did not finish in time; check the vehicles")
                return self._end_reason or "landing timeout"
        return None

    def _mission_over(self, now: float, output: ControlOutput | None) -> str:
        """"arrived" (goto: within the arrival radius for arrival_hold_s), "duration", or ""."""
        mc = self.config.mission
        arrived = ""
        if self.plan.goal.mode is Mode.GOTO and output is not None:
            if output.goal_distance_m <= mc.arrival_radius_m:
                self._arrived_since = now if math.isnan(self._arrived_since) else self._arrived_since
                arrived = "arrived" if now - self._arrived_since >= mc.arrival_hold_s else ""
            else:
                self._arrived_since = math.nan
        if now - self.phase_since >= self.plan.duration_s - 1e-9:
            return arrived or "duration"
        return arrived

    # --- failsafes and fleet-wide actions ----------------------------------------------------

    async def _apply_failsafes(
        self,
        now: float,
        inputs: TickInputs,
        tracking_ok: bool | None,
    ) -> bool:
        """Carry out this tick's failsafe decisions; True if the fleet now holds or lands."""
        assert self._start_frame is not None
        state = inputs.state
        ned = self._start_frame.to_ned(state.lat_deg, state.lon_deg)
        view = SafetyInputs(
            now, inputs, self._orders.released, np.hypot(ned[:, 0], ned[:, 1]), inputs.guard_distance_m, tracking_ok,
            in_mission=self.phase is Phase.MISSION,
            px4_fence=self._narrator.px4_fence_breaches(now),
        )
        decisions = self._failsafes.check(view)
        fleet_action = await self._orders.carry_out(decisions)
        if fleet_action == FleetAction.CONTINUE:
            return False
        kind = next(d.kind for d in decisions if d.fleet_action != FleetAction.CONTINUE)
        self._end_reason = self._end_reason or f"failsafe: {kind}"
        if fleet_action == FleetAction.LAND:
            self._events("warning", f"failsafe ({kind}): landing every vehicle")
            await self._land_fleet(now, inputs)
        else:
            await self._hold_fleet(now, inputs, f"failsafe ({kind})")
        return True

    def _commandable(self, inputs: TickInputs) -> list[Vehicle]:
        return [v for v, c in zip(self.vehicles, commandable(inputs), strict=True) if c]

    async def _hold_fleet(self, now: float, inputs: TickInputs, why: str) -> None:
        await self._orders.hold(self._commandable(inputs))
        self._enter(Phase.HELD, now)
        timeout = self.config.safety.held_timeout_s
        self._events("warning", f"{why}: every vehicle holds; Ctrl-C lands them now, or they land in {timeout:g} s")

    async def _land_fleet(self, now: float, inputs: TickInputs) -> None:
        await self._orders.land(self._commandable(inputs))
        self._enter(Phase.LAND, now)

    def _enter(self, phase: Phase, since: float) -> None:
        self.phase = phase
        self.phase_since = since
