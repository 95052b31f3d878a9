"""What the fleet and one vehicle do when a failsafe fires or the mission ends: the fleet file's
action keys (``[safety] on_*``, ``[mission] end_action``) and the failsafe decisions' actions.

String enums, so the fleet file's values and the flight log's JSON stay the plain strings they were.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["BatteryAction", "FleetAction", "VehicleAction"]


class FleetAction(StrEnum):
    """What the whole fleet does: fly on (``continue``: the formation re-forms without the vehicle
    a failsafe took out), hold (PX4's Hold on every vehicle), or land."""

    CONTINUE = "continue"
    HOLD = "hold"
    LAND = "land"


class VehicleAction(StrEnum):
    """What a failsafe does to its one vehicle, beyond releasing it: nothing, hold, or land."""

    NONE = ""
    HOLD = "hold"
    LAND = "land"


class BatteryAction(StrEnum):
    """``on_low_battery``: land the vehicle whose battery is low, or every vehicle."""

    LAND = "land"
    LAND_ALL = "land_all"
