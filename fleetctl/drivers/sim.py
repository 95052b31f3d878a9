"""The simulated backend: a :class:`~fleetctl.vehicle.Vehicle` onto one vehicle of a World.

Commands go to the vehicle's PX4-like autopilot model (``sim/autopilot.py``) exactly as a real
backend's go to PX4, and its refusals come back as :class:`CommandRejected`, so the mission loop
cannot tell this backend from a real one.
"""

from __future__ import annotations

import math

from fleetctl.sim.autopilot import AutopilotRejection
from fleetctl.sim.sensors import SimGnss
from fleetctl.sim.world import World
from fleetctl.vehicle import CommandRejected, ConnectError, FlightMode, Telemetry

__all__ = ["SimVehicle"]


class SimVehicle:
    def __init__(self, vehicle_id: str, world: World, index: int, gnss: SimGnss) -> None:
        self._id = vehicle_id
        self.world = world
        self.index = index
        self.gnss = gnss
        self.connected = False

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
        lat, lon, alt = self.gnss.fix()
        i, w = self.index, self.world
        vel = w.vel_ned_m_s[i]
        battery = max(0.0, w.sim.battery_start_pct - w.sim.battery_drain_pct_s * float(w.airborne_s[i]))
        return Telemetry(
            lat_deg=float(lat[i]),
            lon_deg=float(lon[i]),
            alt_rel_m=float(alt[i]),
            heading_deg=float(w.heading_deg[i]),
            vel_ned_m_s=(float(vel[0]), float(vel[1]), float(vel[2])),
            armed=self._autopilot.armed,
            in_air=not w.on_ground(i),
            mode=self._autopilot.mode,
            battery_pct=battery,
            stamp_s=w.t_s if self.connected else -math.inf,
            distance_sensor_m=float(-w.pos_ned_m[i, 2]),
        )

    async def arm(self) -> None:
        self._run(lambda ap: ap.arm(self.world.t_s, self.world.pos_ned_m[self.index]))

    async def disarm(self) -> None:
        self._run(lambda ap: ap.disarm(not self.world.on_ground(self.index)))

    async def set_velocity_ned(self, north_m_s: float, east_m_s: float, down_m_s: float, yaw_deg: float) -> None:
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

    def emergency_halt(self) -> bool:
        ap = self._autopilot
        if ap.mode is not FlightMode.OFFBOARD:
            return False
        ap.set_setpoint(self.world.t_s, (0.0, 0.0, 0.0), float(self.world.heading_deg[self.index]))
        ap.hold(self.world.pos_ned_m[self.index])
        return True

    def _run(self, command) -> None:  # noqa: ANN001
        try:
            command(self._autopilot)
        except AutopilotRejection as exc:
            raise CommandRejected(self._id, str(exc)) from exc
