"""Numbers that say how a flight went, computed from its flight log.

Positions come from the simulator's ``truth`` when the log has it, else from the vehicles' GNSS
fixes in the local frame of the log's origin (:mod:`fleetctl.analysis.arrays`). Which ticks each
number is taken over is :mod:`fleetctl.analysis.summary_windows`. The end-of-flight summary,
``fleetctl report`` and the tests use these; :mod:`fleetctl.analysis.summary` renders them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fleetctl.analysis.arrays import FlightArrays, flight_arrays, pair_distances_m, tracking_error_m
from fleetctl.analysis.body_path import BodyPath
from fleetctl.analysis.departures import Departure, departures, vehicle_ids
from fleetctl.analysis.formation_error import (
    REFORM_S,
    FormationErrors,
    FormationStretch,
    change_times_s,
    expected_pair_distances_m,
    formation_errors,
    judged_ticks,
)
from fleetctl.analysis.goto_result import GotoResult, goto_result
from fleetctl.analysis.logged_config import logged_config
from fleetctl.analysis.summary_windows import (
    MIN_AFTER_SETTLING_S,
    MIN_HEADING_S,
    MIN_STEADY_MISSION_S,
    SummaryWindows,
    lasts_past,
    steady_span_s,
)
from fleetctl.analysis.target_estimates import localization_error_m, target_track
from fleetctl.config import FleetConfig
from fleetctl.control.yaw import desired_heading_deg, wrap_deg
from fleetctl.flightlog import FlightLog

__all__ = [
    "MIN_AFTER_SETTLING_S",
    "MIN_HEADING_S",
    "MIN_STEADY_MISSION_S",
    "FlightSummary",
    "SummaryWindows",
    "expected_pair_distances_m",
    "lasts_past",
    "missed_ticks",
    "steady_span_s",
    "summarize",
]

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
    heading_error_mean_deg: float  # steady state, against the tracking velocity, when above v_th (MIN_HEADING_S)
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
    heading_error_ticks: int = 0  # ticks x vehicles of the steady state above v_th, the heading error's samples
    # the windows asked for and what the mission allowed
    window_s: float = 10.0  # steady state: the last this many seconds of the mission (steady_span_s)
    steady_s: float = 10.0  # ... the same; 0 when the mission was too short to have one
    window_asked_s: float = 10.0  # the steady window asked for (SummaryWindows.window_s)
    settle_s: float = 15.0  # the tracking error's maximum is taken after this much of the mission
    localization_settle_s: float = 20.0  # the localization error after this much (else the whole mission)
    localization_settled: bool = True  # False: the mission was shorter, its error is over all of it
    has_body_truth: bool = False  # the simulator's truth of the reference body is in the log
    tracked: bool = False  # a track flight: a tracking error is asked for, truth or not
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
    def has_steady_state(self) -> bool:
        return self.steady_s > 0.0

    def steady_label(self, full: str = "steady") -> str:
        """What the steady numbers are over: ``full`` (``"last 10 s"``), or why there are none."""
        if self.has_steady_state:
            return full
        return f"no steady state: the mission lasted {self.mission_s:.1f} s < {MIN_STEADY_MISSION_S:g} s"

    @property
    def settled(self) -> bool:
        """The mission lasted ``MIN_AFTER_SETTLING_S`` longer than ``settle_s``: there is a "max after settling"."""
        return lasts_past(self.mission_s, self.settle_s)


def missed_ticks(log: FlightLog) -> int:
    """Ticks the loop skipped to keep its schedule, from the gaps between logged tick times."""
    rate = logged_config(log).mission.rate_hz
    t = np.array([tick["t"] for tick in log.ticks], float)
    if len(t) < 2:
        return 0
    steps = np.rint(np.diff(t) * rate).astype(int)
    return int(np.sum(np.maximum(steps - 1, 0)))


@dataclass(frozen=True)
class _Flight:
    """What every part of the summary reads: the mission's arrays, every tick's, the steady ticks."""

    log: FlightLog
    config: FleetConfig
    mission: FlightArrays
    whole: FlightArrays
    ids: list[str]
    steady: NDArray[np.bool_]  # per mission tick
    steady_s: float

    @property
    def t(self) -> NDArray[np.float64]:
        return self.mission.t_s

    @property
    def mission_s(self) -> float:
        return float(self.t[-1] - self.t[0])


def summarize(
    log: FlightLog,
    windows: SummaryWindows | None = None,
    offline_localization: bool = False,
    body: BodyPath | None = None,
) -> FlightSummary:
    """The flight's numbers over ``windows`` (default :class:`SummaryWindows`); the formation's over
    its vehicles at each tick, not ``reform_s`` after each change of them nor ``before_change_s``
    before it (``analysis/formation_error.py``). Localization error: from the logged
    ``target_estimate``, or with ``offline_localization`` replayed from the log's ranges when it
    has none (needs the truth: the simulator's, or ``body``'s path from outside the log, NaN where
    it has none)."""
    w = windows or SummaryWindows()
    config = logged_config(log)
    arr = flight_arrays(log, body=body)
    t = arr.t_s
    steady_s = steady_span_s(float(t[-1] - t[0]), w.window_s)
    steady = (t >= t[-1] - steady_s) if steady_s > 0 else np.zeros(len(t), bool)
    f = _Flight(log, config, arr, flight_arrays(log, phase=None, body=body), vehicle_ids(log), steady, steady_s)
    before_change_s = config.safety.link_timeout_s if w.before_change_s is None else w.before_change_s
    formation = _formation(f, w.reform_s, before_change_s)
    sep_m, sep_t_s = _min_separation(f.whole)
    heading = _heading_numbers(f)
    return FlightSummary(
        mission_s=f.mission_s,
        expected_distances_m=expected_pair_distances_m(arr.pos_ned_m.shape[1], config.swarm),
        distance_error_mean_m=formation.distance_error_mean_m,
        distance_error_max_m=formation.distance_error_max_m,
        side_range_m=formation.side_range_m,
        min_separation_m=sep_m,
        min_separation_t_s=sep_t_s,
        altitude_error_max_m=formation.altitude_error_max_m,
        heading_error_mean_deg=heading["heading_error_mean_deg"],
        late_ms_p50=float(np.percentile(arr.late_ms, 50)),
        late_ms_p99=float(np.percentile(arr.late_ms, 99)),
        late_ms_max=float(arr.late_ms.max()),
        compute_ms_p99=float(np.percentile(arr.compute_ms, 99)),
        altitude_error_mean_m=formation.altitude_error_mean_m,
        heading_error_max_deg=heading["heading_error_max_deg"],
        heading_error_ticks=int(heading["heading_error_ticks"]),
        missed_ticks=missed_ticks(log),
        window_s=steady_s,
        steady_s=steady_s,
        window_asked_s=w.window_s,
        settle_s=w.settle_s,
        localization_settle_s=w.localization_settle_s,
        has_body_truth=arr.target_ned_m is not None,
        tracked=log.header.get("mode") == "track",
        goto=goto_result(log, arr),
        departures=tuple(departures(log, f.ids, float(t[0]))),
        formation_stretches=formation.stretches,
        reform_s=w.reform_s,
        before_change_s=before_change_s,
        **_tracking_numbers(f, w.settle_s),
        **_localization_numbers(f, w.localization_settle_s, offline_localization),
    )


def _formation(f: _Flight, reform_s: float, before_change_s: float) -> FormationErrors:
    """The pair distance, side and altitude errors of the steady ticks that are judged."""
    assert f.whole.active is not None
    changes = change_times_s(f.whole.t_s, f.whole.active)
    judged = f.steady & judged_ticks(f.t, changes, reform_s, before_change_s)
    return formation_errors(f.mission, judged, f.config.swarm, f.ids, float(f.t[0]))


def _min_separation(whole: FlightArrays) -> tuple[float, float]:
    """The closest two vehicles came over every tick, horizontally, and when (inf for one vehicle)."""
    _, _, dist = pair_distances_m(whole)
    sep = dist.min(axis=1) if dist.shape[1] else np.full(len(whole.t_s), math.inf)
    k = int(np.argmin(sep))
    return float(sep[k]), float(whole.t_s[k])


def _tracking_numbers(f: _Flight, settle_s: float) -> dict[str, float]:
    """Centre to the body's truth: mean and RMS over the steady state, max after ``settle_s``, final."""
    out = {"tracking_error_mean_m": math.nan, "tracking_error_rms_m": math.nan,
           "tracking_error_max_after_m": math.nan, "tracking_error_final_m": math.nan}
    if f.mission.target_ned_m is None:
        return out
    err = tracking_error_m(f.mission)
    known = np.isfinite(err)  # a body path from outside the log may not cover every tick
    steady = f.steady & known
    if steady.any():
        out["tracking_error_mean_m"] = float(err[steady].mean())
        out["tracking_error_rms_m"] = float(np.sqrt(np.mean(err[steady] ** 2)))
    after = (f.t - f.t[0] >= settle_s) & known
    if lasts_past(f.mission_s, settle_s) and after.any():
        out["tracking_error_max_after_m"] = float(err[after].max())
    if known.any():
        out["tracking_error_final_m"] = float(err[known][-1])
    return out


