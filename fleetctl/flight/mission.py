"""The flight: connect, arm, climb, fly the mission at a fixed rate, end, and never leave a vehicle
in offboard without setpoints.

Each tick (``rate_hz``, on the absolute schedule t0 + k * period): read every vehicle's telemetry
snapshot and the sensor frame, gate and fuse the UWB ranges, run the control laws
(``control/step.py``), send the commands, write the tick to the flight log.

Phases: ``climb`` (altitude law only, until every vehicle is within ``climb_tolerance_m`` of h_des)
-> ``mission`` (formation + goto / track, until ``--duration`` or arrival) -> the end action
(``land``: phase ``land`` until every vehicle is down; ``hold``). Operator interrupts: the first
puts every vehicle in Hold (phase ``held``, the log goes on), the second lands them all. Any
exception puts every vehicle in Hold, is logged, and propagates; the log is flushed line by line.

This module sees vehicles only through the ``Vehicle`` protocol and sensors through
``SensorSource``: it never imports a backend.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fleetctl.clock import Clock
from fleetctl.config import FleetConfig
from fleetctl.control.geometry import gnss_distance_matrix_m
from fleetctl.control.goto import distance_to_goal_m, swarm_centre_deg
from fleetctl.control.step import ControlOutput, FleetState, Goal, LawState, climb_step, control_step
from fleetctl.estimation.localization import LocalizerParams, LocalizerState, estimate_record, estimate_target
from fleetctl.estimation.ranging import RangeGate, fused_pair_ranges
from fleetctl.flight.failsafe import FailsafeMonitor
from fleetctl.flight.tick_record import rounded, tick_record
from fleetctl.flight.watchdog import Watchdog
from fleetctl.flightlog import FlightLogWriter
from fleetctl.geo import LocalFrame
from fleetctl.sensors.base import SensorSource
from fleetctl.vehicle import Telemetry, Vehicle, VehicleError

__all__ = ["Mission", "MissionAborted", "MissionResult"]

COMMAND_TIMEOUT_S = 5.0


class MissionAborted(Exception):
    """The flight could not start or go on; the message says which vehicle and why."""


@dataclass
class MissionResult:
    reason: str  # "duration", "arrived", "interrupted", "climb timeout", ...
    ticks: int
    missed_ticks: int
    events: list[dict[str, Any]] = field(default_factory=list)


class Mission:
    def __init__(
        self,
        vehicles: Sequence[Vehicle],
        sensors: SensorSource,
        clock: Clock,
        config: FleetConfig,
        log: FlightLogWriter,
        goal: Goal,
        duration_s: float,
        backend: str,
        origin: dict[str, float] | None = None,
        truth: Callable[[], dict[str, Any]] | None = None,
        on_tick: Callable[[dict[str, Any]], None] | None = None,
        on_event: Callable[[dict[str, Any]], None] | None = None,
        watchdog: Watchdog | None = None,
        header_extra: dict[str, Any] | None = None,
        held_limit_s: float | None = None,
        connected: bool = False,
    ) -> None:
        self.vehicles = list(vehicles)
        self.sensors = sensors
        self.clock = clock
        self.config = config
        self.log = log
        self.goal = goal
        self.duration_s = duration_s
        self.backend = backend
        self.origin = origin
        self.truth = truth
        self.on_tick = on_tick
        self.on_event = on_event
        self.watchdog = watchdog  # kicked every tick from the climb on; trips are logged as events
        self.connected = connected  # the vehicles were connected already (connect_fleet)
        self.header_extra = header_extra or {}
        self.held_limit_s = held_limit_s  # after one interrupt: end the flight holding (sim only)
        n = len(self.vehicles)
        self.period_s = 1.0 / config.mission.rate_hz
        self.gate = RangeGate((n, n + 1), gate_m=config.safety.uwb_gate_m)
        self.interrupts = 0
        self.events: list[dict[str, Any]] = []
        self.phase = "connect"
        self.t_start = math.nan
        self.ticks = 0
        self.missed_ticks = 0
        self._fallback = np.zeros((n, n), bool)
        self._laser_fallback = np.zeros(n, bool)
        self._released = np.zeros(n, bool)
        self._landing = np.zeros(n, bool)  # vehicles told to land, whose touchdown the land phase awaits
        self.phase_since = math.nan
        self._linked = np.zeros(n, bool)
        self.failsafes = FailsafeMonitor(config.safety, n)
        self._start_frame: LocalFrame | None = None
        self._laws: LawState | None = None
        self._tracking_ok = True
        self._loc_params = LocalizerParams.from_config(config)
        self._loc_state = LocalizerState()
        self._origin_frame: LocalFrame | None = None

    # --- operator ------------------------------------------------------------------------

    def interrupt(self) -> None:
        """Ctrl-C: the first holds every vehicle, the second lands them all."""
        self.interrupts += 1

    # --- the flight ----------------------------------------------------------------------

    async def run(self) -> MissionResult:
        self.t_start = self.clock.now()
        try:
            await self._connect()
            await self._arm_and_start_offboard()
            if self.watchdog is not None:
                self.watchdog.start()
            reason = await self._fly()
            return MissionResult(reason, self.ticks, self.missed_ticks, self.events)
        except BaseException as exc:
            if self.phase in ("climb", "mission"):
                self._event("error", f"flight aborted: {_describe(exc)}; holding every vehicle")
                await self._fan_out("hold", lambda v: v.hold(), quiet=True)
            raise
        finally:
            if self.watchdog is not None:
                self.watchdog.stop()
                self._log_watchdog_trips()

    async def _connect(self) -> None:
        timeout = self.config.mission.connect_timeout_s
        if self.connected:
            results: dict[str, BaseException | None] = {v.id: None for v in self.vehicles}
        else:
            results = await self._fan_out("connect", lambda v: v.connect(timeout))
        if self.origin is None:
            tel = [v.telemetry() for v in self.vehicles]
            valid = [t for t in tel if t.is_valid]
            if valid:
                self.origin = {
                    "lat": float(np.mean([t.lat_deg for t in valid])),
                    "lon": float(np.mean([t.lon_deg for t in valid])),
                }
        if self.origin is not None and math.isfinite(self.origin["lat"]):
            self._origin_frame = LocalFrame(self.origin["lat"], self.origin["lon"])
        self.log.header(
            mode=self.goal.mode,
            backend=self.backend,
            config=self.config.as_dict(),
            origin=self.origin or {"lat": math.nan, "lon": math.nan},
            vehicles=[v.id for v in self.vehicles],
            goal=None if self.goal.mode != "goto" else {"lat": self.goal.lat_deg, "lon": self.goal.lon_deg},
            **self.header_extra,
        )
        failed = {vid: err for vid, err in results.items() if err is not None}
        if failed:
            await self._fan_out("close", lambda v: v.close(), quiet=True)
            raise MissionAborted(_per_vehicle("could not connect", failed))
        self._check_goal_inside_geofence()

    def _check_goal_inside_geofence(self) -> None:
        if self.goal.mode != "goto":
            return
        tel = [v.telemetry() for v in self.vehicles]
        lat_c, lon_c = swarm_centre_deg([t.lat_deg for t in tel], [t.lon_deg for t in tel])
        distance = distance_to_goal_m(lat_c, lon_c, self.goal.lat_deg, self.goal.lon_deg)
        fence = self.config.safety.geofence_radius_m
        if distance > fence:
            message = f"the goal is {distance:.0f} m from the fleet, outside the geofence radius of {fence:g} m"
            self._event("error", message + "; not arming")
            raise MissionAborted(message)

    async def _arm_and_start_offboard(self) -> None:
        self.phase = "arm"
        armed = await self._fan_out("arm", lambda v: v.arm())
        failed = {vid: err for vid, err in armed.items() if err is not None}
        if failed:
            await self._fan_out("disarm", lambda v: v.disarm(), quiet=True)
            raise MissionAborted(_per_vehicle("arming failed", failed) + "; every vehicle disarmed")
        tel = [v.telemetry() for v in self.vehicles]
        heading = np.array([t.heading_deg for t in tel])
        self._laws = LawState.initial(heading)
        self._start_frame = LocalFrame(
            float(np.mean([t.lat_deg for t in tel])), float(np.mean([t.lon_deg for t in tel]))
        )
        # PX4 accepts offboard only while setpoints are already streaming
        await self._send(np.zeros((len(self.vehicles), 3)), heading)
        started = await self._fan_out("start offboard", lambda v: v.start_offboard())
        failed = {vid: err for vid, err in started.items() if err is not None}
        if failed:
            await self._fan_out("disarm", lambda v: v.disarm(), quiet=True)
            raise MissionAborted(_per_vehicle("offboard refused", failed) + "; every vehicle disarmed")
        self._event("info", "armed and in offboard; climbing")
        self.phase = "climb"

    async def _fly(self) -> str:
        mc = self.config.mission
        t0 = self.clock.now()
        k = 0
        self._enter("climb", t0)
        arrived_since = math.nan
        end_reason = ""
        while True:
            scheduled = t0 + k * self.period_s
            now = self.clock.now()
            tick_t0 = time.perf_counter()

            if self.interrupts >= 1 and self.phase in ("climb", "mission"):
                self._event("warning", "operator interrupt: every vehicle to Hold (Ctrl-C again to land)")
                await self._fan_out("hold", lambda v: v.hold())
                self._enter("held", now)
                end_reason = "interrupted"
            if self.interrupts >= 2 and self.phase == "held":
                self._event("warning", "operator interrupt: landing every vehicle")
                await self._land(self._unreleased(), now)

            state, tel = self._gather(now)
            output: ControlOutput | None = None
            if self.phase == "climb":
                assert self._laws is not None
                command, self._laws = climb_step(state, self._laws, self.config, self.period_s)
                await self._send(command, np.array(self._laws.yaw.setpoint_deg), state.active)
            elif self.phase == "mission":
                assert self._laws is not None
                output, self._laws = control_step(state, self._laws, self.config, self.goal, self.period_s)
                end_reason = await self._apply_failsafes(now, tel, state, output) or end_reason
                if self.phase == "mission":
                    await self._send(output.command_ned_m_s, output.yaw_deg, state.active & ~self._released)
                self._note_fallbacks(now, output.gnss_fallback)
                self._note_tracking(now, output.tracking_ranges_ok)
            compute_ms = (time.perf_counter() - tick_t0) * 1000.0
            self._record(now, max(0.0, now - scheduled) * 1000.0, compute_ms, tel, state, output)
            if self.watchdog is not None:
                self.watchdog.kick()
                self._log_watchdog_trips()

            if self.phase == "climb":
                if np.all(np.abs(state.height_m[state.active] - self.config.swarm.h_des) < mc.climb_tolerance_m):
                    self._enter("mission", now + self.period_s)
                    self._event("info", f"at {self.config.swarm.h_des:g} m; {self.goal.mode} begins")
                elif now - self.phase_since > mc.climb_timeout_s:
                    self._event("error", "climb timed out; every vehicle to Hold")
                    await self._fan_out("hold", lambda v: v.hold())
                    return "climb timeout"
            elif self.phase == "mission" and not end_reason:
                if self.goal.mode == "goto" and output is not None:
                    if output.goal_distance_m <= mc.arrival_radius_m:
                        arrived_since = now if math.isnan(arrived_since) else arrived_since
                        if now - arrived_since >= mc.arrival_hold_s:
                            end_reason = "arrived"
                    else:
                        arrived_since = math.nan
                if now - self.phase_since >= self.duration_s - 1e-9:
                    end_reason = end_reason or "duration"
                if end_reason:
                    self._event("info", f"mission ended ({end_reason}); end action: {mc.end_action}")
                    if mc.end_action == "hold":
                        await self._fan_out("hold", lambda v: v.hold())
                        return end_reason
                    await self._land(self.vehicles, now)
            elif self.phase == "held":
                if self.held_limit_s is not None and now - self.phase_since >= self.held_limit_s:
                    return end_reason
            elif self.phase == "land":
                landing = self._landing & self._linked
                if all(not tel[i].armed and not tel[i].in_air for i in np.flatnonzero(landing)):
                    self._event("info", "every vehicle landed and disarmed")
                    return end_reason or "landed"
                if now - self.phase_since > mc.landed_timeout_s:
                    self._event("error", "landing did not finish in time; check the vehicles")
                    return end_reason or "landing timeout"

            k += 1
            next_t = t0 + k * self.period_s
            behind = self.clock.now() - next_t
            if behind > self.period_s:  # skip the ticks already missed, keep the schedule
                skipped = int(behind // self.period_s)
                k += skipped
                self.missed_ticks += skipped
            self.ticks += 1
            await self.clock.sleep_until(t0 + k * self.period_s)

    def _log_watchdog_trips(self) -> None:
        assert self.watchdog is not None
        for trip in self.watchdog.drain():
            self._event(trip.level, f"watchdog: {trip.text}", trip.vehicle_id)

    def _estimate_target(self, now: float, state: FleetState) -> dict[str, float] | None:
        """The body's position from the UWB ranges (fleetctl/estimation/localization.py), for the log."""
        if self._origin_frame is None or self.goal.mode != "track":
            return None
        anchors = self._origin_frame.to_ned(state.lat_deg, state.lon_deg)[:, :2]
        ranges = np.where(state.active, state.target_range_m, np.nan)
        estimate, self._loc_state = estimate_target(
            self._loc_state, anchors, state.height_m, ranges, now - self.t_start, self._loc_params
        )
        return estimate_record(estimate, self._origin_frame)

    # --- one tick's inputs ---------------------------------------------------------------

    def _gather(self, now: float) -> tuple[FleetState, list[Telemetry]]:
        tel = [v.telemetry() for v in self.vehicles]
        n = len(tel)
        sf = self.config.safety
        frame = self.sensors.frame()
        alt = np.array([t.alt_rel_m for t in tel])
        laser = self._laser_heights(tel, frame.laser_m, frame.laser_stamp_s, now)
        self._note_laser_fallbacks(~np.isfinite(laser))
        height = np.where(np.isfinite(laser), laser, alt)
        self.gate.update(frame.uwb_m, frame.uwb_stamp_s)
        fresh = self.gate.fresh(now, sf.sensor_timeout_s)
        linked = np.array([t.is_valid and now - t.stamp_s <= sf.link_timeout_s for t in tel])
        self._linked = linked
        lat = np.array([t.lat_deg for t in tel])
        lon = np.array([t.lon_deg for t in tel])
        state = FleetState(
            lat_deg=lat,
            lon_deg=lon,
            height_m=np.nan_to_num(height),
            heading_deg=np.array([t.heading_deg for t in tel]),
            pair_range_m=fused_pair_ranges(fresh[:, :n]),
            gnss_distance_m=gnss_distance_matrix_m(np.nan_to_num(lat), np.nan_to_num(lon)),
            target_range_m=fresh[:, n],
            active=linked & ~self._released,
        )
        return state, tel

    def _laser_heights(self, tel: list[Telemetry], laser_m: np.ndarray, stamp_s: np.ndarray, now: float) -> np.ndarray:
        """Each vehicle's laser height: its serial laser, or PX4's DISTANCE_SENSOR when its
        ``laser = "mavlink"``; NaN when stale or invalid (the caller falls back to altitude)."""
        timeout = self.config.safety.sensor_timeout_s
        serial = np.where(now - stamp_s <= timeout, laser_m, np.nan)
        if not self.config.vehicles:
            return serial
        from_px4 = np.array([v.laser == "mavlink" for v in self.config.vehicles])
        px4 = np.array([t.distance_sensor_m for t in tel])
        return np.where(from_px4, px4, serial)

    # --- failsafes ------------------------------------------------------------------------

    async def _apply_failsafes(self, now: float, tel: list[Telemetry], state: FleetState, output: ControlOutput) -> str:
        """Carry out this tick's failsafe decisions; returns the end reason if the mission ends."""
        assert self._start_frame is not None
        ned = self._start_frame.to_ned(state.lat_deg, state.lon_deg)
        decisions = self.failsafes.check(
            now,
            tel,
            self._linked,
            self._released,
            np.hypot(ned[:, 0], ned[:, 1]),
            state.height_m,
            state.gnss_distance_m,
            output.uwb_distance_m,
            output.tracking_ranges_ok if self.goal.mode == "track" else None,
        )
        fleet_action = ""
        for d in decisions:
            vehicle = None if d.vehicle is None else self.vehicles[d.vehicle]
            self._event(d.level, d.text, vehicle.id if vehicle else None)
            if d.release and d.vehicle is not None:
                self._released[d.vehicle] = True
            if d.vehicle_action == "land" and vehicle is not None:
                await self._fan_out("land", lambda v: v.land(), only=[vehicle])
                self._landing[d.vehicle] = True
            if d.fleet_action == "land" or (d.fleet_action == "hold" and fleet_action != "land"):
                fleet_action = d.fleet_action
        if not fleet_action:
            return ""
        reason = "failsafe: " + next(d.kind for d in decisions if d.fleet_action)
        if fleet_action == "land":
            await self._land(self._unreleased(), now)
        else:
            await self._fan_out("hold", lambda v: v.hold(), only=self._unreleased())
            self._enter("held", now)
        return reason

    def _unreleased(self) -> list[Vehicle]:
        return [v for v, r in zip(self.vehicles, self._released, strict=True) if not r]

    async def _land(self, vehicles: Sequence[Vehicle], now: float) -> None:
        await self._fan_out("land", lambda v: v.land(), only=vehicles)
        for v in vehicles:
            self._landing[self.vehicles.index(v)] = True
        self._enter("land", now)

    def _enter(self, phase: str, since: float) -> None:
        self.phase = phase
        self.phase_since = since

    # --- commands ------------------------------------------------------------------------

    async def _send(self, command: np.ndarray, yaw: np.ndarray, active: np.ndarray | None = None) -> None:
        sends = [
            v.set_velocity_ned(float(c[0]), float(c[1]), float(c[2]), float(y))
            for v, c, y, a in zip(
                self.vehicles, command, yaw, np.ones(len(command), bool) if active is None else active, strict=True
            )
            if a
        ]
        await asyncio.gather(*sends)

    async def _fan_out(
        self,
        what: str,
        command: Callable[[Vehicle], Awaitable[None]],
        quiet: bool = False,
        only: Sequence[Vehicle] | None = None,
    ) -> dict[str, BaseException | None]:
        """Run one command on every vehicle at once; a result (None = done) per vehicle id."""

        async def one(vehicle: Vehicle) -> BaseException | None:
            try:
                await asyncio.wait_for(
                    command(vehicle),
                    self.config.mission.connect_timeout_s + COMMAND_TIMEOUT_S
                    if what == "connect"
                    else COMMAND_TIMEOUT_S,
                )
            except (VehicleError, TimeoutError, OSError) as exc:
                if not quiet:
                    self._event("error", f"{what} failed: {_describe(exc)}", vehicle.id)
                return exc
            return None

        targets = self.vehicles if only is None else list(only)
        results = await asyncio.gather(*(one(v) for v in targets))
        return {v.id: r for v, r in zip(targets, results, strict=True)}

    # --- the log -------------------------------------------------------------------------

    def _event(self, level: str, text: str, vehicle: str | None = None) -> None:
        t = self.clock.now() - self.t_start
        record = {"type": "event", "t": round(t, 3), "level": level, "vehicle": vehicle, "text": text}
        self.events.append(record)
        if self.log is not None:
            self.log.event(t, level, text, vehicle)
        if self.on_event is not None:
            self.on_event(record)

    def _note_fallbacks(self, now: float, fallback: np.ndarray) -> None:
        """One event a tick for the pairs that started (or stopped) using the GNSS distance.

        One line for all of them: a fleet without UWB has N (N - 1) / 2 such pairs, and an event
        per pair at N = 32 made the first mission tick overrun the watchdog (bench/RESULTS.md)."""
        lost = np.argwhere(np.triu(fallback & ~self._fallback, 1))
        back = np.argwhere(np.triu(~fallback & self._fallback, 1))
        if len(lost):
            self._event("warning", f"{_pairs(self.vehicles, lost)}: no fresh UWB range, using the GNSS distance")
        if len(back):
            self._event("info", f"{_pairs(self.vehicles, back)}: UWB range back")
        self._fallback = fallback

    def _note_laser_fallbacks(self, fallback: np.ndarray) -> None:
        """Say when a vehicle's height starts or stops coming from PX4's relative altitude.

        Silent on the ground and in the climb's first metre, where the laser reads "too close"."""
        if self.phase not in ("mission", "held"):
            self._laser_fallback = fallback
            return
        for i in np.flatnonzero(fallback != self._laser_fallback):
            if fallback[i]:
                self._event(
                    "warning", "laser stale or invalid: height from PX4's relative altitude", self.vehicles[i].id
                )
            else:
                self._event("info", "laser readings back", self.vehicles[i].id)
        self._laser_fallback = fallback

    def _note_tracking(self, now: float, ok: bool) -> None:
        if ok != self._tracking_ok:
            if ok:
                self._event("info", "target ranges back: tracking resumed")
            else:
                self._event("warning", "too few fresh target ranges: tracking velocity zero, integral frozen")
            self._tracking_ok = ok

    def _record(
        self,
        now: float,
        late_ms: float,
        compute_ms: float,
        tel: list[Telemetry],
        state: FleetState,
        output: ControlOutput | None,
    ) -> None:
        sending = self.phase in ("climb", "mission") and self._laws is not None
        record = tick_record(
            t_s=now - self.t_start,
            phase=self.phase,
            ids=[v.id for v in self.vehicles],
            telemetry=tel,
            state=state,
            output=output,
            commands=self._laws if sending else None,
            target_estimate=self._estimate_target(now, state),
            late_ms=late_ms,
            compute_ms=compute_ms,
        )
        if output is not None and self.goal.mode == "goto":
            record["goal_distance"] = rounded(output.goal_distance_m, 3)
        if self.truth is not None:
            record["truth"] = self.truth()
        self.log.tick(record)
        if self.on_tick is not None:
            self.on_tick(record)


def _pairs(vehicles: Sequence[Vehicle], pairs: np.ndarray, shown: int = 6) -> str:
    names = [f"{vehicles[i].id}-{vehicles[j].id}" for i, j in pairs]
    more = f" and {len(names) - shown} more" if len(names) > shown else ""
    return ("pair " if len(names) == 1 else "pairs ") + ", ".join(names[:shown]) + more


def _describe(exc: BaseException) -> str:
    if isinstance(exc, VehicleError):
        return exc.reason
    if isinstance(exc, TimeoutError):
        return "timed out"
    return str(exc) or type(exc).__name__


def _per_vehicle(what: str, failed: dict[str, BaseException]) -> str:
    return f"{what}: " + "; ".join(f"{vid}: {_describe(err)}" for vid, err in failed.items())
