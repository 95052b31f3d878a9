"""A track flight against PX4 SITL judged by the UWB tag's true path.

``fleetctl sitl --uwb`` writes where its tag was while any vehicle was armed (``<workdir>/tag.jsonl``,
``fleetctl/sitl/uwb.py``): ``wall_s`` (``time.time()``), ``lat``, ``lon``. A flight log's tick ``t``
counts from the header's ``started`` (the wall-clock time of t = 0), so the tag's position at a tick
is the path interpolated at ``started + t``. The swarm's centre is the mean of PX4's own positions
(the log's GNSS), in the same frame as the ranges the tag was ranged from (``sitl/uwb.py`` ranges
from GLOBAL_POSITION_INT).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fleetctl.analysis.arrays import flight_arrays, log_frame
from fleetctl.flightlog import FlightLog

__all__ = ["GAP_S", "TagPath", "TagTracking", "read_tag_path", "tag_tracking"]

GAP_S = 0.25  # a tick farther than this from the path's nearest sample has no truth (NaN)


@dataclass(frozen=True)
class TagPath:
    wall_s: NDArray[np.float64]
    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]


@dataclass(frozen=True)
class TagTracking:
    """Per mission tick: seconds since the mission's first tick and the distances to the true tag."""

    t_s: NDArray[np.float64]
    centre_m: NDArray[np.float64]  # horizontal, swarm centre (PX4's positions) to the tag
    estimate_m: NDArray[np.float64]  # horizontal, the logged target estimate to the tag (NaN: none)


def read_tag_path(path: Path) -> TagPath:
    """The tag's path; a line that is not a record names the file and the line (ValueError)."""
    rows = []
    with path.open(encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            try:
                record = json.loads(line)
                rows.append((float(record["wall_s"]), float(record["lat"]), float(record["lon"])))
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"{path}:{number}: not a tag record ({exc})") from None
    if not rows:
        raise ValueError(f"{path}: no tag record")
    data = np.array(sorted(rows))
    return TagPath(data[:, 0], data[:, 1], data[:, 2])


def tag_tracking(log: FlightLog, tag: TagPath) -> TagTracking:
    """The mission's tracking errors against the tag's path."""
    arr = flight_arrays(log)
    started = datetime.fromisoformat(str(log.header["started"])).timestamp()
    wall = started + arr.t_s
    frame = log_frame(log)
    path_ne = frame.to_ned(tag.lat_deg, tag.lon_deg)[:, :2]
    tag_ne = np.stack([np.interp(wall, tag.wall_s, path_ne[:, k]) for k in (0, 1)], axis=1)
    nearest = np.searchsorted(tag.wall_s, wall).clip(1, len(tag.wall_s) - 1)
    gap = np.minimum(np.abs(wall - tag.wall_s[nearest - 1]), np.abs(tag.wall_s[nearest] - wall))
    tag_ne[gap > GAP_S] = math.nan
    active = arr.active if arr.active is not None else np.ones(arr.pos_ned_m.shape[:2], bool)
    centre = np.nanmean(np.where(active[..., None], arr.pos_ned_m[..., :2], np.nan), axis=1)
    estimate = arr.estimate_ne_m if arr.estimate_ne_m is not None else np.full_like(tag_ne, math.nan)
    return TagTracking(
        t_s=arr.t_s - arr.t_s[0],
        centre_m=np.linalg.norm(centre - tag_ne, axis=1),
        estimate_m=np.linalg.norm(estimate - tag_ne, axis=1),
    )
