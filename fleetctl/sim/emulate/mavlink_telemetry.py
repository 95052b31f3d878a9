"""The telemetry messages of one emulated PX4 vehicle, built from the World's state.

Units on the wire (MAVLink common.xml): GLOBAL_POSITION_INT lat/lon in 1e-7 deg, alt (AMSL)
and relative_alt (above home) in mm, vx/vy/vz in cm/s, hdg in cdeg (UINT16_MAX = unknown);
ATTITUDE in rad; HOME_POSITION like GLOBAL_POSITION_INT plus local x/y/z; BATTERY_STATUS cell
voltages in mV (UINT16_MAX = no cell), remaining in %; DISTANCE_SENSOR in cm.
Positions come from the simulated GNSS (its noise is what PX4's estimator would show);
velocities, heading and height above ground are the World's truth.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from fleetctl.sim.emulate import px4_link
from fleetctl.sim.sensors import EVO_MAX_M, EVO_MIN_M, SimGnss
from fleetctl.vehicle import FlightMode

if TYPE_CHECKING:
    from fleetctl.sim.emulate.mavlink_vehicle import MavlinkVehicle

__all__ = ["TelemetryBuilder"]

UINT16_MAX = 65535
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
)
GPS = mavlink.MAV_SYS_STATUS_SENSOR_GPS
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
CELLS = 4
CELL_EMPTY_V, CELL_FULL_V = 3.5, 4.2
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
PX4_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # v1.15.0 release (major.minor.patch.type)


class TelemetryBuilder:
    """Builds each telemetry message of one vehicle on demand; ``None`` when PX4 would not send it."""

    def __init__(self, vehicle: MavlinkVehicle, gnss: SimGnss) -> None:
        self.v = vehicle
        self.gnss = gnss
        self._builders = {
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR: self.distance_sensor,
            mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
        }

    @property
    def known(self) -> frozenset[int]:
        return frozenset(self._builders)

    def build(self, message_id: int, t_s: float) -> mavlink.MAVLink_message | None:
        builder = self._builders.get(message_id)
        return None if builder is None else builder(t_s)

    # --- shared state ---------------------------------------------------------------------

    def _fix(self) -> tuple[float, float, float]:
        lat, lon, alt = self.gnss.fix()
        i = self.v.index
        return float(lat[i]), float(lon[i]), float(alt[i])

    def battery_pct(self) -> float:
        fixed = self.v.faults.battery_pct
        if fixed is not None:
            return fixed
        w = self.v.world  # the same battery model as the sim backend (drivers/sim.py)
        return max(0.0, w.sim.battery_start_pct - w.sim.battery_drain_pct_s * float(w.airborne_s[self.v.index]))

    def _home_alt_m(self) -> float:
        return float(-self.v.home_ned_m()[2])

    # --- messages ------------------------------------------------------------------------

    def heartbeat(self, t_s: float) -> mavlink.MAVLink_message:
        ap = self.v.autopilot
        state = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR,
            mavlink.MAV_AUTOPILOT_PX4,
            px4_link.mode_flags_of(ap.mode, ap.armed),
            px4_link.custom_mode_of(ap.mode),
            state,
            3,
        )

    def sys_status(self, t_s: float) -> mavlink.MAVLink_message:
        ok = self.v.settled(t_s)
        present = SENSORS | GPS | PREARM
        health = SENSORS | ((GPS | PREARM) if ok else 0)
        pct = self.battery_pct()
        return mavlink.MAVLink_sys_status_message(
            present, present, health, 200, round(self._voltage_v(pct) * 1000), -1, round(pct),
            0, 0, 0, 0, 0, 0,
        )

    def extended_sys_state(self, t_s: float) -> mavlink.MAVLink_message:
        v = self.v
        ap = v.autopilot
        if v.world.on_ground(v.index):
            state = mavlink.MAV_LANDED_STATE_ON_GROUND
        elif ap.mode is FlightMode.LAND:
            state = mavlink.MAV_LANDED_STATE_LANDING
        elif ap.mode is FlightMode.TAKEOFF:
            state = mavlink.MAV_LANDED_STATE_TAKEOFF
        else:
            state = mavlink.MAV_LANDED_STATE_IN_AIR
        return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, state)

    def global_position_int(self, t_s: float) -> mavlink.MAVLink_message | None:
        if not self.v.settled(t_s):
            return None  # PX4 publishes a global position only once its estimator has one
        lat, lon, alt = self._fix()
        w, i = self.v.world, self.v.index
        vel = w.vel_ned_m_s[i]
        return mavlink.MAVLink_global_position_int_message(
            round(t_s * 1000),
            round(lat * 1e7),
            round(lon * 1e7),
            round((w.sim.origin_alt_m + alt) * 1000),
            round((alt - self._home_alt_m()) * 1000),
            round(vel[0] * 100),
            round(vel[1] * 100),
            round(vel[2] * 100),
            round(float(w.heading_deg[i]) * 100) % 36000,
        )

    def local_position_ned(self, t_s: float) -> mavlink.MAVLink_message:
        w, i = self.v.world, self.v.index
        p = w.pos_ned_m[i] - self.v.origin_ned_m  # PX4's local frame starts where it booted
        vel = w.vel_ned_m_s[i]
        return mavlink.MAVLink_local_position_ned_message(
            round(t_s * 1000), *(float(x) for x in p), *(float(x) for x in vel)
        )

    def attitude(self, t_s: float) -> mavlink.MAVLink_message:
        yaw = math.radians(float(self.v.world.heading_deg[self.v.index]))
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))  # (-pi, pi] as PX4 sends it
        return mavlink.MAVLink_attitude_message(round(t_s * 1000), 0.0, 0.0, yaw, 0.0, 0.0, 0.0)

    def gps_raw_int(self, t_s: float) -> mavlink.MAVLink_message:
        lat, lon, alt = self._fix()
        w, i = self.v.world, self.v.index
        vel = w.vel_ned_m_s[i]
        rtk = w.sim.gnss == "rtk"
        fix = mavlink.GPS_FIX_TYPE_RTK_FIXED if rtk else mavlink.GPS_FIX_TYPE_3D_FIX
        speed = float(np.hypot(vel[0], vel[1]))
        cog = (math.degrees(math.atan2(vel[1], vel[0])) % 360.0) if speed > 0.1 else 0.0
        return mavlink.MAVLink_gps_raw_int_message(
            round(t_s * 1e6), fix, round(lat * 1e7), round(lon * 1e7),
            round((w.sim.origin_alt_m + alt) * 1000), 70 if rtk else 120, 100 if rtk else 180,
            round(speed * 100), round(cog * 100) % 36000, 18,
        )

    def battery_status(self, t_s: float) -> mavlink.MAVLink_message:
        pct = self.battery_pct()
        cell_mv = round(self._voltage_v(pct) / CELLS * 1000)
        cells = [cell_mv] * CELLS + [UINT16_MAX] * (10 - CELLS)
        return mavlink.MAVLink_battery_status_message(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 2500,
            cells, -1, -1, -1, round(pct),
        )

    def home_position(self, t_s: float) -> mavlink.MAVLink_message | None:
        if not self.v.settled(t_s):
            return None  # PX4 sets home once it has a global position
        frame = self.gnss.frame
        home = self.v.home_ned_m()
        lat, lon, h = frame.to_geodetic(home[0], home[1], home[2])
        local = home - self.v.origin_ned_m
        return mavlink.MAVLink_home_position_message(
            round(float(lat) * 1e7), round(float(lon) * 1e7), round(float(h) * 1000),
            float(local[0]), float(local[1]), float(local[2]), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
        )

    def distance_sensor(self, t_s: float) -> mavlink.MAVLink_message:
        w, i = self.v.world, self.v.index
        height_m = float(-w.pos_ned_m[i, 2])
        return mavlink.MAVLink_distance_sensor_message(
            round(t_s * 1000), round(EVO_MIN_M * 100), round(EVO_MAX_M * 100),
            round(min(max(height_m, 0.0), EVO_MAX_M) * 100), mavlink.MAV_DISTANCE_SENSOR_LASER, 0,
            mavlink.MAV_SENSOR_ROTATION_PITCH_270, 0,
        )

    def autopilot_version(self, t_s: float) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, PX4_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.v.sys_id,
        )

    @staticmethod
    def _voltage_v(pct: float) -> float:
        return CELLS * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * pct / 100.0)
