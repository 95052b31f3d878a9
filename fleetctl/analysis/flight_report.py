"""Everything ``fleetctl report`` shows, computed from a flight log: :func:`analyze`.

The numbers come from :func:`fleetctl.analysis.metrics.summarize` (the same as the end-of-flight
summary) plus each pair's distance against its equilibrium value. "Steady" is the last
``window_s`` seconds of the mission phase, or its last third when that is shorter
(:func:`fleetctl.analysis.metrics.steady_span_s`); positions are the simulator's truth when the log has
it, else the GNSS fixes. The body's track is the logged one, or recomputed from the log's ranges
(:mod:`fleetctl.analysis.target_estimates`). :mod:`fleetctl.analysis.report` prints it,
:mod:`fleetctl.analysis.figures` draws it, ``bench/scenarios.py`` tabulates it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fleetctl.analysis.arrays import FlightArrays, flight_arrays, pair_distances_m
from fleetctl.analysis.body_path import BodyPath
from fleetctl.analysis.departures import vehicle_ids
from fleetctl.analysis.formation_error import expected_pair_distances_m
from fleetctl.analysis.logged_config import logged_config
from fleetctl.analysis.metrics import FlightSummary, SummaryWindows, summarize
from fleetctl.analysis.target_estimates import TargetTrack, target_track
from fleetctl.flightlog import FlightLog

__all__ = [
    "LOCALIZATION_SETTLE_S", "SETTLE_S", "WINDOW_S", "FlightReport", "PairRow",
    "analyze", "describe_flight", "vehicle_ids",
]

WINDOW_S = 10.0  # "steady": the last this many seconds of the mission (or its last third, if shorter)
SETTLE_S = 15.0  # tracking error maximum: after this much of the mission
LOCALIZATION_SETTLE_S = 20.0  # localization error: after this much of the mission
LAST_TICKS_S = 1.0  # a mission with no steady state: its pairs are matched to their roles over its last second


@dataclass(frozen=True)
class PairRow:
    a: str
    b: str
    role: str  # "side", "diagonal" ("diagonal 1", "diagonal 2", ... with more than one length)
    expected_m: float  # eq. 4.10 (N = 4) or the regular N-gon
    mean_m: float  # steady
    worst_error_m: float  # steady, max |distance - expected|
    k: int  # its column in ``pair_distances_m``'s pairs (``triu_indices`` order of every vehicle)


@dataclass(frozen=True)
class FlightReport:
    log: FlightLog
    summary: FlightSummary
    mission: FlightArrays  # the mission phase
    whole: FlightArrays  # every tick
    in_mission: NDArray[np.bool_]  # per tick of ``whole``
    pairs: list[PairRow]  # the per-pair table's: the steady state's (none without one)
    target: TargetTrack | None  # over every tick; None without ranges or a logged estimate
    min_separation_pair: tuple[str, str] | None
    drawn_pairs: list[PairRow] = field(default_factory=list)  # the figures': ``pairs``, else the last second's

    @property
    def ids(self) -> list[str]:
        return vehicle_ids(self.log)

    @property
    def expected_m(self) -> NDArray[np.float64]:
        return self.summary.expected_distances_m


def describe_flight(log: FlightLog) -> str:
    """One line: the mission (a goto's goal), the backend, the simulator's case, when, how many ticks."""
    h = log.header
    goal, sim = h.get("goal") or {}, h.get("sim") or {}
    what = f"{h.get('mode')}" + (f" to {goal['lat']:.7f}, {goal['lon']:.7f}" if "lat" in goal else "")
    what += f" on {h.get('backend')}"
    if sim:  # scenario "hover": the body stands still, or there is none to track
        body = f", body {sim.get('scenario')}" if sim.get("scenario") not in (None, "hover") else ""
        what += f"{body}, start {sim.get('start')}, seed {sim.get('seed')}"
    return f"{what}; started {h.get('started')}; {len(log.ticks)} ticks"


def _roles(expected: NDArray[np.float64]) -> list[str]:
    lengths = np.unique(np.round(expected, 6))
    names = ["side"] + (["diagonal"] if len(lengths) == 2 else [f"diagonal {k}" for k in range(1, len(lengths))])
    return [names[int(np.argmin(np.abs(lengths - e)))] for e in expected]


def _judged_formation(
    summary: FlightSummary, mission: FlightArrays, ids: list[str]
) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """The vehicles of the per-pair table and its ticks: the last stretch the summary judged (for a
    fleet that never changed, every vehicle over the steady window); with none judged (re-forming
    to the end), the vehicles in the formation at the mission's last tick over the steady window
    (no tick when the mission had no steady state)."""
    mission_t = mission.t_s - mission.t_s[0]
    if summary.formation_stretches:
        last = summary.formation_stretches[-1]
        members = np.array([ids.index(v) for v in last.vehicles], dtype=np.intp)
        return members, (mission_t >= last.start_s - 1e-9) & (mission_t <= last.end_s + 1e-9)
    active = mission.active if mission.active is not None else np.ones(mission.pos_ned_m.shape[:2], bool)
    steady = mission.t_s >= mission.t_s[-1] - summary.steady_s if summary.has_steady_state else mission.t_s < 0
    return np.flatnonzero(active[-1]), steady


def analyze(log: FlightLog, window_s: float = WINDOW_S, body: BodyPath | None = None) -> FlightReport:
    """Everything the report shows, from a flight log (and ``body``'s true path from outside it, if
    given). ``ValueError``: no mission phase."""
    windows = SummaryWindows(window_s=window_s, settle_s=SETTLE_S, localization_settle_s=LOCALIZATION_SETTLE_S)
    summary = summarize(log, windows, offline_localization=True, body=body)
    mission = flight_arrays(log, body=body)
    whole = flight_arrays(log, phase=None, body=body)
    in_mission = np.array([t.get("phase", "mission") == "mission" for t in log.ticks])
    ids = vehicle_ids(log)
    members, ticks = _judged_formation(summary, mission, ids)
    pairs = _pair_rows(log, mission, members, ticks)
    drawn = pairs or _pair_rows(log, mission, members, mission.t_s >= mission.t_s[-1] - LAST_TICKS_S)
    sep_pair = None
    wi, wj, wdist = pair_distances_m(whole)
    if len(wi):
        k_t = int(np.argmin(wdist.min(axis=1)))
        k_p = int(np.argmin(wdist[k_t]))
        sep_pair = (ids[wi[k_p]], ids[wj[k_p]])
    return FlightReport(log, summary, mission, whole, in_mission, pairs, target_track(log, phase=None), sep_pair,
                        drawn)


def _pair_rows(
    log: FlightLog, mission: FlightArrays, members: NDArray[np.intp], ticks: NDArray[np.bool_]
) -> list[PairRow]:
    """Each pair of ``members`` over the mission's ``ticks``, matched to the equilibrium lengths of
    that many vehicles in the order of their mean distances; none without ticks."""
    ids = vehicle_ids(log)
    expected = expected_pair_distances_m(len(members), logged_config(log).swarm)
    i, j, dist = pair_distances_m(mission)
    ours = np.flatnonzero(np.isin(i, members) & np.isin(j, members))
    if not (len(ours) and ticks.any()):
        return []
    mean = dist[ticks][:, ours].mean(axis=0)
    order = np.argsort(mean, kind="stable")  # the k-th shortest pair is matched to the k-th expected
    matched = np.empty(len(ours))
    matched[order] = expected
    roles = np.empty(len(ours), dtype=object)
    roles[order] = _roles(expected)
    return [
        PairRow(ids[i[k]], ids[j[k]], str(roles[q]), float(matched[q]), float(mean[q]),
                float(np.abs(dist[ticks, k] - matched[q]).max()), int(k))
        for q, k in enumerate(ours)
    ]
