"""Helpers for the tests against real PX4 SITL: one ``fleetctl sitl`` fleet, as a user starts it, in a
private network namespace, the fleetctl commands of each test run inside it, and PX4's own state
read back through its ``px4-listener`` client. They live in ``bench/px4_fleet.py`` and
``bench/px4_state.py``, shared with ``python -m bench chaos --backend px4``; this module names them
for the tests here.
"""

from __future__ import annotations

from bench.px4_fleet import (
    BOOT_TIMEOUT_S,
    PRIORITY,
    SitlFleet,
    append_sections,
    log_records,
    mission_started,
    not_armable_at_preflight,
    unshare_works,
    wait_for,
    without_uwb,
)
from bench.px4_state import NAV_LAND, NAV_LOITER, NAV_NAMES, NAV_OFFBOARD, Px4State

__all__ = ["BOOT_TIMEOUT_S", "NAV_LAND", "NAV_LOITER", "NAV_NAMES", "NAV_OFFBOARD", "PRIORITY", "Px4State", "SitlFleet",
           "append_sections", "log_records", "mission_started", "not_armable_at_preflight", "unshare_works", "wait_for",
           "without_uwb"]
