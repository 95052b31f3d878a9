"""The PX4 parameters preflight reads, what their values mean, and what the profile expects of them.

From PX4 commander_params.yaml and navigator_params.c (SENSORS.md "PX4 offboard"):

- ``COM_OF_LOSS_T`` (s): offboard setpoints missing this long = offboard lost (default 1.0).
- ``COM_OBL_RC_ACT``: what PX4 does then: 0 Position (default), 1 Altitude, 2 Stabilized,
  3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm. 0-2 hand the vehicle to a pilot's sticks
  (failsafe.cpp ``fromOffboardLossActParam``: FallbackPosCtrl / AltCtrl / Stab): with no pilot,
  PX4 v1.15 descends without position control (measured on PX4 SITL). A fleet flown without RC uses 4 or 5.
- ``NAV_DLL_ACT``: on ground-station data-link loss: 0 Disabled (default), 1 Hold, 2 Return,
  3 Land, 5 Terminate, 6 Lockdown. In offboard, a lost link also stops the setpoints, so
  ``COM_OBL_RC_ACT`` covers the flight itself; 0 is accepted by default.
- ``COM_RC_IN_MODE``: 0 RC only, 1 Joystick only (MAVLink; an RC radio is ignored: PX4 SITL's
  own setting), 2 RC and Joystick with fallback, 3 RC or Joystick, keep the first (default),
  4 stick input disabled.
- ``COM_ARM_ODID`` (read, never set): Remote ID. 0 Disabled (default), 1 Warning only, 2 and up
  deny arming without a working Open Drone ID system (v1.15: 2 "Enforce"; later PX4 adds 3-5,
  in-flight failsafes that also deny arming: commander_params.yaml, openDroneIDCheck.cpp).

PX4's own fence (``FENCE_PARAMS``; geofence_params.c): ``GF_MAX_HOR_DIST`` (m from home, 0 off),
``GF_MAX_VER_DIST`` (m above home, 0 off), ``GF_ACTION`` (0 None, 1 Warning, 2 Hold (default),
3 Return, 4 Terminate, 5 Land). What they should be comes from ``[safety]``
(``config/px4_fence.py``), not from the ``[preflight]`` profile; ``fence_checks.py`` judges them.

The accepted values are the fleet file's ``[preflight]`` profile (``config/preflight.py``);
:func:`expected` is what ``fleetctl params apply`` sets, so that the checks pass afterwards.
"""

from __future__ import annotations

from fleetctl.config import PreflightConfig
from fleetctl.vehicle import FixType

__all__ = [
    "FENCE_PARAMS", "MIN_FIX", "PARAMS", "PILOT_MODES", "READ_ONLY", "VALUE_NAMES", "accepted", "expected", "profiled",
]

PARAMS = ("COM_OF_LOSS_T", "COM_OBL_RC_ACT", "NAV_DLL_ACT", "COM_RC_IN_MODE")  # the profile: checked and set
FENCE_PARAMS = ("GF_MAX_HOR_DIST", "GF_MAX_VER_DIST", "GF_ACTION")  # PX4's fence: from [safety], checked and set
READ_ONLY = ("COM_ARM_ODID",)  # read for a check, never set (not every PX4 has it)
PILOT_MODES = (0, 1, 2)  # COM_OBL_RC_ACT values that need a pilot on the sticks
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
    "GF_ACTION": {0: "None", 1: "Warning", 2: "Hold", 3: "Return", 4: "Terminate", 5: "Land"},
    "COM_ARM_ODID": {0: "Disabled", 1: "Warning only", 2: "Required", 3: "Required, Return", 4: "Required, Land",
                     5: "Required, Terminate"},
}
# [preflight] min_fix -> the fix it asks for at least
MIN_FIX = {"3d": FixType.FIX_3D, "dgps": FixType.DGPS, "rtk_float": FixType.RTK_FLOAT, "rtk_fixed": FixType.RTK_FIXED}


def profiled(pf: PreflightConfig) -> tuple[str, ...]:
    """The parameters of :data:`PARAMS` the profile checks (an empty list leaves one unchecked)."""
    return tuple(name for name in PARAMS if name not in VALUE_NAMES or getattr(pf, name.lower()))


def accepted(name: str, value: float, pf: PreflightConfig) -> bool:
    """Whether the profile accepts ``value`` for ``name`` (COM_OF_LOSS_T: in its range; else: in its list)."""
    if name == "COM_OF_LOSS_T":
        return pf.com_of_loss_t_min_s <= value <= pf.com_of_loss_t_max_s
    return int(value) == value and int(value) in getattr(pf, name.lower())


def expected(name: str, value: float, pf: PreflightConfig) -> int | float:
    """What ``params apply`` sets: ``value`` itself when accepted; else COM_OF_LOSS_T clamped into its
    range, an enumerated parameter the first value of its list."""
    if accepted(name, value, pf):
        return value
    if name == "COM_OF_LOSS_T":
        return min(max(value, pf.com_of_loss_t_min_s), pf.com_of_loss_t_max_s)
    allowed: tuple[int, ...] = getattr(pf, name.lower())
    return allowed[0]