def _localization_numbers(f: _Flight, settle_s: float, offline: bool) -> dict[str, Any]:
    """The body's estimate against its truth after ``settle_s`` of the mission (all of a mission
    too short to settle, and said so); nothing without an estimate or a truth."""
    out: dict[str, Any] = {}
    late = f.t - f.t[0] >= settle_s
    if not lasts_past(f.mission_s, settle_s):
        late, out["localization_settled"] = np.ones(len(f.t), bool), False
    target = target_track(f.log, offline=offline) if f.mission.target_ned_m is not None else None
    if target is None:
        return out
    err = localization_error_m(f.mission, target)[late]
    seen = err[np.isfinite(err)]
    if seen.size:
        out |= {
            "localization_source": target.source,
            "localization_error_mean_m": float(seen.mean()),
            "localization_error_p95_m": float(np.percentile(seen, 95)),
            "localization_error_max_m": float(seen.max()),
            "localization_within_05_pct": 100.0 * float(np.mean(np.nan_to_num(err, nan=np.inf) <= 0.5)),
        }
    return out


def _heading_numbers(f: _Flight) -> dict[str, float]:
    """|heading - the tracking direction| (eq. 4.16-4.18) over the steady ticks whose tracking speed
    is v_th or more; NaN with fewer than :data:`MIN_HEADING_S` of such ticks."""
    speed = np.linalg.norm(f.mission.track_ne_m_s, axis=1)
    turning = f.steady & (speed >= f.config.yaw.v_th)
    ticks = int(turning.sum())
    out = {"heading_error_mean_deg": math.nan, "heading_error_max_deg": math.nan,
           "heading_error_ticks": float(ticks * f.mission.heading_deg.shape[1])}
    if ticks < MIN_HEADING_S * f.config.mission.rate_hz:
        return out
    desired = np.array([desired_heading_deg(v) for v in f.mission.track_ne_m_s[turning]])
    err = np.abs(wrap_deg(f.mission.heading_deg[turning] - desired[:, None]))
    out["heading_error_mean_deg"] = float(np.nanmean(err))
    out["heading_error_max_deg"] = float(np.nanmax(err))
    return out
