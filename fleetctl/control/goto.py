"""Flying the formation's centre to a GNSS point (thesis eq. 4.11-4.13)."""

from __future__ import annotations

import numpy as np
from geographiclib.geodesic import Geodesic
from numpy.typing import ArrayLike, NDArray

from fleetctl.control.geometry import rhumb_bearing_deg, unit_vectors_ne
from fleetctl.control.limits import saturate_norm

__all__ = ["distance_to_goal_m", "goto_velocity_ne", "swarm_centre_deg"]


def swarm_centre_deg(lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[float, float]:
    """The swarm centre as the mean latitude and longitude (eq. 4.11, 4.12).

    A plain mean: right for a fleet spanning metres, wrong across the antimeridian.
    """
    return float(np.mean(np.asarray(lat_deg, float))), float(np.mean(np.asarray(lon_deg, float)))


def distance_to_goal_m(lat_deg: float, lon_deg: float, goal_lat_deg: float, goal_lon_deg: float) -> float:
    """d_cd of eq. 4.13: the WGS84 geodesic distance (geographiclib ``Inverse``), metres."""
    return float(Geodesic.WGS84.Inverse(lat_deg, lon_deg, goal_lat_deg, goal_lon_deg)["s12"])


def goal_outside_fence(centre_deg: tuple[float, float], goal_deg: tuple[float, float], fence_m: float) -> str | None:
    """Why a goto's goal is refused, or None: further than the geofence radius from the fence's
    centre, the fleet's centre before takeoff (the simulator's origin, before anything connects)."""
    distance = distance_to_goal_m(*centre_deg, *goal_deg)
    if distance <= fence_m:
        return None
    return f"the goal is {distance:.0f} m from the fleet, outside the geofence radius of {fence_m:g} m"


def goto_velocity_ne(
    centre_lat_deg: float,
    centre_lon_deg: float,
    goal_lat_deg: float,
    goal_lon_deg: float,
    k_p: float,
    v_max: float,
) -> tuple[NDArray[np.float64], float]:
    """Tracking velocity (north, east) toward the goal, and the distance left in metres.

    v = k_p d_cd u_cd (eq. 4.13), d_cd by the WGS84 geodesic (geographiclib ``Inverse``), u_cd the
    rhumb direction (eq. 4.2, 4.3), saturated to ``v_max`` (eq. 2.21).
    """
    distance = distance_to_goal_m(centre_lat_deg, centre_lon_deg, goal_lat_deg, goal_lon_deg)
    bearing = rhumb_bearing_deg(centre_lat_deg, centre_lon_deg, goal_lat_deg, goal_lon_deg)
    velocity = k_p * distance * unit_vectors_ne(bearing)
    return saturate_norm(velocity, v_max), distance
