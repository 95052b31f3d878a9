"""The telemetry messages of one emulated PX4 vehicle, built from the World's state.

Units on the wire (MAVLink common.xml): GLOBAL_POSITION_INT lat/lon in 1e-7 deg, alt (AMSL)
and relative_alt (above home) in mm, vx/vy/vz in cm/s, hdg in cdeg (UINT16_MAX = unknown);
ATTITUDE in rad; HOME_POSITION like GLOBAL_POSITION_INT plus local x/y/z; BATTERY_STATUS cell
voltages in mV (UINT16_MAX = no cell), remaining in %; DISTANCE_SENSOR in cm.
Positions come from the simulated GNSS (its noise is what PX4's estimator would show);
velocities, heading and height above ground are the World's truth.

VIBRATION as PX4 fills it (mavlink/streams/VIBRATION.hpp): x the gyro coning metric, y the gyro's
and z the accelerometer's high-frequency vibration, clipping counts per accelerometer: a vehicle
at rest, low and constant (PX4 SITL SIH, on the ground, measured: 5e-9, 0.09 rad/s, 1.4 m/s^2).

Which message goes out when is the :class:`StreamSchedule`: PX4's default rates (:data:`RATES_HZ`:
``px4_link.DEFAULT_RATES_HZ`` and VIBRATION at 0.5 Hz, as PX4's onboard link sends it) until
MAV_CMD_SET_MESSAGE_INTERVAL changes one.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from fleetctl.sim.emulate import px4_link
from fleetctl.sim.emulate.px4_state import Px4State
from fleetctl.sim.sensors import EVO_MAX_M, EVO_MIN_M
from fleetctl.vehicle import FlightMode

__all__ = ["RATES_HZ", "VIBRATION", "StreamSchedule", "TelemetryBuilder"]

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
VIBRATION = (1e-6, 0.003, 0.2)  # vibration_x, _y, _z; clipping stays 0
RATES_HZ = {**px4_link.DEFAULT_RATES_HZ, mavlink.MAVLINK_MSG_ID_VIBRATION: 0.5}


class TelemetryBuilder:
    """Builds each telemetry message of one vehicle on demand; ``None`` when PX4 would not send it."""

    def __init__(self, state: Px4State) -> None:
        self.px4 = state
        self.gnss = state.gnss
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
            mavlink.MAVLINK_MSG_ID_VIBRATION: self.vibration,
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
        i = self.px4.index
        return float(lat[i]), float(lon[i]), float(alt[i])

    def _home_alt_m(self) -> float:
        return float(-self.px4.home_ned_m()[2])

    # --- messages ------------------------------------------------------------------------

    def heartbeat(self, t_s: float) -> mavlink.MAVLink_message:
        ap = self.px4.autopilot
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
        ok = self.px4.settled(t_s)
        present = SENSORS | GPS | PREARM
        health = SENSORS | ((GPS | PREARM) if ok else 0)
        pct = self.px4.battery_pct()
        return mavlink.MAVLink_sys_status_message(
            present, present, health, 200, round(self._voltage_v(pct) * 1000), -1, round(pct),
            0, 0, 0, 0, 0, 0,
        )

    def extended_sys_state(self, t_s: float) -> mavlink.MAVLink_message:
        v = self.px4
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
        if not self.px4.has_position(t_s):
            return None  # PX4 publishes a global position only once its estimator has one
        lat, lon, alt = self._fix()
        if not math.isfinite(lat):
            return None  # GNSS lost (sim/faults.py): no global position, heartbeats go on
        w, i = self.px4.world, self.px4.index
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
        w, i = self.px4.world, self.px4.index
        p = w.pos_ned_m[i] - self.px4.origin_ned_m  # PX4's local frame starts where it booted
        vel = w.vel_ned_m_s[i]
        return mavlink.MAVLink_local_position_ned_message(
            round(t_s * 1000), *(float(x) for x in p), *(float(x) for x in vel)
        )

    def attitude(self, t_s: float) -> mavlink.MAVLink_message:
        yaw = math.radians(float(self.px4.world.heading_deg[self.px4.index]))
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))  # (-pi, pi] as PX4 sends it
        return mavlink.MAVLink_attitude_message(round(t_s * 1000), 0.0, 0.0, yaw, 0.0, 0.0, 0.0)

    def gps_raw_int(self, t_s: float) -> mavlink.MAVLink_message:
        lat, lon, alt = self._fix()
        w, i = self.px4.world, self.px4.index
        vel = w.vel_ned_m_s[i]
        rtk = w.sim.gnss == "rtk"
        fix = mavlink.GPS_FIX_TYPE_RTK_FIXED if rtk else mavlink.GPS_FIX_TYPE_3D_FIX
        if not math.isfinite(lat):  # GNSS lost (sim/faults.py)
            fix, lat, lon, alt = mavlink.GPS_FIX_TYPE_NO_FIX, 0.0, 0.0, 0.0
        speed = float(np.hypot(vel[0], vel[1]))
        cog = (math.degrees(math.atan2(vel[1], vel[0])) % 360.0) if speed > 0.1 else 0.0
        return mavlink.MAVLink_gps_raw_int_message(
            round(t_s * 1e6), fix, round(lat * 1e7), round(lon * 1e7),
            round((w.sim.origin_alt_m + alt) * 1000), 70 if rtk else 120, 100 if rtk else 180,
            round(speed * 100), round(cog * 100) % 36000, 18,
        )

    def battery_status(self, t_s: float) -> mavlink.MAVLink_message:
        pct = self.px4.battery_pct()
        cell_mv = round(self._voltage_v(pct) / CELLS * 1000)
        cells = [cell_mv] * CELLS + [UINT16_MAX] * (10 - CELLS)
        return mavlink.MAVLink_battery_status_message(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 2500,
            cells, -1, -1, -1, round(pct),
        )

    def home_position(self, t_s: float) -> mavlink.MAVLink_message | None:
        if not self.px4.has_position(t_s):
            return None  # PX4 sets home once it has a global position
        frame = self.gnss.frame
        home = self.px4.home_ned_m()
        lat, lon, h = frame.to_geodetic(home[0], home[1], home[2])
        local = home - self.px4.origin_ned_m
        return mavlink.MAVLink_home_position_message(
            round(float(lat) * 1e7), round(float(lon) * 1e7), round(float(h) * 1000),
            float(local[0]), float(local[1]), float(local[2]), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
        )

    def distance_sensor(self, t_s: float) -> mavlink.MAVLink_message | None:
        if t_s >= self.px4.faults.laser_lost_at_s:
            return None
        w, i = self.px4.world, self.px4.index
        height_m = float(-w.pos_ned_m[i, 2])
        if w.faults.any:  # a stuck, offset, noisy or silent laser (sim/faults.py)
            height_m, silent = w.faults.laser(i, w.t_s, height_m)
            if silent or not math.isfinite(height_m):
                return None
        return mavlink.MAVLink_distance_sensor_message(
            round(t_s * 1000), round(EVO_MIN_M * 100), round(EVO_MAX_M * 100),
            round(min(max(height_m, 0.0), EVO_MAX_M) * 100), mavlink.MAV_DISTANCE_SENSOR_LASER, 0,
            mavlink.MAV_SENSOR_ROTATION_PITCH_270, 0,
        )

    def autopilot_version(self, t_s: float) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, PX4_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.px4.sys_id,
        )

    def vibration(self, t_s: float) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_vibration_message(round(t_s * 1e6), *VIBRATION, 0, 0, 0)

    @staticmethod
    def _voltage_v(pct: float) -> float:
        return CELLS * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * pct / 100.0)


class StreamSchedule:
    """When each telemetry stream is next due; intervals in seconds, ``inf`` = stopped."""

    def __init__(self) -> None:
        self.interval_s = {mid: 1.0 / hz for mid, hz in RATES_HZ.items()}
        self.next_s = dict.fromkeys(self.interval_s, 0.0)

    def due(self, t_s: float) -> list[int]:
        """The streams due at ``t_s``, each then scheduled one interval on (never behind ``t_s``)."""
        due = [mid for mid in self.interval_s if t_s >= self.next_s[mid]]
        for mid in due:
            self.next_s[mid] = max(self.next_s[mid] + self.interval_s[mid], t_s)
        return due

    def next_due_s(self) -> float:
        return min(self.next_s.values(), default=math.inf)

    def interval_us(self, mid: int) -> int:
        """MESSAGE_INTERVAL.interval_us: -1 stopped, 0 not a stream of this vehicle."""
        if mid not in self.interval_s:
            return 0
        interval = self.interval_s[mid]
        return round(interval * 1e6) if math.isfinite(interval) else -1

    def set_interval(self, mid: int, interval_us: float, t_s: float) -> bool:
        """Apply MAV_CMD_SET_MESSAGE_INTERVAL; False for a message that is not streamed."""
        if mid not in self.interval_s:
            return False
        if interval_us < 0:  # -1: stop the stream (common.xml MAV_CMD_SET_MESSAGE_INTERVAL)
            self.interval_s[mid] = math.inf
        elif interval_us == 0:  # 0: back to the default rate
            self.interval_s[mid] = 1.0 / RATES_HZ[mid]
        else:
            self.interval_s[mid] = interval_us * 1e-6
        self.next_s[mid] = t_s if math.isfinite(self.interval_s[mid]) else math.inf
        return True
