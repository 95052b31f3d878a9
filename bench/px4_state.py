"""PX4's own account of one SITL instance, as its ``px4-listener`` client prints it (moved here from
tests/px4/px4_support.py so that the PX4 tests and ``python -m bench chaos --backend px4`` read
PX4 the same way).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["NAV_LAND", "NAV_LOITER", "NAV_NAMES", "NAV_OFFBOARD", "NAV_POSCTL", "Px4State", "listener_fields"]

NAV_POSCTL, NAV_LOITER, NAV_OFFBOARD, NAV_LAND = 2, 4, 14, 18  # PX4 vehicle_status.nav_state
NAV_NAMES = {0: "manual", 1: "altctl", 2: "posctl", 4: "loiter (Hold)", 5: "rtl", 12: "descend", 14: "offboard",
             17: "takeoff", 18: "land"}


@dataclass(frozen=True)
class Px4State:
    """One instance as PX4 itself reports it (vehicle_status, vehicle_land_detected, global position)."""

    armed: bool
    nav_state: int
    landed: bool
    preflight_ok: bool
    lat: float
    lon: float
    alt_m: float

    @property
    def mode(self) -> str:
        return NAV_NAMES.get(self.nav_state, str(self.nav_state))

    @property
    def down(self) -> bool:
        return self.landed and not self.armed

    def __str__(self) -> str:
        return f"{'armed' if self.armed else 'disarmed'}, {'landed' if self.landed else 'in air'}, {self.mode}"



def listener_fields(text: str) -> dict[str, str]:
    """``px4-listener``'s ``name: value`` lines as a dict (the first message's)."""
    return dict(re.findall(r"^\s+(\w+): (\S+)", text, flags=re.M))
