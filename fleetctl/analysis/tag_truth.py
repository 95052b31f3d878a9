"""A track flight against PX4 SITL judged by the UWB tag's true path (``body_path.py``): per mission
tick, the swarm centre's and the logged estimate's distance to it. The centre is the mean of PX4's
own positions (the log's GNSS), the frame the tag was ranged in (``sitl/uwb.py`` ranges from
GLOBAL_POSITION_INT)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetctl.analysis.arrays import flight_arrays
from fleetctl.analysis.body_path import BodyPath
from fleetctl.flightlog import FlightLog

__all__ = ["TagTracking", "tag_tracking"]


@dataclass(frozen=True)
class TagTracking:
    """Per mission tick: seconds since the mission's first tick and the distances to the true tag."""

    t_s: NDArray[np.float64]
    centre_m: NDArray[np.float64]  # horizontal, swarm centre to the tag (NaN: no path there)
    estimate_m: NDArray[np.float64]  # horizontal, the logged target estimate to the tag (NaN: none)


def tag_tracking(log: FlightLog, tag: BodyPath) -> TagTracking:
    arr = flight_arrays(log, body=tag)
    assert arr.target_ned_m is not None
    tag_ne = arr.target_ned_m[:, :2]
    active = arr.active if arr.active is not None else np.ones(arr.pos_ned_m.shape[:2], bool)
    centre = np.nanmean(np.where(active[..., None], arr.pos_ned_m[..., :2], np.nan), axis=1)
    estimate = arr.estimate_ne_m if arr.estimate_ne_m is not None else np.full_like(tag_ne, math.nan)
    return TagTracking(
        t_s=arr.t_s - arr.t_s[0],
        centre_m=np.linalg.norm(centre - tag_ne, axis=1),
        estimate_m=np.linalg.norm(estimate - tag_ne, axis=1),
    )
