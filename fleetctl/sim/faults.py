"""Faults of the simulated World: a catalogue, a schedule, and where the World's outputs lie.

A :class:`FaultSchedule` says which fault (:class:`FaultKind`) hits which vehicle, from when until
when, and its value. Times are seconds after the fleet's first arm (the first moment any
autopilot of the World is armed), so the same schedule means the same moment of the flight to the
built-in simulator (lockstep) and to the MAVLink emulator (wall clock, whose fleetctl connects
some seconds after it starts). ``end_s = inf``: for good.

:class:`WorldFaults` applies a schedule where the World's outputs are made, so the simulator and
the emulator both fly it: the lasers (``sim/sensors.py`` and the emulator's DISTANCE_SENSOR), the
UWB modules (``sim/sensors.py``), GNSS (``SimGnss``: NaN, and the emulator sends no
GLOBAL_POSITION_INT; or offset), the battery (``World.battery_pct``), the autopilot model (takeover, GNSS-loss
failsafe, refusals, reboot: here, each physics step), the link (``drivers/sim.py`` and the
emulator fall silent) and the control loop (``SimClock``: a stall). A lying sensor is the sensor
lying: the World's positions stay the truth.

Values by kind: laser stuck at ``value`` m; laser offset by ``value`` m; laser and UWB noise of
sigma ``value`` m; UWB stuck at ``value`` m (every range of the vehicle's module); UWB offset by
``value`` m; GNSS offset by ``value`` m horizontally towards ``bearing_deg`` (from north,
clockwise) from its start: a wrong RTK base position, a fix locked on a reflection (the laws that
steer by GNSS move the true vehicle the other way); battery drains at :data:`DRAIN_PCT_S` down to
``value`` %; a reboot keeps the link silent ``value`` s (the boot); a loop stall lasts ``value``
s. The others take no value.

Refusals (:attr:`FaultKind.DENY_ARM`, :attr:`FaultKind.DENY_OFFBOARD`) act the whole flight:
their times are ignored, since they act before the first arm that the times count from.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fleetctl.vehicle import FlightMode, Severity

# the World (sim/world.py) owns a WorldFaults, so this module cannot import it: ``world`` below
# is a World, typed Any
World = Any

__all__ = ["DRAIN_PCT_S", "Fault", "FaultKind", "FaultSchedule", "WorldFaults"]

DRAIN_PCT_S = 20.0  # battery drain of a BATTERY_DRAIN fault, percent a second (a failing cell: seconds, not minutes)
RESEND_PERIOD_S = 0.05  # MAVSDK resends the last setpoint at 20 Hz (DESIGN.md "Safety")


class FaultKind(StrEnum):
    LASER_STUCK = "laser_stuck"
    LASER_OFFSET = "laser_offset"
    LASER_NOISE = "laser_noise"
    LASER_SILENT = "laser_silent"
    UWB_STUCK = "uwb_stuck"
    UWB_OFFSET = "uwb_offset"
    UWB_NOISE = "uwb_noise"
    UWB_SILENT = "uwb_silent"
    GNSS_LOST = "gnss_lost"
    GNSS_OFFSET = "gnss_offset"
    BATTERY_DRAIN = "battery_drain"
    PILOT_TAKEOVER = "pilot_takeover"
    DENY_OFFBOARD = "deny_offboard"
    DENY_ARM = "deny_arm"
    LINK_FREEZE = "link_freeze"
    LINK_LOST = "link_lost"
    AUTOPILOT_REBOOT = "autopilot_reboot"
    LOOP_STALL = "loop_stall"

    @property
    def is_laser(self) -> bool:
        return self.value.startswith("laser_")

    @property
    def is_uwb(self) -> bool:
        return self.value.startswith("uwb_")


@dataclass(frozen=True, slots=True)
class Fault:
    """One fault: ``kind`` on vehicle ``vehicle`` (its index) from ``start_s`` to ``end_s``;
    ``bearing_deg`` only of a GNSS offset."""

    kind: FaultKind
    vehicle: int
    start_s: float
    end_s: float = math.inf
    value: float = math.nan
    bearing_deg: float = math.nan

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["kind"] = str(self.kind)
        d["end_s"] = None if math.isinf(self.end_s) else self.end_s
        d["value"] = None if math.isnan(self.value) else self.value
        if math.isnan(self.bearing_deg):
            del d["bearing_deg"]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Fault:
        end, value = d.get("end_s"), d.get("value")
        return cls(FaultKind(d["kind"]), int(d["vehicle"]), float(d["start_s"]),
                   math.inf if end is None else float(end), math.nan if value is None else float(value),
                   float(d.get("bearing_deg", math.nan)))

    @property
    def offset_ned_m(self) -> NDArray[np.float64]:
        """A GNSS offset's vector (north, east, down; m): horizontal."""
        b = math.radians(self.bearing_deg)
        return np.array([self.value * math.cos(b), self.value * math.sin(b), 0.0])


