"""What one emulated PX4 knows of its vehicle: its place in the World, how it boots, its faults.

Start-up as real PX4 shows it (SENSORS.md): until ``settle_s`` has passed the estimator has no
global position (no GLOBAL_POSITION_INT, no home, GPS and pre-arm bits unhealthy) and arming is
denied; the first arm request after that is denied once more ("horizontal velocity unstable").

The telemetry (``mavlink_telemetry.py``) and the command handling (``mavlink_commands.py``) of an
emulated vehicle both read this state, and the link (``mavlink_vehicle.py``) owns it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fleetctl.sim.autopilot import SimAutopilot
from fleetctl.sim.sensors import SimGnss
from fleetctl.sim.world import World
from fleetctl.vehicle import FlightMode, Severity

__all__ = ["Px4State", "StartupModel", "VehicleFaults"]

TAKEOFF_REACHED_M = 0.2


@dataclass(frozen=True, slots=True)
class StartupModel:
    """How the emulated PX4 boots: estimator settling time and the first-arm denial."""

    settle_s: float = 3.0
    first_arm_denied: bool = True
    # a global position (GLOBAL_POSITION_INT, home) from then on; None: from settle_s. Real PX4
    # publishes one well before it passes its pre-arm checks (armable 30-40 s after boot).
    position_s: float | None = None


@dataclass(frozen=True, slots=True)
class VehicleFaults:
    """Fault injection for one vehicle; times are emulator seconds since start."""

    silent_at_s: float = math.inf  # from then on the vehicle neither sends nor listens
    laser_lost_at_s: float = math.inf  # from then on no DISTANCE_SENSOR: PX4 sends it only on a reading
    deny_offboard: bool = False  # every switch to offboard is rejected
    battery_pct: float | None = None  # a fixed battery level (low-battery tests)
    rc_takeover_at_s: float = math.inf  # a pilot switches to Position mode with the sticks
    # ... or this long after the vehicle first entered Offboard: a takeover in the mission however
    # long the connect, the arm and the climb took (at 9 s after boot it once came in the climb)
    rc_takeover_in_offboard_s: float = math.inf
    sys_id: int | None = None  # MAV_SYS_ID other than index + 1 (duplicate-id tests)
    start_in_air_m: float = 0.0  # > 0: boots armed, hovering this high in Hold (another ground station flew it)


class Px4State:
    """Vehicle ``index`` of the World as its emulated PX4 sees it; times are emulator seconds."""

    def __init__(self, index: int, world: World, gnss: SimGnss, startup: StartupModel, faults: VehicleFaults) -> None:
        self.index = index
        self.world = world
        self.gnss = gnss
        self.startup = startup
        self.faults = faults
        self.sys_id = faults.sys_id if faults.sys_id is not None else index + 1
        self.origin_ned_m = world.pos_ned_m[index].copy()  # where it booted: local frame, home
        if faults.start_in_air_m > 0:
            world.pos_ned_m[index, 2] = self.origin_ned_m[2] - faults.start_in_air_m
            self.autopilot.arm(world.t_s, self.origin_ned_m)
            self.autopilot.hold(world.pos_ned_m[index])
        self.params_extra: dict[str, float] = {"MAV_SYS_ID": float(self.sys_id)}
        self.arm_denials_left = 1 if startup.first_arm_denied else 0
        self._rc_taken = False
        self._offboard_at_s = math.inf  # when it first entered Offboard

    @property
    def autopilot(self) -> SimAutopilot:
        return self.world.autopilots[self.index]

    @property
    def pos_ned_m(self) -> np.ndarray:
        return self.world.pos_ned_m[self.index]

    def home_ned_m(self) -> np.ndarray:
        """PX4 sets home at boot and again at each arming (a reboot fault boots it again: sim/faults.py)."""
        ap = self.autopilot
        booted = self.world.faults.boot_pos_ned_m.get(self.index, self.origin_ned_m)
        return ap.home_ned_m if math.isfinite(ap.armed_at_s) else booted

    def settled(self, t_s: float) -> bool:
        return t_s >= self.startup.settle_s

    def has_position(self, t_s: float) -> bool:
        start = self.startup.position_s
        return self.settled(t_s) if start is None else t_s >= start

    def silent(self, t_s: float) -> bool:
        w = self.world
        return t_s >= self.faults.silent_at_s or (w.faults.any and w.faults.link_silent(self.index, w.t_s))

    def in_air(self) -> bool:
        return not self.world.on_ground(self.index)

    def battery_pct(self) -> float:
        """The World's battery model (``World.battery_pct``) unless a fault fixes the level."""
        fixed = self.faults.battery_pct
        return fixed if fixed is not None else self.world.battery_pct(self.index)

    def apply_time_rules(self, t_s: float) -> None:
        """PX4's rules the autopilot model leaves to the emulator: the end of Takeoff, a pilot's takeover."""
        ap = self.autopilot
        if ap.mode is FlightMode.TAKEOFF and abs(self.pos_ned_m[2] - ap.hold_pos_ned_m[2]) < TAKEOFF_REACHED_M:
            ap.hold(self.pos_ned_m)  # PX4 switches to Hold when the takeoff altitude is reached
        if ap.mode is FlightMode.OFFBOARD and self._offboard_at_s == math.inf:
            self._offboard_at_s = t_s
        in_offboard_s = t_s - self._offboard_at_s
        if not self._rc_taken and (t_s >= self.faults.rc_takeover_at_s
                                   or in_offboard_s >= self.faults.rc_takeover_in_offboard_s):
            self._rc_taken = True
            ap.hold(self.pos_ned_m)
            ap.mode = FlightMode.MANUAL
            ap.say(t_s, Severity.WARNING, "Pilot took over: Position mode")
