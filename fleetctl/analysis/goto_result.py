"""What a ``goto`` flight achieved: time to arrive, final distance to the goal, the path flown.

Everything is computed on the formation's centre (the mean of the positions of the vehicles in the
formation, eq. 4.11, 4.12: :func:`~fleetctl.analysis.arrays.formation_centre_ne_m`) over the mission
phase, from the positions every other metric uses (the simulator's truth when the log has it, else
the GNSS fixes, :mod:`fleetctl.analysis.arrays`), in the local frame of the log's origin, where the
goal is placed too. "Arrived" is the mission's own rule: the centre within ``[mission]
arrival_radius_m`` of the goal for ``arrival_hold_s``; the time to arrive is from the mission's
start to the moment the centre entered the radius for good.

The path length adds the centre's horizontal steps. On GNSS fixes it uses one sample a second:
tick by tick, the fixes' noise (centimetres with RTK, 20 times a second) would add up to metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fleetctl.analysis.arrays import FlightArrays, formation_centre_ne_m, log_frame
from fleetctl.analysis.logged_config import logged_config
from fleetctl.flightlog import FlightLog

__all__ = ["GotoResult", "goto_result"]


@dataclass(frozen=True)
class GotoResult:
    goal_lat_deg: float
    goal_lon_deg: float
    goal_ne_m: tuple[float, float]  # the goal in the log's local frame
    arrival_radius_m: float
    arrival_hold_s: float
    start_distance_m: float  # the centre's distance to the goal at the mission's start
    time_to_arrive_s: float  # from the mission's start; NaN: it never arrived
    final_distance_m: float  # at the mission's last tick
    closest_distance_m: float  # over the mission
    path_length_m: float  # the centre's horizontal path over the mission
    path_sampling: str  # "every tick" (truth) or "1 s samples" (GNSS)

    @property
    def arrived(self) -> bool:
        return math.isfinite(self.time_to_arrive_s)


def goto_result(log: FlightLog, mission: FlightArrays) -> GotoResult | None:
    """The goto result of a log whose header has a goal; ``None`` for hover and track."""
    goal = log.header.get("goal")
    if log.header.get("mode") != "goto" or not isinstance(goal, dict):
        return None
    mc = logged_config(log).mission
    radius, hold, rate = mc.arrival_radius_m, mc.arrival_hold_s, mc.rate_hz
    north, east, _ = log_frame(log).to_ned(float(goal["lat"]), float(goal["lon"]))
    goal_ne = np.array([float(north), float(east)])
    centre = formation_centre_ne_m(mission)
    distance = np.linalg.norm(centre - goal_ne, axis=1)
    t = mission.t_s - mission.t_s[0]
    step = 1 if mission.from_truth else max(1, round(rate))
    samples = np.concatenate([centre[::step], centre[-1:]])
    return GotoResult(
        goal_lat_deg=float(goal["lat"]),
        goal_lon_deg=float(goal["lon"]),
        goal_ne_m=(float(goal_ne[0]), float(goal_ne[1])),
        arrival_radius_m=radius,
        arrival_hold_s=hold,
        start_distance_m=float(distance[0]),
        time_to_arrive_s=_time_to_arrive(t, distance, radius, hold),
        final_distance_m=float(distance[-1]),
        closest_distance_m=float(np.nanmin(distance)),
        path_length_m=float(np.nansum(np.linalg.norm(np.diff(samples, axis=0), axis=1))),
        path_sampling="every tick" if step == 1 else "1 s samples",
    )


def _time_to_arrive(t: np.ndarray, distance: np.ndarray, radius: float, hold: float) -> float:
    """The start of the first stretch of ticks inside ``radius`` that lasted ``hold``, or NaN."""
    inside = distance <= radius
    k = 0
    while k < len(t):
        if not inside[k]:
            k += 1
            continue
        end = k
        while end + 1 < len(t) and inside[end + 1]:
            end += 1
        if t[end] - t[k] >= hold - 1e-3:  # the log's times are rounded to the millisecond
            return float(t[k])
        k = end + 1
    return math.nan
