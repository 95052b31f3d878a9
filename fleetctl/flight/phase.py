"""The phases of a flight (``mission.py`` moves through them; the log's ``tick.phase``)."""

from __future__ import annotations

from enum import StrEnum

__all__ = ["Phase"]


class Phase(StrEnum):
    CONNECT = "connect"  # links up, header written, the goal checked against the geofence
    ARM = "arm"  # arming, then offboard with a zero setpoint
    CLIMB = "climb"  # the altitude law alone, until every vehicle is near h_des
    MISSION = "mission"  # formation + goto / track, until --duration, arrival or a failsafe
    HELD = "held"  # every vehicle in Hold: a failsafe or the first Ctrl-C
    LAND = "land"  # landing, until every vehicle that was told to is down and disarmed

    @property
    def streams_setpoints(self) -> bool:
        """fleetctl is the one flying: offboard setpoints go out every tick."""
        return self in (Phase.CLIMB, Phase.MISSION)
