"""The simulated backend: a :class:`~fleetctl.vehicle.Vehicle` onto one vehicle of a World.

Commands go to the vehicle's PX4-like autopilot model (``sim/autopilot.py``) exactly as a real
backend's go to PX4, and its refusals come back as :class:`CommandRejected`, so the mission loop
cannot tell this backend from a real one. The texts the model would send as PX4 (the reason of
each refusal, its own failsafes) come out of :meth:`SimVehicle.drain_status_texts`.

:func:`build_sim_fleet` builds a fleet file's simulated world (``sim/fleet.py``) and one
:class:`SimVehicle` onto each of its vehicles: everything ``--sim`` flies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import Future
from dataclasses import dataclass, replace

from fleetctl.config import FleetConfig
from fleetctl.config.px4_fence import fences_at_rest
from fleetctl.sim.autopilot import AutopilotRejection
from fleetctl.sim.fleet import SimWorld, build_sim_world
from fleetctl.sim.sensors import SimGnss
from fleetctl.sim.world import GROUND_EPS_M, World
from fleetctl.vehicle import (
    RECENT_TEXTS_S,
    CommandRejected,
    CommandTimeout,
    ConnectError,
    FixType,
    FlightMode,
    GnssStatus,
    Health,
    StatusText,
    Telemetry,
    VehicleStatus,
    Vibration,
)

__all__ = ["SimFleet", "SimVehicle", "build_sim_fleet", "sim_vehicles"]

# a healthy PX4 on the ground: gyro, accelerometer, magnetometer, barometer, GPS present, enabled and healthy
# (SYS_STATUS bits; no RC receiver), low vibration, no clipping
SIM_SENSORS = 0x1 | 0x2 | 0x4 | 0x8 | 0x20
SIM_VIBRATION = Vibration(gyro_coning=0.0, gyro_rad_s=0.002, accel_m_s2=0.2, clipping=(0, 0, 0))


class SimVehicle:
    def __init__(self, vehicle_id: str, world: World, index: int, gnss: SimGnss) -> None:
        self._id = vehicle_id
        self.world = world
        self.index = index
        self.gnss = gnss
        self.connected = False
        self.param_overrides: dict[str, int | float] = {}  # set_param's values, which get_param returns
        self.px4_fence: dict[str, int | float] = {}  # GF_*: what `params apply` would set (build_sim_fleet)
        self._heard: Telemetry | None = None  # the last telemetry that arrived: all a silent link shows

    @property
    def id(self) -> str:
        return self._id

    @property
    def _autopilot(self):  # noqa: ANN202 - SimAutopilot, kept private
        return self.world.autopilots[self.index]

    async def connect(self, timeout_s: float) -> None:
        if not 0 <= self.index < self.world.n_vehicles:
            raise ConnectError(self._id, f"no simulated vehicle #{self.index}")
        self.connected = True

    def telemetry(self) -> Telemetry:
        if self._silent() and self._heard is not None:  # a frozen or lost link (sim/faults.py)
            return self._heard
        self._heard = self._telemetry()
        return self._heard

    def _silent(self) -> bool:
        return self.world.faults.any and self.world.faults.link_silent(self.index, self.world.t_s)

    def _telemetry(self) -> Telemetry:
        lat, lon, alt = self.gnss.fix_floats()
        i, w = self.index, self.world
        vn, ve, vd = w.vel_ned_m_s[i].tolist()
        height_m = -float(w.pos_ned_m[i, 2])
        return Telemetry(
            lat_deg=lat[i],
            lon_deg=lon[i],
            alt_rel_m=alt[i],
            heading_deg=float(w.heading_deg[i]),
            vel_ned_m_s=(vn, ve, vd),
            armed=self._autopilot.armed,
            in_air=not height_m < GROUND_EPS_M,  # World.on_ground, on the same float
            mode=self._autopilot.mode,
            battery_pct=w.battery_pct(i),
            stamp_s=w.t_s if self.connected else -math.inf,
            distance_sensor_m=height_m,
            distance_sensor_stamp_s=w.t_s if self.connected else -math.inf,
            heartbeat_stamp_s=w.t_s if self.connected else -math.inf,
        )

    async def arm(self) -> None:
        self._run(lambda ap: ap.arm(self.world.t_s, self.world.pos_ned_m[self.index]))

    async def disarm(self) -> None:
        self._run(lambda ap: ap.disarm(self.world.t_s, not self.world.on_ground(self.index)))

    async def set_velocity_ned(self, north_m_s: float, east_m_s: float, down_m_s: float, yaw_deg: float) -> None:
        if not self._silent():
            self._autopilot.set_setpoint(self.world.t_s, (north_m_s, east_m_s, down_m_s), yaw_deg)

    async def start_offboard(self) -> None:
        self._run(lambda ap: ap.start_offboard(self.world.t_s))

    async def stop_offboard(self) -> None:
        await self.hold()

    async def hold(self) -> None:
        self._run(lambda ap: ap.hold(self.world.pos_ned_m[self.index]))

    async def land(self) -> None:
        self._run(lambda ap: ap.land(self.world.pos_ned_m[self.index]))

    async def close(self) -> None:
        self.connected = False

    def drain_status_texts(self) -> list[StatusText]:
        """What the autopilot model said since the last call, oldest first, stamped in World time."""
        return [] if self._silent() else self._autopilot.drain_status_texts()

    def status(self) -> VehicleStatus:
        """The simulator is healthy: calibrated and armable, its streams fresh while connected, a
        GNSS fix per ``[sim] gnss`` (RTK fixed, or a 3D fix for "standard"; 18 satellites, as the
        emulator's GPS_RAW_INT says); warnings: the autopilot model's texts not yet drained; sensors and
        vibration: :data:`SIM_SENSORS` (no RC receiver), :data:`SIM_VIBRATION`; no Remote ID."""
        w, ap, up = self.world, self._autopilot, self.connected
        age = 0.0 if up else math.inf
        recent = w.t_s - RECENT_TEXTS_S
        return VehicleStatus(
            telemetry=self.telemetry(),
            link=f"simulated vehicle {self.index}",
            system_id=self.index + 1,
            autopilot="PX4",  # the autopilot model follows PX4's rules (sim/autopilot.py)
            position_age_s=age,
            heartbeat_age_s=age,
            distance_sensor_age_s=age,
            health=Health(True, True, True, True, True, True, armable=True) if up else None,
            gnss=GnssStatus(FixType.RTK_FIXED if w.sim.gnss == "rtk" else FixType.FIX_3D, 18) if up else None,
            waiting_for=() if up else ("connection",),
            warnings=tuple(t for t in ap.status_texts if t.severity.is_warning and t.stamp_s >= recent),
            sensors=(SIM_SENSORS, SIM_SENSORS, SIM_SENSORS) if up else None,
            vibration=SIM_VIBRATION if up else None,
        )

    async def get_param(self, name: str) -> int | float:
        """The PX4 parameters preflight reads, with values the default ``[preflight]`` profile accepts:
        COM_OF_LOSS_T is the autopilot model's own (1 s unless changed: in 0.2-1 s); COM_OBL_RC_ACT
        says what the model does on offboard loss, 5 Hold for its 0-2 (no pilot to hand over to);
        NAV_DLL_ACT 0 Disabled and COM_RC_IN_MODE 4 (no sticks) are not modelled: a simulator has
        no ground-station link to lose and no RC, so these are the stock values fleetctl accepts;
        COM_ARM_ODID 0 (no Remote ID required); PX4's fence (GF_*) as ``params apply`` sets it from
        ``[safety]`` and the start positions (the model does not enforce it). A value
        :meth:`set_param` set is returned as set."""
        values = self._params()
        if name not in values:
            raise CommandRejected(self._id, f"get parameter {name}: DOES_NOT_EXIST (not simulated)")
        return values[name]

    async def set_param(self, name: str, value: int | float) -> None:
        """Kept, for :meth:`get_param`; COM_OF_LOSS_T and COM_OBL_RC_ACT also go to the autopilot model."""
        if name not in self._params() or name == "MAV_SYS_ID":
            raise CommandRejected(self._id, f"set parameter {name}: DOES_NOT_EXIST or read-only (not simulated)")
        ap = self._autopilot
        if name == "COM_OF_LOSS_T":
            ap.params = replace(ap.params, com_of_loss_t_s=float(value))
        elif name == "COM_OBL_RC_ACT":
            ap.params = replace(ap.params, com_obl_rc_act=int(value))
        self.param_overrides[name] = float(value) if name == "COM_OF_LOSS_T" else int(value)

    def _params(self) -> dict[str, int | float]:
        params = self._autopilot.params
        values: dict[str, int | float] = {
            "COM_OF_LOSS_T": params.com_of_loss_t_s,
            "COM_OBL_RC_ACT": 5 if params.com_obl_rc_act <= 2 else params.com_obl_rc_act,
            "NAV_DLL_ACT": 0,
            "COM_RC_IN_MODE": 4,
            "COM_ARM_ODID": 0,
            "MAV_SYS_ID": self.index + 1,
        }
        return values | self.px4_fence | self.param_overrides

    def emergency_halt(self) -> Future[bool]:
        ap, answer = self._autopilot, Future[bool]()
        acted = ap.mode is FlightMode.OFFBOARD and ap.position_valid and not self._silent()
        if acted:
            ap.set_setpoint(self.world.t_s, (0.0, 0.0, 0.0), float(self.world.heading_deg[self.index]))
            ap.hold(self.world.pos_ned_m[self.index])
        answer.set_result(acted)  # the simulated autopilot answers at once
        return answer

    def _run(self, command) -> None:  # noqa: ANN001
        if self._silent():
            raise CommandTimeout(self._id, "no answer: the link is silent")
        try:
            command(self._autopilot)
        except AutopilotRejection as exc:
            raise CommandRejected(self._id, str(exc)) from exc


def sim_vehicles(world: SimWorld, ids: Sequence[str]) -> list[SimVehicle]:
    """One :class:`SimVehicle` onto each vehicle of ``world``, the ``i``-th named ``ids[i]``."""
    if len(ids) != world.world.n_vehicles:
        raise ValueError(f"ids: expected {world.world.n_vehicles}, got {len(ids)}")
    return [SimVehicle(vid, world.world, i, world.gnss) for i, vid in enumerate(ids)]


@dataclass
class SimFleet(SimWorld):
    """A simulated world and the sim backend's vehicles onto it: what ``--sim`` flies."""

    vehicles: list[SimVehicle]


def build_sim_fleet(
    config: FleetConfig, scenario: str, start: str, seed: int, realtime: bool = False
) -> SimFleet:
    """The fleet file's simulated world (:func:`~fleetctl.sim.fleet.build_sim_world`) and its vehicles."""
    sim = build_sim_world(config, scenario, start, seed, realtime=realtime)
    vehicles = sim_vehicles(sim, config.vehicle_ids)
    fences = fences_at_rest(config.safety, config.mission, sim.world.pos_ned_m[:, :2])  # as `params apply` sets
    for v, fence in zip(vehicles, fences, strict=True):
        v.px4_fence = fence.applied()
    return SimFleet(sim.world, sim.frame, sim.gnss, sim.sensors, sim.clock, vehicles)
