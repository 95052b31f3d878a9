"""What one vehicle needs of a telemetry radio at the control rate, each way, message by message.

Measured first: through the simulated radio (``fleetctl/sim/radio/traffic.py`` counts every frame
offered), four PX4 v1.15.4 SITL vehicles after ``fleetctl sitl`` trimmed the API link's streams and
fleetctl asked for its rates, hovering at 20 Hz (``python -m bench radio``, then ``python -m
bench.radio_traffic DIR loopback-1``; docs/radio.md "What a vehicle needs of a radio"): 2143 B/s
down and 1862 B/s up per vehicle, 64 and 31 frames a second. The model below lists the same
messages at the same rates, each frame at its largest: 12 bytes of MAVLink 2 framing (a 10-byte
header and the CRC, unsigned) around the whole payload as MAVLink's definitions give it
(:data:`PAYLOAD_B`, pymavlink's ``MAVLink_<name>_message.unpacker.size``, extension fields included).
MAVLink 2 trims a payload's trailing zero bytes, so the link carries up to the model: on SIH 7 %
less down, most of it DISTANCE_SENSOR's extension fields (field of view, orientation, signal
quality: 25 zero bytes in SIH's, filled by a real rangefinder's driver).

Down, what fleetctl asks for (``drivers/mavsdk/link.py`` ``raise_rates``; MAVSDK's
``set_rate_position`` and ``set_rate_velocity_ned`` both set GLOBAL_POSITION_INT,
``set_rate_landed_state`` EXTENDED_SYS_STATE): the position at the loop's rate, PX4's laser at
:func:`fleetctl.telemetry_rates.distance_sensor_hz` when ``laser = "mavlink"``, the rest at 5 or 1
Hz; and what PX4 sends on its own on that link (:data:`PX4_OWN_DOWN`, rates as measured). Up: a
setpoint a tick, and MAVSDK's own resend of it when no new one came within 50 ms
(``offboard_impl.cpp``: each new setpoint reschedules the 20 Hz resend), which a 20 Hz loop's
late ticks let through: 27.7 setpoints a second were measured at 20 Hz, so the model takes
:data:`SETPOINTS_PER_TICK` = 1.4 a tick, at least MAVSDK's 20 a second.

This is the API link as PX4 SITL runs it ("onboard" mode). A radio port (TELEM1) runs PX4's
"normal" mode with a data-rate cap (MAV_0_RATE, 1200 B/s by default), and PX4 slows every stream,
those fleetctl asked for included, to fit its cap (``MavlinkStream::update``: ``interval /=
get_rate_mult()``, PX4 main's src/modules/mavlink/mavlink_stream.cpp): under this demand the
position would come slower than the loop's rate, so such a port wants its rate raised to it.
"""

from __future__ import annotations

from collections.abc import Mapping

from fleetctl.config import FleetConfig
from fleetctl.telemetry_rates import ASKED_DOWN_HZ, MAVSDK_RESEND_HZ, distance_sensor_hz

__all__ = [
    "FRAME_OVERHEAD_B", "PAYLOAD_B", "PX4_OWN_DOWN", "SETPOINTS_PER_TICK", "UNDEFINED_FRAME_B",
    "down_messages", "fleet_vehicle_demand_b_s", "frame_b", "up_messages", "vehicle_demand_b_s",
]

FRAME_OVERHEAD_B = 12  # MAVLink 2: STX, len, incompat, compat, seq, sysid, compid, msgid (3): 10; CRC: 2
# payload bytes by MAVLink's definitions (pymavlink 2.4 dialects/v20/common.py, all.py), extensions included
PAYLOAD_B: Mapping[str, int] = {
    "GLOBAL_POSITION_INT": 28, "DISTANCE_SENSOR": 39, "EXTENDED_SYS_STATE": 2, "BATTERY_STATUS": 54,
    "GPS_RAW_INT": 52, "SYS_STATUS": 43, "TIMESYNC": 16, "OPEN_DRONE_ID_LOCATION": 59, "ESTIMATOR_STATUS": 42,
    "PING": 14, "OPEN_DRONE_ID_SYSTEM": 54, "HOME_POSITION": 60, "VIBRATION": 32, "SCALED_PRESSURE": 16,
    "SYSTEM_TIME": 12, "HEARTBEAT": 9, "MISSION_CURRENT": 6, "CURRENT_MODE": 9,
    "SET_POSITION_TARGET_LOCAL_NED": 53,
}
# PX4 v1.15.4 also sends message ids that pymavlink 2.4's dialects do not define: their frames as measured
UNDEFINED_FRAME_B: Mapping[int, int] = {8: 38, 380: 32, 411: 13}
# what PX4 SITL sends on its API link unasked, after `fleetctl sitl`'s trims (Hz, as measured)
PX4_OWN_DOWN: Mapping[str | int, float] = {
    "SYS_STATUS": 5.0, "TIMESYNC": 10.0, "OPEN_DRONE_ID_LOCATION": 1.0, "ESTIMATOR_STATUS": 1.0, "PING": 2.0,
    "OPEN_DRONE_ID_SYSTEM": 1.0, "HOME_POSITION": 0.5, "VIBRATION": 1.0, "SCALED_PRESSURE": 1.0,
    "SYSTEM_TIME": 1.0, "HEARTBEAT": 1.0, "MISSION_CURRENT": 1.0, "CURRENT_MODE": 0.5,
    8: 1.0, 380: 0.5, 411: 0.33,
}
SETPOINTS_PER_TICK = 1.4  # fleetctl's setpoint and MAVSDK's resend beating a late tick (27.7 a second at 20 Hz)


def frame_b(message: str | int) -> int:
    """A message's largest MAVLink 2 frame, unsigned."""
    if isinstance(message, int):
        return UNDEFINED_FRAME_B[message]
    return FRAME_OVERHEAD_B + PAYLOAD_B[message]


def down_messages(rate_hz: float, distance_sensor_hz: float = 0.0) -> dict[str | int, float]:
    """Message -> Hz that PX4 sends one vehicle's link: fleetctl's asked rates and PX4's own."""
    asked: dict[str | int, float] = {"GLOBAL_POSITION_INT": rate_hz, **ASKED_DOWN_HZ}
    if distance_sensor_hz > 0:
        asked["DISTANCE_SENSOR"] = distance_sensor_hz
    return {**PX4_OWN_DOWN, **asked}


def up_messages(rate_hz: float) -> dict[str | int, float]:
    """Message -> Hz that fleetctl (its MAVSDK) sends one vehicle: setpoints, heartbeat, pings."""
    return {"SET_POSITION_TARGET_LOCAL_NED": SETPOINTS_PER_TICK * max(rate_hz, MAVSDK_RESEND_HZ),
            "HEARTBEAT": 1.0, "PING": 2.0}


def vehicle_demand_b_s(rate_hz: float, distance_sensor_hz: float = 0.0) -> tuple[float, float]:
    """(up, down) bytes a second one vehicle needs at the control rate ``rate_hz``."""
    def total(messages: Mapping[str | int, float]) -> float:
        return sum(hz * frame_b(m) for m, hz in messages.items())

    return total(up_messages(rate_hz)), total(down_messages(rate_hz, distance_sensor_hz))


def fleet_vehicle_demand_b_s(config: FleetConfig) -> tuple[float, float]:
    """(up, down) bytes a second of the fleet file's neediest vehicle: PX4's laser counted when one
    of them reads it (``laser = "mavlink"``)."""
    laser = any(v.laser == "mavlink" for v in config.vehicles)
    return vehicle_demand_b_s(config.mission.rate_hz, distance_sensor_hz(config) if laser else 0.0)
