"""The ``[preflight]`` section of the fleet file: how long preflight listens, and the PX4 profile.

This module imports nothing from fleetctl, so ``config.py`` can import :class:`PreflightConfig`
into its ``SECTIONS`` without an import cycle. Field metadata follows ``config.py``'s ``_opt``
(``check``: (predicate, what is expected), ``choices``), so its validator checks these keys too.

PX4 parameter meanings (PX4 commander_params.yaml, navigator_params.c; SENSORS.md "PX4 offboard"):

- ``COM_OF_LOSS_T`` (s): offboard setpoints missing this long = offboard lost (default 1.0).
- ``COM_OBL_RC_ACT``: what PX4 does then: 0 Position (default), 1 Altitude, 2 Stabilized,
  3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm. A fleet flown without RC should use 4 or 5.
- ``NAV_DLL_ACT``: on ground-station data-link loss: 0 Disabled (default), 1 Hold, 2 Return,
  3 Land, 5 Terminate, 6 Lockdown. In offboard, a lost link also stops the setpoints, so
  ``COM_OBL_RC_ACT`` covers the flight itself; 0 is accepted by default.
- ``COM_RC_IN_MODE``: 0 RC only, 1 Joystick only (MAVLink; a safety pilot's RC is ignored),
  2 RC and Joystick with fallback, 3 RC or Joystick, keep the first (default), 4 stick input disabled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "COM_OBL_RC_ACT_NAMES",
    "COM_RC_IN_MODE_NAMES",
    "FIX_NAMES",
    "NAV_DLL_ACT_NAMES",
    "PreflightConfig",
]

COM_OBL_RC_ACT_NAMES = {
    0: "Position",
    1: "Altitude",
    2: "Stabilized",
    3: "Return",
    4: "Land",
    5: "Hold",
    6: "Terminate",
    7: "Disarm",
}
NAV_DLL_ACT_NAMES = {0: "Disabled", 1: "Hold", 2: "Return", 3: "Land", 5: "Terminate", 6: "Lockdown"}
COM_RC_IN_MODE_NAMES = {
    0: "RC only",
    1: "Joystick only",
    2: "RC and Joystick with fallback",
    3: "RC or Joystick, keep first",
    4: "stick input disabled",
}
# MAVLink GPS_FIX_TYPE (mavsdk FixType uses the same numbers)
FIX_NAMES = {0: "no GPS", 1: "no fix", 2: "2D fix", 3: "3D fix", 4: "DGPS", 5: "RTK float", 6: "RTK fixed"}
_FIX_CHOICES = ("3d", "dgps", "rtk_float", "rtk_fixed")
FIX_OF_CHOICE = {"3d": 3, "dgps": 4, "rtk_float": 5, "rtk_fixed": 6}

_Check = tuple[Callable[[Any], bool], str]
_POSITIVE: _Check = (lambda v: v > 0, "a number > 0")
_NON_NEGATIVE: _Check = (lambda v: v >= 0, "a number >= 0")


def _ints_in(names: dict[int, str]) -> _Check:
    known = ", ".join(f"{k} {v}" for k, v in names.items())
    return (lambda v: all(x in names for x in v), f"a list of values among {known}")


def _opt(default: Any, check: _Check | None = None, choices: tuple[str, ...] = ()) -> Any:
    return field(default=default, metadata={"check": check, "choices": choices})


@dataclass(frozen=True, slots=True)
class PreflightConfig:
    """``[preflight]``. An empty list for a parameter means "not checked"."""

    listen_s: float = _opt(2.0, _POSITIVE)  # listen this long before judging (twice, while a vehicle settles)
    heartbeat_timeout_s: float = _opt(3.0, _POSITIVE)  # older: fail (MAVSDK drops the link at 3 s); half: warn
    min_fix: str = _opt("3d", choices=_FIX_CHOICES)  # below: fail; from it up to RTK fixed: warn
    min_satellites: int = _opt(6, (lambda v: v >= 0, "an integer >= 0"))  # PX4's EKF2_REQ_NSATS default
    battery_margin_pct: float = _opt(10.0, _NON_NEGATIVE)  # within this above [safety] min_battery_pct: warn
    com_of_loss_t_min_s: float = _opt(0.2, _NON_NEGATIVE)  # COM_OF_LOSS_T accepted range, seconds
    com_of_loss_t_max_s: float = _opt(1.0, _POSITIVE)
    com_obl_rc_act: tuple[int, ...] = _opt((4, 5), _ints_in(COM_OBL_RC_ACT_NAMES))  # 0 (PX4 default): warn
    nav_dll_act: tuple[int, ...] = _opt((0, 1, 3), _ints_in(NAV_DLL_ACT_NAMES))
    com_rc_in_mode: tuple[int, ...] = _opt((0, 2, 3, 4), _ints_in(COM_RC_IN_MODE_NAMES))
    laser_min_rate_hz: float = _opt(10.0, _POSITIVE)  # serial lasers: slower is a fail
    laser_ground_max_m: float = _opt(1.0, _POSITIVE)  # on the ground a laser reads "too close" or at most this
    uwb_min_rate_hz: float = _opt(10.0, _POSITIVE)  # UWB modules: NodeFrames per second
    uwb_symmetry_m: float = _opt(0.3, _POSITIVE)  # i->j and j->i ranges (medians) may differ by this much

    @property
    def min_fix_type(self) -> int:
        return FIX_OF_CHOICE[self.min_fix]
