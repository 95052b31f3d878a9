"""The rates fleetctl asks PX4 for its telemetry at: the driver asks for them (``drivers/mavsdk/``),
the radio budget counts them (``preflight/radio_demand.py``), so the two cannot drift apart.

The position (GLOBAL_POSITION_INT; MAVSDK's position and velocity rates both set it) comes at
``[mission] rate_hz``, the laws' rate, no faster: every message is a callback into Python. PX4's
laser (``laser = "mavlink"``) below the loop's rate: between readings the mission carries its
height by the position's climb (flight/inputs.py), and fewer callbacks a second per vehicle save
CPU (15 fewer: about 1 ms/s, docs/mavsdk-fleet.md). At least 5 Hz, and five readings within
``[safety] sensor_timeout_s`` (10 Hz at its 0.5 s), never above the loop's rate: with 2.5, two
readings lost in a row made the laser stale, which a link losing 5 % of its datagrams did to one
of four vehicles in a 2 s preflight about once in three (docs/radio.md).
"""

from __future__ import annotations

from collections.abc import Mapping

from fleetctl.config import FleetConfig

__all__ = [
    "ASKED_DOWN_HZ", "DISTANCE_SENSOR_HZ", "LANDED_STATE_HZ", "BATTERY_HZ", "GPS_INFO_HZ", "MAVSDK_RESEND_HZ",
    "READINGS_PER_TIMEOUT", "distance_sensor_hz",
]

DISTANCE_SENSOR_HZ = 5.0
READINGS_PER_TIMEOUT = 5.0
LANDED_STATE_HZ = 5.0  # MAVSDK set_rate_landed_state: EXTENDED_SYS_STATE
BATTERY_HZ = 1.0  # set_rate_battery: BATTERY_STATUS
GPS_INFO_HZ = 1.0  # set_rate_gps_info: GPS_RAW_INT
MAVSDK_RESEND_HZ = 20.0  # MAVSDK resends the last setpoint at 20 Hz by itself (offboard_impl.cpp)
# the asked messages besides the position and the laser, by MAVLink name
ASKED_DOWN_HZ: Mapping[str, float] = {
    "EXTENDED_SYS_STATE": LANDED_STATE_HZ, "BATTERY_STATUS": BATTERY_HZ, "GPS_RAW_INT": GPS_INFO_HZ,
}


def distance_sensor_hz(config: FleetConfig) -> float:
    """The rate fleetctl asks PX4 for DISTANCE_SENSOR at."""
    return min(config.mission.rate_hz, max(DISTANCE_SENSOR_HZ, READINGS_PER_TIMEOUT / config.safety.sensor_timeout_s))
