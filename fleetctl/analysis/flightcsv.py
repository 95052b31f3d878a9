"""A flight log's ticks as flat CSV, one row per tick and vehicle (pandas, PlotJuggler, spreadsheets).

Columns: the tick's time and phase; the vehicle's telemetry, command and UWB range to the body;
its GNSS position in the local frame of the log's origin (``north_m``, ``east_m``); the simulator's
truth when logged (``truth_*`` for the vehicle, ``body_*`` for the reference body); the tick's
tracking velocity, target estimate and loop timing (repeated on each vehicle's row). Empty cells
are missing values (null in the log).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from fleetctl.analysis.arrays import log_frame
from fleetctl.flightlog import FlightLog

__all__ = ["CSV_COLUMNS", "write_csv"]

CSV_COLUMNS = (
    "t", "phase", "vehicle", "lat", "lon", "alt", "laser", "heading", "vn", "ve", "vd", "mode", "armed",
    "active", "cmd_vn", "cmd_ve", "cmd_vd", "cmd_yaw", "uwb_target_m", "north_m", "east_m",
    "truth_n", "truth_e", "truth_d", "body_n", "body_e", "body_d", "track_vn", "track_ve",
    "estimate_lat", "estimate_lon", "estimate_sigma_m", "estimate_vn", "estimate_ve", "late_ms", "compute_ms",
)


def _cell(x: Any) -> Any:
    if x is None:
        return ""
    if isinstance(x, float) and not np.isfinite(x):
        return ""
    return x


def write_csv(log: FlightLog, path: Path) -> int:
    """Write the CSV; returns the number of data rows (ticks x vehicles)."""
    frame = log_frame(log) if log.ticks else None
    rows = 0
    with Path(path).open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_COLUMNS)
        for tick in log.ticks:
            vehicles = tick["vehicles"]
            lat = np.array([np.nan if v.get("lat") is None else v["lat"] for v in vehicles], float)
            lon = np.array([np.nan if v.get("lon") is None else v["lon"] for v in vehicles], float)
            ne = frame.to_ned(lat, lon) if frame is not None else np.full((len(vehicles), 3), np.nan)
            truth = tick.get("truth") or {}
            body = truth.get("target") or {}
            track = tick.get("track") or {}
            est = tick.get("target_estimate") or {}
            loop = tick.get("loop") or {}
            ranges = (tick.get("uwb") or {}).get("target") or []
            active = tick.get("active") or []
            for k, v in enumerate(vehicles):
                cmd = v.get("cmd") or {}
                tv = truth["vehicles"][k] if truth.get("vehicles") else {}
                writer.writerow([_cell(x) for x in (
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
                )])
                rows += 1
    return rows
