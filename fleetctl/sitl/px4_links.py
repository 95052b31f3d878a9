"""PX4 SITL's MAVLink links, by the UDP port of each, and what ``fleetctl sitl`` turns off on them.

Instance ``i`` (PX4's ``etc/init.d-posix/px4-rc.mavlink`` and ``../shared/px4-sitl/README.md``): the
API/offboard link listens on ``14580 + i`` and sends to ``127.0.0.1:14540 + i`` (fleetctl's MAVSDK);
the second ground station link listens on ``18570 + i``; three more links nobody uses. PX4's shell
names a link by the port it listens on (``mavlink stop -u <port>``, ``mavlink stream -u <port>``).
"""

from __future__ import annotations

__all__ = ["API_LINK_PORT_BASE", "API_PORT_BASE", "GCS_PORT_BASE", "UNREAD_API_STREAMS", "UNUSED_LINK_PORT_BASES"]

API_PORT_BASE = 14540  # PX4 sends its API link to 127.0.0.1:14540 + i
API_LINK_PORT_BASE = 14580  # ... from 14580 + i, where it listens (px4-rc.mavlink's udp_offboard_port_local)
GCS_PORT_BASE = 18570  # PX4's second ground station link listens on 18570 + i
# The other links px4-rc.mavlink starts, by the UDP port each listens on (base + i): the camera
# payload's, the gimbal's and SIH's display's. Nothing of fleetctl's and no ground station uses
# them; fleetctl sitl stops them once the fleet is up (about 0.02 core per PX4, docs/sitl.md).
UNUSED_LINK_PORT_BASES = (14280, 13030, 19450)
# The API link runs in PX4's "onboard" mode (px4-rc.mavlink: -m onboard): 406 messages a second per
# vehicle (measured with pymavlink on this PX4 v1.15 SITL), and MAVSDK parses every one that comes.
# fleetctl reads none of these (its telemetry: GLOBAL_POSITION_INT, DISTANCE_SENSOR, HEARTBEAT,
# SYS_STATUS, EXTENDED_SYS_STATE, BATTERY_STATUS, GPS_RAW_INT, VIBRATION, STATUSTEXT;
# drivers/mavsdk/link.py). fleetctl sitl turns them off on that link once the fleet is up, by PX4's
# stream names (`mavlink stream -u <port> -s <name> -r 0`); 96 messages a second are left.
UNREAD_API_STREAMS = (
    "ATTITUDE",  # 100 Hz
    "ATTITUDE_QUATERNION",  # 50 Hz
    "HIGHRES_IMU",  # 50 Hz
    "LOCAL_POSITION_NED",  # 30 Hz
    "ODOMETRY",  # 30 Hz, the largest: 7 of the link's 24 kB/s
    "ALTITUDE",  # 10 Hz each from here on
    "ATTITUDE_TARGET",
    "POSITION_TARGET_LOCAL_NED",
    "SERVO_OUTPUT_RAW_0",
    "VFR_HUD",
)
