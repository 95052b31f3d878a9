"""One tick of the flight log, as DESIGN.md ("Flight log") specifies it: built from what the loop saw
and sent. Field names are a contract (``fleetctl report``, pandas users): add fields, never rename."""

from __future__ import annotations

from typing import Any

import numpy as np

from fleetctl.control.geometry import pair_indices
from fleetctl.control.step import ControlOutput, FleetState, LawState
from fleetctl.flightlog import rounded
from fleetctl.vehicle import Telemetry

__all__ = ["tick_record"]


def tick_record(
    *,
    t_s: float,
    phase: str,
    ids: list[str],
    telemetry: list[Telemetry],
    state: FleetState,
    output: ControlOutput | None,
    commands: LawState | None,
    target_estimate: dict[str, float | None] | None,
    late_ms: float,
    compute_ms: float,
) -> dict[str, Any]:
    """The ``tick`` record. ``commands``: the laws' state whose commands went out this tick (None
    when no setpoints were sent: held, landing); a vehicle not ``active`` gets ``cmd: null``."""
    r = rounded
    laser = state.height_m.tolist()  # a Python float each: round() and the encoder take them as they are
    active = state.active.tolist()
    vehicles = [
        _vehicle_record(vid, t, laser[i], _command_record(commands, i) if active[i] else None)
        for i, (vid, t) in enumerate(zip(ids, telemetry, strict=True))
    ]
    i_idx, j_idx = pair_indices(len(ids))
    pairs = state.pair_range_m[i_idx, j_idx]
    seen = np.flatnonzero(np.isfinite(pairs))  # N (N - 1) / 2 pairs: not one by one (N = 64: 2016)
    # np.round, not round() per pair: a quarter of the time at N = 64. The two differ only at exact
    # decimal ties (x * 1000 landing on .5), which noisy ranges do not hit.
    pair_m = np.round(pairs[seen], 3).tolist()
    return {
        "t": round(t_s, 3),
        "phase": phase,
        "vehicles": vehicles,
        "uwb": {
            "pairs": list(map(list, zip(i_idx[seen].tolist(), j_idx[seen].tolist(), pair_m, strict=True))),
            "target": [r(x, 3) for x in state.target_range_m],
        },
        "track": None if output is None else {"vn": r(output.track_ne_m_s[0], 3), "ve": r(output.track_ne_m_s[1], 3)},
        "target_estimate": target_estimate,
        "gnss_fallback": [] if output is None else np.argwhere(np.triu(output.gnss_fallback, 1)).tolist(),
        "active": active,
        "loop": {"late_ms": round(late_ms, 3), "compute_ms": round(compute_ms, 3)},
    }


def _command_record(commands: LawState | None, i: int) -> dict[str, float | None] | None:
    """Vehicle ``i``'s ``cmd``: the velocity and yaw sent to it, None when none went out this tick."""
    if commands is None:
        return None
    r = rounded
    c, yaw = commands.command_ned_m_s[i].tolist(), float(commands.yaw.setpoint_deg[i])
    return {"vn": r(c[0], 3), "ve": r(c[1], 3), "vd": r(c[2], 3), "yaw": r(yaw, 2)}


def _vehicle_record(vid: str, t: Telemetry, laser_m: float, cmd: dict[str, float | None] | None) -> dict[str, Any]:
    """One entry of the tick's ``vehicles``: what PX4 reported, the laws' height, what was sent."""
    r = rounded
    vn, ve, vd = t.vel_ned_m_s
    return {
        "id": vid,
        "lat": r(t.lat_deg, 8),
        "lon": r(t.lon_deg, 8),
        "alt": r(t.alt_rel_m, 3),
        "laser": r(laser_m, 3),
        "heading": r(t.heading_deg, 2),
        "vn": r(vn, 3),
        "ve": r(ve, 3),
        "vd": r(vd, 3),
        "mode": str(t.mode),
        "armed": t.armed,
        "cmd": cmd,
    }
