"""A flight log's ticks as numpy arrays, in the local frame of the log's origin.

Positions come from the simulator's ``truth`` when the log has it, else from the vehicles' GNSS
fixes. What the vehicles measured (GNSS, lasers, UWB ranges to the body, the logged target
estimate) is kept beside them, never mixed with the truth: it is what the laws and the
localization saw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fleetctl.analysis.body_path import BodyPath, body_ne_at
from fleetctl.flightlog import FlightLog
from fleetctl.geo import LocalFrame

__all__ = [
    "FlightArrays",
    "as_float",
    "flight_arrays",
    "formation_centre_ne_m",
    "log_frame",
    "pair_distances_m",
    "tracking_error_m",
]


@dataclass(frozen=True)
class FlightArrays:
    """The ticks of one phase of a flight log as arrays."""

    t_s: NDArray[np.float64]  # T, seconds since the log started
    pos_ned_m: NDArray[np.float64]  # T x N x 3
    target_ned_m: NDArray[np.float64] | None  # T x 3, truth only (from a body path: down NaN, NaN where none)
    heading_deg: NDArray[np.float64]  # T x N
    track_ne_m_s: NDArray[np.float64]  # T x 2 (zeros when the mode has no tracking)
    late_ms: NDArray[np.float64]
    compute_ms: NDArray[np.float64]
    from_truth: bool
    # what the vehicles measured (never the truth): what the laws and the localization see
    gnss_ne_m: NDArray[np.float64] | None = None  # T x N x 2, GNSS fixes in the origin's local frame
    height_m: NDArray[np.float64] | None = None  # T x N, the logged laser height (NaN: none)
    target_range_m: NDArray[np.float64] | None = None  # T x N, UWB range to the body's tag (NaN: stale)
    active: NDArray[np.bool_] | None = None  # T x N, vehicles in the formation
    estimate_ne_m: NDArray[np.float64] | None = None  # T x 2, the logged target_estimate (NaN: null); None: never
    estimate_sigma_m: NDArray[np.float64] | None = None  # T
    estimate_vel_ne_m_s: NDArray[np.float64] | None = None  # T x 2
    target_from: str = ""  # "simulator", or the body path's file; "" without a truth of the body


def flight_arrays(log: FlightLog, phase: str | None = "mission", body: BodyPath | None = None) -> FlightArrays:
    """Arrays of the ticks of one phase (``None``: every tick). ``body``: the body's true path from
    outside the log (``fleetctl sitl --uwb``'s tag), in place of the simulator's if the log has it."""
    ticks = [t for t in log.ticks if phase is None or t.get("phase", "mission") == phase]
    if not ticks:
        raise ValueError(f"{log.path}: no ticks in the {phase or 'any'} phase")
    from_truth = all("truth" in t for t in ticks)
    if from_truth:
        pos = np.array([[[v["n"], v["e"], v["d"]] for v in t["truth"]["vehicles"]] for t in ticks], float)
        target = None
        if all(t["truth"].get("target") for t in ticks):
            target = np.array([[t["truth"]["target"][k] for k in "ned"] for t in ticks], float)
    frame = log_frame(log)
    lat = np.array([[as_float(v["lat"]) for v in t["vehicles"]] for t in ticks])
    lon = np.array([[as_float(v["lon"]) for v in t["vehicles"]] for t in ticks])
    gnss = frame.to_ned(lat, lon)
    if not from_truth:
        alt = np.array([[as_float(v["alt"]) for v in t["vehicles"]] for t in ticks])
        pos = gnss.copy()
        pos[..., 2] = -alt
        target = None
    t_s = np.array([t["t"] for t in ticks], float)
    target_from = "simulator" if target is not None else ""
    if body is not None:  # asked for: it judges the flight, whatever else the log holds
        target = np.column_stack([body_ne_at(body, log, t_s, frame), np.full(len(t_s), math.nan)])
        target_from = str(body.source)
    est_ne, est_sigma, est_vel = _logged_estimates(ticks, frame)
    track = np.array(
        [
            [as_float((t.get("track") or {}).get("vn", 0.0)), as_float((t.get("track") or {}).get("ve", 0.0))]
            for t in ticks
        ]
    )
    return FlightArrays(
        t_s=t_s,
        pos_ned_m=pos,
        target_ned_m=target,
        heading_deg=np.array([[as_float(v["heading"]) for v in t["vehicles"]] for t in ticks]),
        track_ne_m_s=track,
        late_ms=np.array([t["loop"]["late_ms"] for t in log.ticks], float),
        compute_ms=np.array([t["loop"]["compute_ms"] for t in log.ticks], float),
        from_truth=from_truth,
        gnss_ne_m=gnss[..., :2],
        height_m=np.array([[as_float(v.get("laser")) for v in t["vehicles"]] for t in ticks]),
        target_range_m=np.array(
            [[as_float(r) for r in (t.get("uwb") or {}).get("target") or [None] * len(t["vehicles"])] for t in ticks]
        ),
        active=np.array([t.get("active") or [True] * len(t["vehicles"]) for t in ticks], bool),
        estimate_ne_m=est_ne,
        estimate_sigma_m=est_sigma,
        estimate_vel_ne_m_s=est_vel,
        target_from=target_from,
    )


def log_frame(log: FlightLog) -> LocalFrame:
    """The local frame of the log's origin (or, without one, of the first tick's mean GNSS fix)."""
    origin = log.header.get("origin") or {}
    lat0, lon0 = as_float(origin.get("lat")), as_float(origin.get("lon"))
    if not (math.isfinite(lat0) and math.isfinite(lon0)):
        for t in log.ticks:
            lat = np.array([as_float(v["lat"]) for v in t["vehicles"]])
            lon = np.array([as_float(v["lon"]) for v in t["vehicles"]])
            if np.isfinite(lat).any() and np.isfinite(lon).any():
                lat0, lon0 = float(np.nanmean(lat)), float(np.nanmean(lon))
                break
        else:
            raise ValueError(f"{log.path}: no origin and no GNSS fix in the log")
    return LocalFrame(lat0, lon0)


def pair_distances_m(arr: FlightArrays) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """(i, j, distance T x P): every pair's horizontal distance, pairs in ``triu_indices`` order.

    From ``pos_ned_m`` (truth, or GNSS in the log's frame): one frame for the whole flight, so a
    pair's distance over time is comparable tick to tick. A live tick's GNSS distances are
    :func:`fleetctl.control.geometry.gnss_distance_matrix_m`'s.
    """
    n = arr.pos_ned_m.shape[1]
    i, j = np.triu_indices(n, 1)
    return i, j, np.linalg.norm(arr.pos_ned_m[:, i, :2] - arr.pos_ned_m[:, j, :2], axis=-1)


def formation_centre_ne_m(arr: FlightArrays) -> NDArray[np.float64]:
    """Per tick, the horizontal centre (north, east) of the vehicles in the formation (``active``)
    that have a position: the centre the laws steer (eq. 4.11; ``control/step.py``), which a vehicle
    that left the formation (landed on low battery, taken over, its link lost) no longer pulls away.
    NaN where no vehicle counts."""
    pos = arr.pos_ned_m[:, :, :2]
    counted = np.isfinite(pos[:, :, 0]) & np.isfinite(pos[:, :, 1])
    if arr.active is not None:
        counted &= arr.active
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counted[:, :, None], pos, 0.0).sum(axis=1) / counted.sum(axis=1)[:, None]


def tracking_error_m(arr: FlightArrays) -> NDArray[np.float64]:
    """Horizontal distance swarm centre (:func:`formation_centre_ne_m`) -> true body, per tick (NaN
    where the truth has none or no vehicle counts); ``arr`` must have a truth of the body."""
    assert arr.target_ned_m is not None
    return np.linalg.norm(formation_centre_ne_m(arr) - arr.target_ned_m[:, :2], axis=1)


def as_float(x: Any) -> float:
    """A logged number; ``None`` (null in the log) is NaN."""
    return math.nan if x is None else float(x)


def _logged_estimates(
    ticks: list[dict[str, Any]], frame: LocalFrame
) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None, NDArray[np.float64] | None]:
    """The logged ``target_estimate`` of each tick: (north, east), sigma and (vn, ve); NaN where null."""
    est = [t.get("target_estimate") for t in ticks]
    if not any(est):
        return None, None, None
    lat = np.array([as_float(e.get("lat")) if e else math.nan for e in est])
    lon = np.array([as_float(e.get("lon")) if e else math.nan for e in est])
    sigma = np.array([as_float(e.get("sigma_m")) if e else math.nan for e in est])
    vel = np.array([[as_float(e.get("vn")), as_float(e.get("ve"))] if e else [math.nan, math.nan] for e in est])
    return frame.to_ned(lat, lon)[:, :2], sigma, vel.reshape(-1, 2)
