"""In-flight failsafes: what is wrong this tick, and what fleetctl does about it.

:class:`FailsafeMonitor` looks at one tick's telemetry and fleet state and returns the
:class:`Failsafe` decisions to carry out; each condition fires once (it is latched per vehicle or
pair), so the log gets one event per incident, not one per tick. ``mission.py`` carries the
actions out. The rules (``[safety]`` in the fleet file):

=================  ================================================  ==========================
condition          vehicle                                           the fleet
=================  ================================================  ==========================
link lost          leaves the formation (no more setpoints)          ``on_link_loss``: continue,
                                                                     hold (default) or land
no position        leaves the formation: heartbeats come, positions  ``on_link_loss``
                   do not (GNSS lost)
mode changed       released: a pilot or PX4 took it (no setpoints)   the others hold
PX4's own fence    released: PX4 flies GF_ACTION; said as such       hold
low battery        lands, leaves the formation                       ``on_low_battery``: land
                                                                     (the rest re-form) or
                                                                     land_all
on the ground      released, zero setpoint, landed (PX4 disarms it)  hold
after flying
under the floor    released and held (``min_altitude_m``, mission    ``on_geofence``: hold
                   only, the lower of laser and PX4's altitude)      (default) or land
closer than        repulsive override (control/separation.py), and   -
min_separation     a warning
closer than        -                                                 hold
separation_floor
GNSS and UWB       a warning                                         -
disagree
geofence           -                                                 ``on_geofence``
(PX4's position;
ceiling: the
higher of laser
and PX4's altitude)
target lost        -                                                 after ``target_lost_timeout_s``
                                                                     ``on_sensor_loss``
=================  ================================================  ==========================

A laser distrusted against PX4's altitude (``height_check.py``) is not a failsafe: the altitude
law takes PX4's altitude for that vehicle, and the narrator says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fleetctl.config import SafetyConfig
from fleetctl.config.actions import BatteryAction, FleetAction, VehicleAction
from fleetctl.flight.failsafe_decision import Failsafe
from fleetctl.flight.inputs import TickInputs
from fleetctl.flight.px4_fence import Px4FenceLimit, Px4FenceViolation
from fleetctl.flight.separation_guard import SeparationGuard
from fleetctl.vehicle import FlightMode, Telemetry

__all__ = ["Failsafe", "FailsafeMonitor", "SafetyInputs"]

OFFBOARD_GRACE_S = 3.0  # from the climb's start, a vehicle not yet reported in Offboard is not "left"
GROUND_CONTACT_M = 0.3  # lower than this (by the lower height source) after flying: on the ground
LOW_PERSIST_S = 0.3  # a height under the floor or the ground's lasts this long before it counts


@dataclass(frozen=True, slots=True)
class SafetyInputs:
    """What the failsafes judge on one tick of the climb or the mission: the tick's inputs, the
    vehicles released so far, each one's horizontal distance from the takeoff centre by PX4's
    position, the UWB pair distances the laws used, whether the target ranges are fresh (None when
    not tracking), and whether the mission (where the floor applies) has begun."""

    now_s: float
    tick: TickInputs
    released: NDArray[np.bool_]
    horizontal_from_start_m: NDArray[np.float64]
    uwb_distance_m: NDArray[np.float64]
    target_ranges_ok: bool | None
    in_mission: bool
    px4_fence: Sequence[Px4FenceViolation | None] = ()  # per vehicle: PX4's own fence breach it reported


@dataclass
class FailsafeMonitor:
    safety: SafetyConfig
    ids: list[str]  # vehicle ids in formation order: every message names vehicles by id
    _latched: set[tuple[str, int, int]] = field(default_factory=set)
    _target_ok_s: float = math.nan
    _seen_offboard: set[int] = field(default_factory=set)
    _first_check_s: float = math.nan
    _airborne: NDArray[np.bool_] = field(init=False)  # seen in the air above the floor this flight

    _below_since_s: NDArray[np.float64] = field(init=False)  # since when under the floor (inf: not)
    _separation: SeparationGuard = field(init=False)

    def __post_init__(self) -> None:
        self._airborne = np.zeros(len(self.ids), bool)
        self._below_since_s = np.full(len(self.ids), np.inf)
        self._separation = SeparationGuard(self.safety, self.ids)

    def _once(self, kind: str, i: int = -1, j: int = -1) -> bool:
        key = (kind, i, j)
        if key in self._latched:
            return False
        self._latched.add(key)
        return True

    def check(self, view: SafetyInputs) -> list[Failsafe]:
        """Decisions for this tick of the climb or the mission (in both the separation guard pushes
        close pairs apart). A released vehicle stays under the battery, separation and fence checks
        while its link is up; one in a pilot's mode only gets warnings."""
        s, tick, now_s = self.safety, view.tick, view.now_s
        out: list[Failsafe] = []
        self._first_check_s = now_s if math.isnan(self._first_check_s) else self._first_check_s
        self._seen_offboard.update(i for i, t in enumerate(tick.telemetry) if t.mode is FlightMode.OFFBOARD)
        lowest = tick.heights.lowest_m
        with np.errstate(invalid="ignore"):
            self._airborne |= np.array([t.in_air for t in tick.telemetry]) & (lowest > s.min_altitude_m)
        for i, t in enumerate(tick.telemetry):
            if view.released[i]:
                out += self._released(i, t, tick)
                continue
            if not tick.positioned[i]:
                out += self._lost(i, tick)
            elif t.mode is not FlightMode.OFFBOARD and self._left_offboard(i, now_s):
                if self._once("mode", i):
                    out.append(self._left(i, t, view.px4_fence[i] if view.px4_fence else None))
            elif math.isfinite(t.battery_pct) and t.battery_pct < s.min_battery_pct:
                if self._once("battery", i):
                    all_land = s.on_low_battery == BatteryAction.LAND_ALL
                    out.append(Failsafe(
                        "low_battery",
                        f"battery {t.battery_pct:.0f} % below {s.min_battery_pct:g} %: "
                        f"landing it; fleet: {'land' if all_land else 're-form without it'}",
                        vehicle=i, release=True, vehicle_action=VehicleAction.LAND,
                        fleet_action=FleetAction.LAND if all_land else FleetAction.CONTINUE,
                    ))
            else:
                out += self._ground(i, t, lowest[i], view)
        out += self._separation.check(tick.linked, tick.state.gnss_distance_m, view.uwb_distance_m)
        out += self._fence(view)
        if view.target_ranges_ok is not None:
            out += self._target(now_s, view.target_ranges_ok)
        return out

    def held(self, tick: TickInputs) -> list[Failsafe]:
        """While the fleet holds (each vehicle in PX4's Hold): a vehicle's low battery lands it."""
        return [d for i, t in enumerate(tick.telemetry) if tick.linked[i] for d in self._released_battery(i, t)]

    def _left(self, i: int, t: Telemetry, fence: Px4FenceViolation | None) -> Failsafe:
        """Out of Offboard: PX4's own fence said why (``px4_fence.py``), or a pilot or PX4's failsafe."""
        if fence is None:
            return Failsafe("mode_change", f"left offboard (now {t.mode}): released, the others hold",
                            vehicle=i, release=True, fleet_action=FleetAction.HOLD)
        broke = {
            Px4FenceLimit.MAX_ALTITUDE: f"above its GF_MAX_VER_DIST at {t.alt_rel_m:.1f} m",
            Px4FenceLimit.MAX_DISTANCE: "beyond its GF_MAX_HOR_DIST from home",
        }.get(fence.limit, "outside its geofence")
        return Failsafe("px4_fence", f"PX4's own fence: {broke} (\"{fence.text.text.strip()}\"), PX4 flies it in "
                        f"{t.mode}: released, every vehicle holds",
                        vehicle=i, release=True, fleet_action=FleetAction.HOLD)

    def _lost(self, i: int, tick: TickInputs) -> list[Failsafe]:
        """No position: a heartbeat since says the link lives (GNSS lost), none within the heartbeat's
        timeout says the link is gone; in between, wait (a second at most) to say which."""
        s = self.safety
        if tick.heard_without_position[i] and self._once("position", i):
            return [Failsafe("no_position", f"no position from PX4 for {s.link_timeout_s:g} s while its heartbeats "
                             f"come (GNSS lost?): left the formation; fleet: {s.on_link_loss}",
                             vehicle=i, release=True, fleet_action=s.on_link_loss)]
        if not tick.linked[i] and self._once("link", i):
            return [Failsafe("link_lost", f"link lost (no telemetry for {s.link_timeout_s:g} s): "
                             f"left the formation; fleet: {s.on_link_loss}", vehicle=i, release=True,
                             fleet_action=s.on_link_loss)]
        return []

    def _released(self, i: int, t: Telemetry, tick: TickInputs) -> list[Failsafe]:
        """A vehicle out of the formation: its battery while linked (its position lost, the
        supervisor says: ``supervision.py``)."""
        return self._released_battery(i, t) if tick.linked[i] else []

    def _ground(self, i: int, t: Telemetry, lowest_m: float, view: SafetyInputs) -> list[Failsafe]:
        """A vehicle that flew and is on the ground again (PX4's land detector, or under
        :data:`GROUND_CONTACT_M` by the lower height source); in the mission, one under the floor.
        A height under either must last :data:`LOW_PERSIST_S` (one reading of 0.00 m was seen on PX4
        SITL as its distance sensor came back)."""
        s = self.safety
        below = math.isfinite(lowest_m) and lowest_m < s.min_altitude_m
        self._below_since_s[i] = min(self._below_since_s[i], view.now_s) if below else math.inf
        lasting = view.now_s - self._below_since_s[i] >= LOW_PERSIST_S - 1e-9
        low = lasting and lowest_m < GROUND_CONTACT_M
        if self._airborne[i] and (not t.in_air or low) and self._once("ground", i):
            how = "PX4 reports it landed" if not t.in_air else f"{lowest_m:.2f} m high"
            return [Failsafe("ground_contact", f"on the ground during the flight ({how}): released, zero setpoint, "
                             "landing it; every vehicle holds", vehicle=i, release=True,
                             vehicle_action=VehicleAction.LAND, fleet_action=FleetAction.HOLD)]
        if view.in_mission and lasting and self._once("floor", i):
            return [Failsafe("below_floor", f"{lowest_m:.2f} m high by the lower of its laser and PX4's altitude, "
                             f"under the floor of {s.min_altitude_m:g} m ([safety] min_altitude_m): holding it; "
                             f"{_every_vehicle(s.on_geofence)}", vehicle=i, release=True,
                             vehicle_action=VehicleAction.HOLD, fleet_action=s.on_geofence)]
        return []

    def _fence(self, view: SafetyInputs) -> list[Failsafe]:
        """Outside the geofence by PX4's position, or above the ceiling by the higher of the laser and
        PX4's altitude (the laws fly by the laser: the ceiling must not trust it alone)."""
        s, tick = self.safety, view.tick
        away, high = view.horizontal_from_start_m, tick.heights.highest_m
        with np.errstate(invalid="ignore"):
            outside = tick.linked & tick.positioned & ((away > s.geofence_radius_m) | (high > s.max_altitude_m))
        out = []
        for index in np.flatnonzero(outside):
            i = int(index)
            if not self._once("fence", i):
                continue
            where = f"outside the geofence ({away[i]:.0f} m from the start, {high[i]:.1f} m high)"
            if tick.telemetry[i].mode is FlightMode.MANUAL:
                out.append(Failsafe("geofence", f"{where}, in a pilot's mode: the pilot must bring it back",
                                    level="warning", vehicle=i))
            else:
                out.append(Failsafe("geofence", f"{where}: {_every_vehicle(s.on_geofence)}",
                                    vehicle=i, fleet_action=s.on_geofence))
        return out

    def _left_offboard(self, i: int, now_s: float) -> bool:
        """Seen in Offboard before, or not yet after the grace for the mode's telemetry to
        catch up with the switch (MAVSDK reports the mode from the next HEARTBEAT)."""
        return i in self._seen_offboard or now_s - self._first_check_s > OFFBOARD_GRACE_S

    def _released_battery(self, i: int, t: Telemetry) -> list[Failsafe]:
        s = self.safety
        if not (math.isfinite(t.battery_pct) and t.battery_pct < s.min_battery_pct and self._once("battery", i)):
            return []
        low = f"battery {t.battery_pct:.0f} % below {s.min_battery_pct:g} %"
        if t.mode is FlightMode.MANUAL:
            return [Failsafe("low_battery", f"{low}, in a pilot's mode: the pilot must land it", "warning", i)]
        return [Failsafe("low_battery", f"{low}: landing it", vehicle=i, vehicle_action=VehicleAction.LAND)]

    def _target(self, now_s: float, ok: bool) -> list[Failsafe]:
        s = self.safety
        if ok or math.isnan(self._target_ok_s):
            self._target_ok_s = now_s if ok or math.isnan(self._target_ok_s) else self._target_ok_s
            if ok:
                self._latched.discard(("target", -1, -1))
            return []
        if now_s - self._target_ok_s >= s.target_lost_timeout_s and self._once("target"):
            return [
                Failsafe(
                    "target_lost",
                    f"no fresh target ranges for {s.target_lost_timeout_s:g} s: fleet: {s.on_sensor_loss}",
                    fleet_action=s.on_sensor_loss,
                )
            ]
        return []


def _every_vehicle(action: FleetAction) -> str:
    """What the fleet does, said as such: ``on_geofence = "land"`` lands it at once (``mission.py``),
    ``"hold"`` holds it (then the held fleet's timeout lands it)."""
    return "every vehicle lands" if action == FleetAction.LAND else "every vehicle holds"
