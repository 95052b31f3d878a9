"""A chaos run on real PX4 SITL as the invariants read it (``bench/chaos_invariants.py``).

PX4 SITL has no truth to read: the positions are PX4's own, each tick's ``lat``, ``lon`` and
``alt`` (above home) put in metres north, east, down from the log's origin, and the end's truth is
PX4's own armed and landed state read with ``px4-listener`` after fleetctl exits; a descent's
speed is PX4's own ``vd`` (its altitude above home is reset at takeoff). A vehicle whose
position is unknown in a tick (``null``: no link, GNSS lost) is NaN there, which no invariant
counts as broken.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from bench.chaos_invariants import Limits, RunRecord
from bench.px4_state import Px4State
from fleetctl.flightlog import FlightLog
from fleetctl.geo import LocalFrame
from fleetctl.sim.faults import Fault

__all__ = ["px4_record", "tick_positions_ned"]


def _number(x: Any) -> float:
    return math.nan if x is None else float(x)


def tick_positions_ned(log: FlightLog) -> np.ndarray:
    """Each tick's vehicles, metres north, east, down from the log's origin, by PX4's own
    position and altitude above home: shape (ticks, vehicles, 3)."""
    n = len(log.header["vehicles"])
    if not log.ticks:
        return np.zeros((0, n, 3))
    frame = LocalFrame(log.header["origin"]["lat"], log.header["origin"]["lon"])
    lat = np.array([[_number(v.get("lat")) for v in t["vehicles"]] for t in log.ticks], float)
    lon = np.array([[_number(v.get("lon")) for v in t["vehicles"]] for t in log.ticks], float)
    alt = np.array([[_number(v.get("alt")) for v in t["vehicles"]] for t in log.ticks], float)
    ned = frame.to_ned(np.nan_to_num(lat, nan=frame.lat0_deg), np.nan_to_num(lon, nan=frame.lon0_deg))
    ned[..., :2][np.isnan(lat) | np.isnan(lon)] = np.nan
    ned[..., 2] = -alt
    return ned.reshape(len(log.ticks), n, 3)


def px4_record(log: FlightLog, outcome: dict[str, Any], faults: list[tuple[Fault, float | None]],
               px4_end: Mapping[int, Px4State]) -> RunRecord:
    """The run from its flight log, its ``--json`` outcome, each fault with its onset (log time),
    and PX4's own state of each vehicle (by index) after the flight."""
    ids = list(log.header["vehicles"])
    return RunRecord(
        ids=ids,
        mode=log.header["mode"],
        t_s=np.array([t["t"] for t in log.ticks], float),
        ned_m=tick_positions_ned(log),
        phase=[t.get("phase", "") for t in log.ticks],
        events=log.events,
        outcome=outcome,
        limits=Limits.from_config(log.header["config"]),
        faults=faults,
        fallbacks=[(t["t"], t.get("gnss_fallback") or []) for t in log.ticks],
        px4_end={ids[k]: (s.armed, s.landed) for k, s in px4_end.items()},
        vd_m_s=np.array([[_number(v.get("vd")) for v in t["vehicles"]] for t in log.ticks], float).reshape(
            len(log.ticks), len(ids)),
    )
