"""PX4's MAVLink conventions, as the emulator speaks them: custom modes, parameters, stream rates.

Custom modes. PX4 packs its mode into HEARTBEAT.custom_mode as the union ``px4_custom_mode``
(PX4-Autopilot src/modules/commander/px4_custom_mode.h): ``uint16 reserved; uint8 main_mode;
uint8 sub_mode``, so ``custom_mode = main << 16 | sub << 24``. Main modes: MANUAL 1, ALTCTL 2,
POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7, RATTITUDE 8; AUTO sub modes: READY 1,
TAKEOFF 2, LOITER 3 (PX4's "Hold"), MISSION 4, RTL 5, LAND 6. The same numbers are in pymavlink
(``mavutil.PX4_CUSTOM_MAIN_MODE_*``, ``mavutil.px4_map``), which also gives the base-mode flags
that go with each mode; they are taken from there.

Parameters. PX4 sends an INT32 parameter's bits unchanged in PARAM_VALUE's float field
("bytewise" encoding, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE; ArduPilot casts instead),
and MAVSDK decodes it bytewise for any autopilot that is not ArduPilot.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, replace

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from fleetctl.sim.autopilot import AutopilotParams
from fleetctl.vehicle import FlightMode

__all__ = [
    "DEFAULT_RATES_HZ",
    "PARAM_NAMES",
    "custom_mode_of",
    "decode_param",
    "encode_param",
    "flight_mode_of",
    "mode_flags_of",
    "param_type",
    "param_value",
    "set_param",
]

MAIN_MANUAL = mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL
MAIN_ALTCTL = mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL
MAIN_POSCTL = mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL
MAIN_AUTO = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
MAIN_OFFBOARD = mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
MAIN_STABILIZED = mavutil.PX4_CUSTOM_MAIN_MODE_STABILIZED
SUB_TAKEOFF = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_TAKEOFF
SUB_LOITER = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER
SUB_RTL = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_RTL
SUB_LAND = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND

# fleetctl mode -> (pymavlink px4_map name, main mode, sub mode)
_MODES: dict[FlightMode, tuple[str, int, int]] = {
    FlightMode.MANUAL: ("POSCTL", MAIN_POSCTL, 0),  # a pilot on the sticks (RC takeover)
    FlightMode.HOLD: ("LOITER", MAIN_AUTO, SUB_LOITER),
    FlightMode.TAKEOFF: ("TAKEOFF", MAIN_AUTO, SUB_TAKEOFF),
    FlightMode.OFFBOARD: ("OFFBOARD", MAIN_OFFBOARD, 0),
    FlightMode.LAND: ("LAND", MAIN_AUTO, SUB_LAND),
    FlightMode.RETURN: ("RTL", MAIN_AUTO, SUB_RTL),
}


def custom_mode_of(mode: FlightMode) -> int:
    """HEARTBEAT.custom_mode for a mode (px4_custom_mode union, little-endian)."""
    _, main, sub = _MODES.get(mode, _MODES[FlightMode.HOLD])
    return (main << 16) | (sub << 24)


def mode_flags_of(mode: FlightMode, armed: bool) -> int:
    """HEARTBEAT.base_mode: PX4's flags for the mode (pymavlink px4_map), plus armed."""
    name = _MODES.get(mode, _MODES[FlightMode.HOLD])[0]
    flags = mavutil.px4_map[name][0] | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    return flags | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)


def flight_mode_of(main_mode: int, sub_mode: int) -> FlightMode | None:
    """The mode a DO_SET_MODE (param2 main, param3 sub) asks for; None if not emulated."""
    if main_mode == MAIN_OFFBOARD:
        return FlightMode.OFFBOARD
    if main_mode in (MAIN_POSCTL, MAIN_ALTCTL, MAIN_MANUAL, MAIN_STABILIZED):
        return FlightMode.MANUAL
    if main_mode == MAIN_AUTO:
        return {
            SUB_LOITER: FlightMode.HOLD,
            SUB_TAKEOFF: FlightMode.TAKEOFF,
            SUB_LAND: FlightMode.LAND,
            SUB_RTL: FlightMode.RETURN,
        }.get(sub_mode)
    return None


# --- parameters ---------------------------------------------------------------------------

INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True, slots=True)
class _Param:
    type: int
    field: str | None  # the AutopilotParams field it mirrors, if any
    default: float


# PX4 defaults: commander_params.yaml (COM_*), navigator (NAV_DLL_ACT 0 = disabled),
# COM_RC_IN_MODE 3 ("RC or joystick, keep the first"), MIS_TAKEOFF_ALT 2.5 m.
_PARAMS: dict[str, _Param] = {
    "COM_OF_LOSS_T": _Param(REAL32, "com_of_loss_t_s", 1.0),
    "COM_OBL_RC_ACT": _Param(INT32, "com_obl_rc_act", 0),
    "COM_DISARM_PRFLT": _Param(REAL32, "com_disarm_prflt_s", 10.0),
    "MPC_LAND_SPEED": _Param(REAL32, "land_speed_m_s", 0.7),
    "NAV_DLL_ACT": _Param(INT32, None, 0),
    "COM_RC_IN_MODE": _Param(INT32, None, 3),
    "MIS_TAKEOFF_ALT": _Param(REAL32, None, 2.5),
    "MAV_SYS_ID": _Param(INT32, None, 1),
    "COM_ARM_ODID": _Param(INT32, None, 0),  # Remote ID not required (PX4's default)
    # PX4's own fence, off as stock PX4 v1.15 ships it (geofence_params.c; PX4 SITL's parameters.json):
    # distances 0 (disabled), GF_ACTION 2 Hold. `fleetctl params apply` sets them from [safety].
    "GF_MAX_HOR_DIST": _Param(REAL32, None, 0.0),
    "GF_MAX_VER_DIST": _Param(REAL32, None, 0.0),
    "GF_ACTION": _Param(INT32, None, 2),
}
PARAM_NAMES: tuple[str, ...] = tuple(_PARAMS)


def param_type(name: str) -> int:
    return _PARAMS[name].type


def param_value(name: str, params: AutopilotParams, extra: dict[str, float]) -> float:
    """The current value of a parameter (from the autopilot model or the vehicle's extras)."""
    p = _PARAMS[name]
    if p.field is not None:
        return float(getattr(params, p.field))
    return float(extra.get(name, p.default))


def set_param(
    name: str, value: float, params: AutopilotParams, extra: dict[str, float]
) -> AutopilotParams:
    """Apply a PARAM_SET; returns the autopilot parameters to use from now on."""
    p = _PARAMS[name]
    if p.type == INT32:
        value = float(int(value))
    if p.field is None:
        extra[name] = value
        return params
    current = getattr(params, p.field)
    return replace(params, **{p.field: type(current)(value)})


def encode_param(value: float, ptype: int) -> float:
    """PARAM_VALUE.param_value on the wire: INT32 bytewise in the float (PX4), REAL32 as is."""
    if ptype == INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode_param(wire: float, ptype: int) -> float:
    """PARAM_SET.param_value from the wire, the inverse of :func:`encode_param`."""
    if ptype == INT32:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    return float(wire)


# --- stream rates -------------------------------------------------------------------------

# Default rates until SET_MESSAGE_INTERVAL changes them: roughly PX4's "normal" link profile
# (src/modules/mavlink/mavlink_main.cpp, configure_streams_to_default); DISTANCE_SENSOR at
# 0.5 Hz as on a normal telemetry link (SENSORS.md).
DEFAULT_RATES_HZ: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR: 0.5,
}