@dataclass(frozen=True, slots=True)
class FaultSchedule:
    """The faults of one flight, and the seed of their noise."""

    faults: tuple[Fault, ...] = ()
    seed: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "faults": [f.as_dict() for f in self.faults]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FaultSchedule:
        return cls(tuple(Fault.from_dict(f) for f in d.get("faults", ())), int(d.get("seed", 0)))


@dataclass
class WorldFaults:
    """A schedule applied to one World; the World calls :meth:`apply` every physics step."""

    schedule: FaultSchedule = field(default_factory=FaultSchedule)
    armed_at_s: float = math.inf  # World time of the fleet's first arm: the schedule's zero
    onsets_s: dict[int, float] = field(default_factory=dict)  # fault index -> World time it began
    boot_pos_ned_m: dict[int, NDArray[np.float64]] = field(default_factory=dict)  # after a reboot
    _rng: np.random.Generator = field(init=False)
    _stalled: set[int] = field(default_factory=set)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.schedule.seed)

    @property
    def any(self) -> bool:
        return bool(self.schedule.faults)

    def rel_s(self, world_t_s: float) -> float:
        """Schedule time of World time ``world_t_s`` (``-inf`` before the first arm)."""
        return world_t_s - self.armed_at_s if math.isfinite(self.armed_at_s) else -math.inf

    def active(self, kind: FaultKind, vehicle: int, world_t_s: float) -> Fault | None:
        t = self.rel_s(world_t_s)
        for f in self.schedule.faults:
            if f.kind is kind and f.vehicle == vehicle and f.active(t):
                return f
        return None

    # --- the autopilot and the World, each physics step ----------------------------------

    def apply(self, world: World) -> None:
        """Begin the faults whose time has come (edge-triggered: each acts once at its onset)."""
        t = world.t_s
        for i, ap in enumerate(world.autopilots):
            ap.deny_arm = any(f.kind is FaultKind.DENY_ARM and f.vehicle == i for f in self.schedule.faults)
            ap.deny_offboard = any(f.kind is FaultKind.DENY_OFFBOARD and f.vehicle == i for f in self.schedule.faults)
            if ap.armed and not math.isfinite(self.armed_at_s):
                self.armed_at_s = t
        rel = self.rel_s(t)
        for k, f in enumerate(self.schedule.faults):
            if k in self.onsets_s or not f.active(rel):
                if k in self.onsets_s and f.kind is FaultKind.GNSS_LOST and not f.active(rel):
                    world.autopilots[f.vehicle].position_valid = True
                continue
            self.onsets_s[k] = t
            self._begin(world, f)

    def _begin(self, world: World, f: Fault) -> None:
        t, i = world.t_s, f.vehicle
        ap, pos = world.autopilots[i], world.pos_ned_m[i]
        if f.kind is FaultKind.PILOT_TAKEOVER:
            ap.hold_pos_ned_m = pos.copy()  # a pilot in Position mode, modelled as holding still
            ap.mode = FlightMode.MANUAL
            ap.descending = False
            ap.say(t, Severity.WARNING, "Pilot took over: Position mode")
        elif f.kind is FaultKind.GNSS_LOST:
            # PX4 v1.15: without GNSS, EKF2 has no horizontal position or velocity; Offboard, Hold
            # and Return need them, so the failsafe falls back to Descend (a landing without
            # position control; reported as AUTO_LAND), Land where only altitude is known
            # (commander/failsafe/framework.cpp, modeCanRun / fallback; ../shared/px4-sitl/README.md:
            # SIM_GPS_USED 2 "goes to its own failsafe"). Heartbeats keep coming.
            ap.position_valid = False
            if ap.armed and not world.on_ground(i):
                ap.descend(t)
        elif f.kind is FaultKind.AUTOPILOT_REBOOT:
            # after the boot: on the ground, disarmed, home where it now is (the brief's model of a
            # restarted autopilot); the fall itself is not modelled
            world.pos_ned_m[i, 2] = 0.0
            world.vel_ned_m_s[i] = 0.0
            ap.reset(t, world.pos_ned_m[i])
            self.boot_pos_ned_m[i] = world.pos_ned_m[i].copy()

    # --- the link ------------------------------------------------------------------------

    def link_silent(self, vehicle: int, world_t_s: float) -> bool:
        """The vehicle neither sends nor hears (a frozen or lost link, a reboot's boot)."""
        t = self.rel_s(world_t_s)
        for f in self.schedule.faults:
            if f.vehicle != vehicle:
                continue
            if f.kind in (FaultKind.LINK_FREEZE, FaultKind.LINK_LOST) and f.active(t):
                return True
            if f.kind is FaultKind.AUTOPILOT_REBOOT and f.start_s <= t < f.start_s + _or(f.value, 5.0):
                return True
        return False

    # --- the battery ---------------------------------------------------------------------

    def battery_pct(self, vehicle: int, model_pct: float, world_t_s: float) -> float:
        t = self.rel_s(world_t_s)
        for f in self.schedule.faults:
            if f.kind is FaultKind.BATTERY_DRAIN and f.vehicle == vehicle and t >= f.start_s:
                model_pct = min(model_pct, max(f.value, model_pct - DRAIN_PCT_S * (t - f.start_s)))
        return model_pct

    # --- the sensors ---------------------------------------------------------------------

    def lasers(self, world_t_s: float, reading_m: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """The lasers' readings as the faults make them, and which lasers say nothing this time."""
        out, silent = reading_m.copy(), np.zeros(len(reading_m), bool)
        for i in range(len(out)):
            out[i], silent[i] = self.laser(i, world_t_s, float(out[i]))
        return out, silent

    def laser(self, vehicle: int, world_t_s: float, reading_m: float) -> tuple[float, bool]:
        """One laser's reading (m, NaN: not a distance) and whether it says nothing at all."""
        t = self.rel_s(world_t_s)
        for f in self.schedule.faults:
            if f.vehicle != vehicle or not f.kind.is_laser or not f.active(t):
                continue
            if f.kind is FaultKind.LASER_SILENT:
                return math.nan, True
            if f.kind is FaultKind.LASER_STUCK:
                reading_m = f.value
            elif f.kind is FaultKind.LASER_OFFSET:
                reading_m += f.value
            elif f.kind is FaultKind.LASER_NOISE:
                reading_m += float(self._rng.normal(0.0, f.value))
        return reading_m, False

    def uwb(self, world_t_s: float, range_m: NDArray[np.float64], fresh: NDArray[np.bool_]) -> None:
        """Fault the (n, m) ranges in place: row i is vehicle i's module, column i (i < n) the
        ranges others measure to it (two-way ranging needs both ends)."""
        t = self.rel_s(world_t_s)
        for f in self.schedule.faults:
            if not f.kind.is_uwb or not f.active(t):
                continue
            i = f.vehicle
            for sel in (np.s_[i, :], np.s_[:, i]):
                if f.kind is FaultKind.UWB_SILENT:
                    fresh[sel] = False
                elif f.kind is FaultKind.UWB_STUCK:
                    range_m[sel] = f.value
                elif f.kind is FaultKind.UWB_OFFSET:
                    range_m[sel] = range_m[sel] + f.value
                elif f.kind is FaultKind.UWB_NOISE:
                    range_m[sel] = np.abs(range_m[sel] + self._rng.normal(0.0, f.value, size=range_m[sel].shape))

    def gnss_lost(self, n: int, world_t_s: float) -> NDArray[np.bool_]:
        return np.array([self.active(FaultKind.GNSS_LOST, i, world_t_s) is not None for i in range(n)])

    def gnss_offset_ned_m(self, n: int, world_t_s: float) -> NDArray[np.float64]:
        """(n, 3): what each vehicle's GNSS fix is off by now (north, east, down; m)."""
        faults = [self.active(FaultKind.GNSS_OFFSET, i, world_t_s) for i in range(n)]
        return np.array([np.zeros(3) if f is None else f.offset_ned_m for f in faults])

    # --- the control loop ----------------------------------------------------------------

    def stall(self, world: World) -> None:
        """A loop stall whose time has come: the World runs on for its length while fleetctl does
        nothing, and MAVSDK resends each vehicle's last setpoint (DESIGN.md "Safety": the trap)."""
        rel = self.rel_s(world.t_s)
        for k, f in enumerate(self.schedule.faults):
            if f.kind is not FaultKind.LOOP_STALL or k in self._stalled or rel < f.start_s:
                continue
            self._stalled.add(k)
            self.onsets_s[k] = world.t_s
            end = world.t_s + _or(f.value, 1.0)
            while world.t_s < end - 1e-9:
                for ap in world.autopilots:
                    if math.isfinite(ap.setpoint_stamp_s):
                        ap.setpoint_stamp_s = world.t_s
                world.step_to(min(end, world.t_s + RESEND_PERIOD_S))


def _or(x: float, default: float) -> float:
    return default if math.isnan(x) else x
