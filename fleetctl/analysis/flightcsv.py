"""A flight log's ticks as flat CSV, one row per tick and vehicle (pandas, PlotJuggler, spreadsheets).

Every column's name carries its unit (``t_s``, ``north_m``, ``heading_deg``, ``vn_m_s``; none for
``phase``, ``vehicle``, ``mode``, ``armed``, ``active``). Columns: the tick's time and phase; the
vehicle's telemetry, command and UWB range to the body; its GNSS position in the local frame of the
log's origin (``north_m``, ``east_m``); the simulator's truth when logged (``truth_*`` for the
vehicle, ``body_*`` for the reference body); the tick's tracking velocity, target estimate and loop
timing (repeated on each vehicle's row); last, the vehicle's horizontal distance to each vehicle
(``distance_to_<id>_m``, from the positions the report judges: the truth when logged, else the
GNSS fixes; empty to itself). Empty cells are missing values (null in the log).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from fleetctl.analysis.arrays import flight_arrays, log_frame
from fleetctl.analysis.departures import vehicle_ids
from fleetctl.flightlog import FlightLog

__all__ = ["CSV_COLUMNS", "csv_columns", "write_csv"]

CSV_COLUMNS = (  # before the distance_to_<id>_m columns
    "t_s", "phase", "vehicle", "lat_deg", "lon_deg", "alt_m", "laser_m", "heading_deg", "vn_m_s", "ve_m_s",
    "vd_m_s", "mode", "armed", "active", "cmd_vn_m_s", "cmd_ve_m_s", "cmd_vd_m_s", "cmd_yaw_deg", "uwb_target_m",
    "north_m", "east_m", "truth_n_m", "truth_e_m", "truth_d_m", "body_n_m", "body_e_m", "body_d_m",
    "track_vn_m_s", "track_ve_m_s", "estimate_lat_deg", "estimate_lon_deg", "estimate_sigma_m", "estimate_vn_m_s",
    "estimate_ve_m_s", "late_ms", "compute_ms",
)


def csv_columns(ids: list[str]) -> tuple[str, ...]:
    """The header of a fleet with these vehicle ids."""
    return (*CSV_COLUMNS, *(f"distance_to_{vid}_m" for vid in ids))


def _cell(x: Any) -> Any:
    if x is None:
        return ""
    if isinstance(x, float) and not np.isfinite(x):
        return ""
    return x


def _tick_cells(tick: dict[str, Any], k: int, ne: np.ndarray) -> list[Any]:
    """The :data:`CSV_COLUMNS` cells of vehicle ``k`` in ``tick`` (``ne``: the tick's GNSS fixes, local)."""
    v = tick["vehicles"][k]
    cmd = v.get("cmd") or {}
    truth = tick.get("truth") or {}
    tv = truth["vehicles"][k] if truth.get("vehicles") else {}
    body = truth.get("target") or {}
    track = tick.get("track") or {}
    est = tick.get("target_estimate") or {}
    loop = tick.get("loop") or {}
    ranges = (tick.get("uwb") or {}).get("target") or []
    active = tick.get("active") or []
    return [
        tick["t"], tick.get("phase"), v.get("id"), v.get("lat"), v.get("lon"), v.get("alt"),
        v.get("laser"), v.get("heading"), v.get("vn"), v.get("ve"), v.get("vd"), v.get("mode"),
        v.get("armed"), active[k] if k < len(active) else None,
        cmd.get("vn"), cmd.get("ve"), cmd.get("vd"), cmd.get("yaw"),
        ranges[k] if k < len(ranges) else None,
        round(float(ne[k, 0]), 4), round(float(ne[k, 1]), 4),
        tv.get("n"), tv.get("e"), tv.get("d"), body.get("n"), body.get("e"), body.get("d"),
        track.get("vn"), track.get("ve"),
        est.get("lat"), est.get("lon"), est.get("sigma_m"), est.get("vn"), est.get("ve"),
        loop.get("late_ms"), loop.get("compute_ms"),
    ]


def write_csv(log: FlightLog, path: Path) -> int:
    """Write the CSV; returns the number of data rows (ticks x vehicles)."""
    ids = vehicle_ids(log)
    frame = log_frame(log) if log.ticks else None
    pos = flight_arrays(log, phase=None).pos_ned_m if log.ticks else np.zeros((0, len(ids), 3))
    dist = np.linalg.norm(pos[:, :, None, :2] - pos[:, None, :, :2], axis=-1)  # T x N x N
    rows = 0
    with Path(path).open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(csv_columns(ids))
        for t, tick in enumerate(log.ticks):
            vehicles = tick["vehicles"]
            lat = np.array([np.nan if v.get("lat") is None else v["lat"] for v in vehicles], float)
            lon = np.array([np.nan if v.get("lon") is None else v["lon"] for v in vehicles], float)
            ne = frame.to_ned(lat, lon) if frame is not None else np.full((len(vehicles), 3), np.nan)
            for k in range(len(vehicles)):
                apart = [None if j == k else round(float(dist[t, k, j]), 4) for j in range(dist.shape[2])]
                writer.writerow([_cell(x) for x in (*_tick_cells(tick, k, ne), *apart)])
                rows += 1
    return rows
