"""The reference body's estimated track over a flight, and its error against the truth.

The track is the logged ``target_estimate`` when the log has one; else it is computed now from the
log's GNSS, laser heights and UWB ranges with :mod:`fleetctl.estimation.localization`, tick by
tick, as the mission loop would have.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetctl.analysis.arrays import FlightArrays, flight_arrays
from fleetctl.analysis.logged_config import logged_config
from fleetctl.estimation.localization import LocalizerParams, LocalizerState, estimate_target
from fleetctl.flightlog import FlightLog

__all__ = ["TargetTrack", "localization_error_m", "localizer_params", "replay_target_estimates", "target_track"]


@dataclass(frozen=True)
class TargetTrack:
    """The body's estimated track, one row per tick of a :class:`FlightArrays` (NaN: no estimate)."""

    t_s: NDArray[np.float64]
    ne_m: NDArray[np.float64]  # T x 2, local frame of the log's origin
    vel_ne_m_s: NDArray[np.float64]  # T x 2 (NaN when read from a log without velocities)
    sigma_m: NDArray[np.float64]  # T, 1-sigma position uncertainty
    source: str  # "log": the flight logged it; "offline": computed from the log's ranges now


def replay_target_estimates(arr: FlightArrays, params: LocalizerParams) -> TargetTrack:
    """Run the localization over the logged GNSS, laser heights and target ranges, tick by tick,
    as the mission loop does (``arr`` should hold every tick, from the first)."""
    assert arr.gnss_ne_m is not None and arr.height_m is not None and arr.target_range_m is not None
    t_count = len(arr.t_s)
    ne, vel, sigma = np.full((t_count, 2), np.nan), np.full((t_count, 2), np.nan), np.full(t_count, np.nan)
    active = arr.active if arr.active is not None else np.ones(arr.target_range_m.shape, bool)
    state = LocalizerState()
    for k in range(t_count):
        ranges = np.where(active[k], arr.target_range_m[k], np.nan)
        est, state = estimate_target(state, arr.gnss_ne_m[k], arr.height_m[k], ranges, float(arr.t_s[k]), params)
        if est is not None:
            ne[k] = est.north_m, est.east_m
            vel[k] = est.vn_m_s, est.ve_m_s
            sigma[k] = est.sigma_m
    return TargetTrack(arr.t_s, ne, vel, sigma, "offline")


def localizer_params(log: FlightLog) -> LocalizerParams:
    """The localization's settings as the flight had them (its fleet file, in the log's header)."""
    cfg = logged_config(log)
    return LocalizerParams.for_fleet(target_altitude_m=cfg.target.altitude_m, min_vehicles=cfg.track.min_vehicles)


def target_track(log: FlightLog, phase: str | None = "mission", offline: bool = True) -> TargetTrack | None:
    """The body's estimated track over one phase's ticks: the logged ``target_estimate`` if the log
    has any, else (``offline``) replayed from the log's ranges; ``None`` without either."""
    whole = flight_arrays(log, phase=None)
    keep = np.array([phase is None or t.get("phase", "mission") == phase for t in log.ticks])
    if whole.estimate_ne_m is not None and whole.estimate_sigma_m is not None:
        assert whole.estimate_vel_ne_m_s is not None
        track = TargetTrack(whole.t_s, whole.estimate_ne_m, whole.estimate_vel_ne_m_s, whole.estimate_sigma_m, "log")
    elif offline and whole.target_range_m is not None and np.isfinite(whole.target_range_m).any():
        track = replay_target_estimates(whole, localizer_params(log))
    else:
        return None
    return TargetTrack(track.t_s[keep], track.ne_m[keep], track.vel_ne_m_s[keep], track.sigma_m[keep], track.source)


def localization_error_m(arr: FlightArrays, track: TargetTrack) -> NDArray[np.float64]:
    """Horizontal distance estimate -> true body, per tick (NaN without an estimate or a truth)."""
    if arr.target_ned_m is None:
        return np.full(len(arr.t_s), np.nan)
    return np.linalg.norm(track.ne_m - arr.target_ned_m[:, :2], axis=1)
