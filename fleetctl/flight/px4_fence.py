"""Which of PX4's own fence limits a vehicle's status texts say it broke (PX4 v1.15).

When PX4's geofence trips, commander's health checks report it as a critical STATUSTEXT, one per
limit (src/modules/commander/HealthAndArmingChecks/checks/geofenceCheck.cpp; these exact strings
are in the PX4 v1.15.4 SITL binary of ../shared/px4-sitl, and the altitude one was seen there on a
breach of ``GF_MAX_VER_DIST``); then PX4 flies ``GF_ACTION`` (Hold, Land, ...) by itself, out of
Offboard. :func:`px4_fence_violation` tells such a mode change apart from a pilot's.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum

from fleetctl.vehicle import StatusText

__all__ = ["PX4_FENCE_TEXTS", "Px4FenceLimit", "Px4FenceViolation", "px4_fence_violation"]


class Px4FenceLimit(Enum):
    """The limit PX4 says the vehicle broke, with the parameter that sets it."""

    MAX_DISTANCE = "GF_MAX_HOR_DIST"  # horizontal distance from home
    MAX_ALTITUDE = "GF_MAX_VER_DIST"  # altitude above home
    GEOFENCE = "geofence"  # an uploaded polygon or circle (MAVLink fence items)


PX4_FENCE_TEXTS: dict[str, Px4FenceLimit] = {  # geofenceCheck.cpp, PX4 v1.15
    "Geofence violation: exceeding maximum distance to Home": Px4FenceLimit.MAX_DISTANCE,
    "Geofence violation: exceeding maximum altitude above Home": Px4FenceLimit.MAX_ALTITUDE,
    "Geofence violation: approaching or outside geofence": Px4FenceLimit.GEOFENCE,
}


@dataclass(frozen=True, slots=True)
class Px4FenceViolation:
    """A fence violation PX4 reported: which limit, PX4's words, and when the text arrived."""

    limit: Px4FenceLimit
    text: StatusText


def px4_fence_violation(texts: Iterable[StatusText]) -> Px4FenceViolation | None:
    """The latest fence violation among ``texts`` (a vehicle's recent status texts, any order), or
    None when none of them is one. PX4's texts are matched whole, whitespace stripped (PX4 ends
    some texts with a tab, its events marker)."""
    latest: Px4FenceViolation | None = None
    for text in texts:
        limit = PX4_FENCE_TEXTS.get(text.text.strip())
        if limit is not None and (latest is None or text.stamp_s >= latest.text.stamp_s):
            latest = Px4FenceViolation(limit, text)
    return latest
