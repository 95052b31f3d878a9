"""Numbers that say how a flight went, computed from its flight log.

Positions come from the simulator's ``truth`` when the log has it, else from the vehicles' GNSS
fixes in the local frame of the log's origin (:mod:`fleetctl.analysis.arrays`). "Steady state" is
the last ``window_s`` seconds of the mission phase. A mission shorter than a window is measured over
all of it, and the summary says so (``steady_s``, ``settled``, ``localization_settled``): a 5.8 s
mission has no "last 10 s". A window after a settling time needs ``MIN_AFTER_SETTLING_S`` of mission
after it: a 20.0 s mission has one tick after 20 s, and one tick's error is no mean, p95 or max.
The end-of-flight summary, ``fleetctl report`` and the tests use
these; :mod:`fleetctl.analysis.summary` renders them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fleetctl.analysis.arrays import flight_arrays, pair_distances_m, tracking_error_m
from fleetctl.analysis.body_path import BodyPath
from fleetctl.analysis.departures import Departure, departures, vehicle_ids
from fleetctl.analysis.formation_error import (
    REFORM_S,
    FormationStretch,
    change_times_s,
    expected_pair_distances_m,
    formation_errors,
    judged_ticks,
)
from fleetctl.analysis.goto_result import GotoResult, goto_result
from fleetctl.analysis.target_estimates import localization_error_m, target_track
from fleetctl.control.yaw import desired_heading_deg, wrap_deg
from fleetctl.flightlog import FlightLog

__all__ = [
    "MIN_AFTER_SETTLING_S",
    "FlightSummary",
    "expected_pair_distances_m",
    "lasts_past",
    "missed_ticks",
    "summarize",
]

MIN_AFTER_SETTLING_S = 1.0


def lasts_past(mission_s: float, settle_s: float) -> bool:
    """The mission has a window after ``settle_s`` to measure: ``MIN_AFTER_SETTLING_S`` of it or more."""
    return mission_s >= settle_s + MIN_AFTER_SETTLING_S


@dataclass(frozen=True)
class FlightSummary:
    mission_s: float
    expected_distances_m: NDArray[np.float64]  # sorted pair distances of the formation at rest (the law's)
    distance_error_mean_m: float  # steady state: mean |sorted pair distance - expected|
    distance_error_max_m: float
    side_range_m: tuple[float, float]  # steady state: min and max of the N shortest pairs
    min_separation_m: float  # whole flight, horizontal
    min_separation_t_s: float
    altitude_error_max_m: float  # steady state, |h - h_des|
    tracking_error_mean_m: float  # steady state, centre to body (truth); NaN without a body
    tracking_error_max_after_m: float  # after the settling time
    tracking_error_final_m: float
    heading_error_mean_deg: float  # steady state, against the tracking velocity, when above v_th
    late_ms_p50: float
    late_ms_p99: float
    late_ms_max: float
    compute_ms_p99: float
    # added for fleetctl report; defaults keep older constructions valid
    tracking_error_rms_m: float = math.nan  # steady state
    altitude_error_mean_m: float = math.nan  # steady state
    heading_error_max_deg: float = math.nan  # steady state, when above v_th
    missed_ticks: int = 0
    localization_source: str = ""  # "log", "offline" or "" (no estimate or no truth)
    localization_error_mean_m: float = math.nan  # after localization_settle_s of the mission, vs the truth
    localization_error_p95_m: float = math.nan
    localization_error_max_m: float = math.nan
    localization_within_05_pct: float = math.nan  # ticks with an estimate within 0.5 m of the truth, %
    # the windows asked for and what the mission allowed
    window_s: float = 10.0  # steady state asked: the last this many seconds
    steady_s: float = 10.0  # ... measured over this long (the whole mission, when shorter)
    settle_s: float = 15.0  # the tracking error's maximum is taken after this much of the mission
    localization_settle_s: float = 20.0  # the localization error after this much (else the whole mission)
    localization_settled: bool = True  # False: the mission was shorter, its error is over all of it
    has_body_truth: bool = False  # the simulator's truth of the reference body is in the log
    goto: GotoResult | None = None  # goto flights: time to arrive, final distance, path length
    # a formation that changed (analysis/formation_error.py, analysis/departures.py): the pair
    # distance, side and altitude errors above are over the vehicles in the formation at each tick,
    # against the equilibrium of that many, and not for reform_s after each change
    departures: tuple[Departure, ...] = ()  # each vehicle's exit from the formation: when, why
    formation_stretches: tuple[FormationStretch, ...] = ()  # the steady window's judged runs, one set of vehicles each
    reform_s: float = REFORM_S  # the re-forming transient not judged after each change
    before_change_s: float = 1.0  # ... nor this long before it (the log's [safety] link_timeout_s)

    @property
    def formation_changed(self) -> bool:
        """A vehicle left the formation, or the steady state was judged on fewer than all of them."""
        n = len(self.expected_distances_m)
        return bool(self.departures) or any(len(st.expected_distances_m) != n for st in self.formation_stretches)

    @property
    def settled(self) -> bool:
        """The mission lasted ``MIN_AFTER_SETTLING_S`` longer than ``settle_s``: there is a "max after settling"."""
        return lasts_past(self.mission_s, self.settle_s)


def missed_ticks(log: FlightLog) -> int:
    """Ticks the loop skipped to keep its schedule, from the gaps between logged tick times."""
    rate = float(((log.header.get("config") or {}).get("mission") or {}).get("rate_hz", 20.0))
    t = np.array([tick["t"] for tick in log.ticks], float)
    if len(t) < 2:
        return 0
    steps = np.rint(np.diff(t) * rate).astype(int)
    return int(np.sum(np.maximum(steps - 1, 0)))


def summarize(
    log: FlightLog,
    window_s: float = 10.0,
    settle_s: float = 15.0,
    localization_settle_s: float = 20.0,
    offline_localization: bool = False,
    body: BodyPath | None = None,
    reform_s: float = REFORM_S,
    before_change_s: float | None = None,
) -> FlightSummary:
    """The flight's numbers; the formation's over its vehicles at each tick, ``reform_s`` after
    each change of them and ``before_change_s`` before it (None: the log's ``[safety]
    link_timeout_s``; ``analysis/formation_error.py``). Localization error: from the logged
    ``target_estimate``, or with ``offline_localization`` replayed from the log's ranges when it
    has none (needs the truth: the simulator's, or ``body``'s path from outside the log, NaN where
    it has none)."""
    arr = flight_arrays(log, body=body)
    cfg = log.header["config"]
    sw, yaw = cfg["swarm"], cfg["yaw"]
    n = arr.pos_ned_m.shape[1]
    expected = expected_pair_distances_m(n, sw)
    t = arr.t_s
    steady = t >= t[-1] - window_s
    whole = flight_arrays(log, phase=None, body=body)
    ids = vehicle_ids(log)
    assert whole.active is not None
    if before_change_s is None:
        before_change_s = float((cfg.get("safety") or {}).get("link_timeout_s", 1.0))
    judged = steady & judged_ticks(t, change_times_s(whole.t_s, whole.active), reform_s, before_change_s)
    formation = formation_errors(arr, judged, sw, ids, float(t[0]))
    _, _, whole_pair = pair_distances_m(whole)
    sep = whole_pair.min(axis=1) if n > 1 else np.full(len(whole.t_s), math.inf)
    k = int(np.argmin(sep))

    track_mean = track_max = track_final = track_rms = math.nan
    if arr.target_ned_m is not None:
        track_err = tracking_error_m(arr)
        after = t - t[0] >= settle_s
        known = np.isfinite(track_err)  # a body path from outside the log may not cover every tick
        if (steady & known).any():
            track_mean = float(track_err[steady & known].mean())
            track_rms = float(np.sqrt(np.mean(track_err[steady & known] ** 2)))
        if lasts_past(t[-1] - t[0], settle_s) and (after & known).any():
            track_max = float(track_err[after & known].max())
        track_final = float(track_err[known][-1]) if known.any() else math.nan

    loc: dict[str, Any] = {}
    target = target_track(log, offline=offline_localization) if arr.target_ned_m is not None else None
    late = t - t[0] >= localization_settle_s
    if not lasts_past(t[-1] - t[0], localization_settle_s):  # too short to settle: all of it, and said so
        late, loc["localization_settled"] = np.ones(len(t), bool), False
    if target is not None:
        loc_err = localization_error_m(arr, target)[late]
        seen = loc_err[np.isfinite(loc_err)]
        if seen.size:
            loc |= {
                "localization_source": target.source,
                "localization_error_mean_m": float(seen.mean()),
                "localization_error_p95_m": float(np.percentile(seen, 95)),
                "localization_error_max_m": float(seen.max()),
                "localization_within_05_pct": 100.0 * float(np.mean(np.nan_to_num(loc_err, nan=np.inf) <= 0.5)),
            }

    speed = np.linalg.norm(arr.track_ne_m_s, axis=1)
    turning = steady & (speed >= yaw["v_th"])
    heading_mean = heading_max = math.nan
    if turning.any():
        desired = np.array([desired_heading_deg(v) for v in arr.track_ne_m_s[turning]])
        heading_err = np.abs(wrap_deg(arr.heading_deg[turning] - desired[:, None]))
        heading_mean = float(heading_err.mean())
        heading_max = float(heading_err.max())

    return FlightSummary(
        mission_s=float(t[-1] - t[0]),
        expected_distances_m=expected,
        distance_error_mean_m=formation.distance_error_mean_m,
        distance_error_max_m=formation.distance_error_max_m,
        side_range_m=formation.side_range_m,
        min_separation_m=float(sep[k]),
        min_separation_t_s=float(whole.t_s[k]),
        altitude_error_max_m=formation.altitude_error_max_m,
        tracking_error_mean_m=track_mean,
        tracking_error_max_after_m=track_max,
        tracking_error_final_m=track_final,
        heading_error_mean_deg=heading_mean,
        late_ms_p50=float(np.percentile(arr.late_ms, 50)),
        late_ms_p99=float(np.percentile(arr.late_ms, 99)),
        late_ms_max=float(arr.late_ms.max()),
        compute_ms_p99=float(np.percentile(arr.compute_ms, 99)),
        tracking_error_rms_m=track_rms,
        altitude_error_mean_m=formation.altitude_error_mean_m,
        heading_error_max_deg=heading_max,
        missed_ticks=missed_ticks(log),
        window_s=window_s,
        steady_s=float(min(window_s, t[-1] - t[0])),
        settle_s=settle_s,
        localization_settle_s=localization_settle_s,
        has_body_truth=arr.target_ned_m is not None,
        goto=goto_result(log, arr),
        departures=tuple(departures(log, ids, float(t[0]))),
        formation_stretches=formation.stretches,
        reform_s=reform_s,
        before_change_s=before_change_s,
        **loc,
    )
