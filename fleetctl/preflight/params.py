"""The PX4 parameters preflight reads, and what their values mean.

From PX4 commander_params.yaml and navigator_params.c (SENSORS.md "PX4 offboard"):

- ``COM_OF_LOSS_T`` (s): offboard setpoints missing this long = offboard lost (default 1.0).
- ``COM_OBL_RC_ACT``: what PX4 does then: 0 Position (default), 1 Altitude, 2 Stabilized,
  3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm. A fleet flown without RC should use 4 or 5.
- ``NAV_DLL_ACT``: on ground-station data-link loss: 0 Disabled (default), 1 Hold, 2 Return,
  3 Land, 5 Terminate, 6 Lockdown. In offboard, a lost link also stops the setpoints, so
  ``COM_OBL_RC_ACT`` covers the flight itself; 0 is accepted by default.
- ``COM_RC_IN_MODE``: 0 RC only, 1 Joystick only (MAVLink; a safety pilot's RC is ignored),
  2 RC and Joystick with fallback, 3 RC or Joystick, keep the first (default), 4 stick input disabled.

The accepted values are the fleet file's ``[preflight]`` profile (``config/preflight.py``).
"""

from __future__ import annotations

from fleetctl.vehicle import FixType

__all__ = ["MIN_FIX", "PARAMS", "VALUE_NAMES"]

PARAMS = ("COM_OF_LOSS_T", "COM_OBL_RC_ACT", "NAV_DLL_ACT", "COM_RC_IN_MODE")
VALUE_NAMES: dict[str, dict[int, str]] = {  # the enumerated parameters: value -> meaning
    "COM_OBL_RC_ACT": {
        0: "Position",
        1: "Altitude",
        2: "Stabilized",
        3: "Return",
        4: "Land",
        5: "Hold",
        6: "Terminate",
        7: "Disarm",
    },
    "NAV_DLL_ACT": {0: "Disabled", 1: "Hold", 2: "Return", 3: "Land", 5: "Terminate", 6: "Lockdown"},
    "COM_RC_IN_MODE": {
        0: "RC only",
        1: "Joystick only",
        2: "RC and Joystick with fallback",
        3: "RC or Joystick, keep first",
        4: "stick input disabled",
    },
}
# [preflight] min_fix -> the fix it asks for at least
MIN_FIX = {"3d": FixType.FIX_3D, "dgps": FixType.DGPS, "rtk_float": FixType.RTK_FLOAT, "rtk_fixed": FixType.RTK_FIXED}
