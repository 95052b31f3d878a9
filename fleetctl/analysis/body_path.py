"""The reference body's true path from outside the flight log, to judge a flight by.

The simulator logs its body's truth in every tick. Against PX4 SITL nobody in fleetctl knows where
the body is: ``fleetctl sitl --uwb`` writes where its UWB tag was while any vehicle was armed
(``<workdir>/tag.jsonl``, ``fleetctl/sitl/uwb.py``), a JSON object a line with ``wall_s``
(``time.time()``), ``lat`` and ``lon`` (degrees). A flight log's tick ``t`` counts from the header's
``started``, the wall-clock time of t = 0, so the body at a tick is the path interpolated at
``started + t``; a tick farther than :data:`GAP_S` from the path's nearest sample has none (NaN).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fleetctl.config import ConfigError
from fleetctl.flightlog import FlightLog
from fleetctl.geo import LocalFrame

__all__ = ["GAP_S", "BodyPath", "body_ne_at", "read_body_path"]

GAP_S = 0.25  # the tag's lines come at 20 Hz while armed: a wider gap is a time it was not written


@dataclass(frozen=True)
class BodyPath:
    source: Path
    wall_s: NDArray[np.float64]  # sorted
    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]


def read_body_path(path: Path) -> BodyPath:
    """The path in a file; a line that is not a record is a :class:`ConfigError` naming the file and line."""
    rows = []
    try:
        with path.open(encoding="utf-8") as f:
            for number, line in enumerate(f, 1):
                try:
                    record = json.loads(line)
                    rows.append((float(record["wall_s"]), float(record["lat"]), float(record["lon"])))
                except (ValueError, KeyError, TypeError) as exc:
                    raise ConfigError(
                        f"{path}:{number}: not a body path record ({type(exc).__name__}: {exc}); "
                        "expected a JSON object with wall_s, lat, lon"
                    ) from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the body's path: {exc.strerror}") from None
    if not rows:
        raise ConfigError(f"{path}: no body path record")
    data = np.array(sorted(rows))
    return BodyPath(path, data[:, 0], data[:, 1], data[:, 2])


def body_ne_at(body: BodyPath, log: FlightLog, t_s: NDArray[np.float64], frame: LocalFrame) -> NDArray[np.float64]:
    """The body's (north, east) in ``frame`` at the log's tick times ``t_s``; NaN where the path has none."""
    wall = datetime.fromisoformat(str(log.header["started"])).timestamp() + np.asarray(t_s, float)
    ne = frame.to_ned(body.lat_deg, body.lon_deg)[:, :2]
    at = np.stack([np.interp(wall, body.wall_s, ne[:, k]) for k in (0, 1)], axis=1)
    if len(body.wall_s) == 1:
        gap = np.abs(wall - body.wall_s[0])
    else:
        k = np.searchsorted(body.wall_s, wall).clip(1, len(body.wall_s) - 1)
        gap = np.minimum(np.abs(wall - body.wall_s[k - 1]), np.abs(body.wall_s[k] - wall))
    at[gap > GAP_S] = math.nan
    return at
