"""The tables a person reads after a flight (rich): the end-of-flight summary and the events.

One renderer, :func:`summary_rows`, makes the rows of a :class:`FlightSummary`: ``fleetctl track`` /
``hover`` print them (:func:`summary_table`) when the flight ends; ``fleetctl report`` prints them
with the rows only the log tells (a :class:`ReportContext`), and the log's events with
:func:`events_table`. :data:`LEVEL_STYLE` is the colour of an event's level, here and on the live
console (:mod:`fleetctl.flight.status`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rich.table import Table
from rich.text import Text

from fleetctl.analysis.departures import Departure, DepartureReason
from fleetctl.analysis.metrics import MIN_AFTER_SETTLING_S, FlightSummary
from fleetctl.flightlog import FlightLog

__all__ = [
    "LEVEL_STYLE",
    "ReportContext",
    "departure_rows",
    "departure_text",
    "equilibrium_rows",
    "events_table",
    "formation_rows",
    "goto_rows",
    "metric_table",
    "pair_error_text",
    "side_range_text",
    "steady_window",
    "summary_rows",
    "summary_table",
]

LEVEL_STYLE = {"info": "cyan", "warning": "yellow", "error": "bold red"}


def metric_table(rows: list[tuple[str, str]], title: str) -> Table:
    """A two-column table, metric and value."""
    table = Table(title=title)
    table.add_column("metric")
    table.add_column("value", justify="right")
    for name, value in rows:
        table.add_row(name, value)
    return table


def summary_table(summary: FlightSummary, title: str, context: ReportContext | None = None) -> Table:
    """The end-of-flight table, and with ``context`` the report's metrics table."""
    return metric_table(summary_rows(summary, context), title)


def steady_window(s: FlightSummary, of: str = "") -> str:
    """The steady state as a row's label: ``last 10 s`` (``of`` appended), ``last 3.3 s`` of a 10 s
    mission, or why there is none (``FlightSummary.steady_label``)."""
    return s.steady_label(f"last {s.steady_s:g} s{of}")


def goto_rows(s: FlightSummary) -> list[tuple[str, str]]:
    """The goto result: arrival, final distance, the path against the straight line."""
    g = s.goto
    if g is None:
        return []
    if g.arrived:
        arrival = f"{g.time_to_arrive_s:.1f} s after the mission began (within {g.arrival_radius_m:g} m)"
    else:
        arrival = (f"not arrived (within {g.arrival_radius_m:g} m for {g.arrival_hold_s:g} s); "
                   f"closest {g.closest_distance_m:.2f} m")
    return [
        ("goal", f"{g.goal_lat_deg:.7f}, {g.goal_lon_deg:.7f}"),
        ("time to arrive", arrival),
        ("final distance to the goal", f"{g.final_distance_m:.3f} m"),
        ("path length of the centre", f"{g.path_length_m:.1f} m (straight line {g.start_distance_m:.1f} m)"),
    ]


def departure_text(d: Departure) -> str:
    """When (mission time) and why a vehicle left the formation."""
    if d.mission_t_s < 0:
        when = f"in the {d.phase}, {d.t_s:.1f} s into the flight"
    else:
        when = f"at {d.mission_t_s:.1f} s" + ("" if d.phase == "mission" else f", in the {d.phase} phase")
    why = d.event_text if d.reason is DepartureReason.OTHER else d.reason.value
    return f"{when}: {why}"


def departure_rows(s: FlightSummary) -> list[tuple[str, str]]:
    """One row per vehicle that left the formation: when and why."""
    return [(f"{d.vehicle} left the formation", departure_text(d)) for d in s.departures]


def _equilibrium(expected: tuple[float, ...] | list[float]) -> str:
    return f"{expected[0]:.3f} m / {expected[-1]:.3f} m" if len(expected) else "-"


def equilibrium_rows(s: FlightSummary, label: str = "equilibrium side / diagonal") -> list[tuple[str, str]]:
    """The equilibrium judged against: the fleet's, or, for a formation that changed, that of each
    number of vehicles the steady state was judged on."""
    if not s.formation_changed:
        return [(label, _equilibrium(list(s.expected_distances_m)))]
    counts = {len(st.vehicles): st.expected_distances_m for st in s.formation_stretches}
    return [(f"{label} ({n} vehicles)", _equilibrium(exp)) for n, exp in counts.items()]


def formation_rows(s: FlightSummary) -> list[tuple[str, str]]:
    """A formation that changed: who left, when and why, and which vehicles the steady state was
    judged on (none for a fleet that never changed)."""
    if not s.formation_changed:
        return []
    judged = "; ".join(f"{', '.join(st.vehicles)} ({len(st.vehicles)} vehicles) {st.start_s:.1f} .. {st.end_s:.1f} s"
                       for st in s.formation_stretches)
    skipped = f"{s.reform_s:g} s after each change (re-forming) and {s.before_change_s:g} s before it not judged"
    return [*departure_rows(s), (f"formation judged ({steady_window(s)})", f"{judged or 'none'}; {skipped}")]


def pair_error_text(s: FlightSummary, digits: int = 3) -> str:
    """Mean and worst pair distance error, or why there is none."""
    if not math.isfinite(s.distance_error_mean_m):
        return "- (no tick of the steady state with two vehicles in formation, re-forming excluded)"
    return f"mean {s.distance_error_mean_m:.{digits}f} m, worst {s.distance_error_max_m:.{digits}f} m"


def side_range_text(s: FlightSummary) -> str:
    """The shortest and longest of the formation's sides (its n' shortest pairs) in the steady state."""
    low, high = s.side_range_m
    return f"{low:.3f} .. {high:.3f} m" if math.isfinite(low) else "-"


@dataclass(frozen=True, slots=True)
class ReportContext:
    """What ``fleetctl report`` knows of a flight beyond its :class:`FlightSummary` (from the log and
    ``analysis/flight_report.py``); the end-of-flight table has none of it."""

    positions_from: str  # "simulator truth" or "GNSS fixes"
    body_from: str  # where the body's path came from; "" for a flight without one
    mission_t_s: tuple[float, float]  # the mission's first and last tick, flight time
    min_separation_pair: tuple[str, str] | None
    h_des_m: float
    target_estimated: bool  # a body was estimated (an estimate or its truth may be missing)
    logged_ticks: int
    law_rows: tuple[tuple[str, str], ...] = ()  # the feed-forward law's share of ticks
    response_rows: tuple[tuple[str, str], ...] = ()  # the first-order fit of the velocity response


def summary_rows(s: FlightSummary, context: ReportContext | None = None) -> list[tuple[str, str]]:
    """(metric, value) rows of a flight: the end-of-flight table's, and with ``context`` the report's."""
    c = context
    rows: list[tuple[str, str]] = []
    if c is not None:
        rows.append(("positions from", c.positions_from))
        rows += [("body from", c.body_from)] if c.body_from else []
    span = f" (t = {c.mission_t_s[0]:.2f} .. {c.mission_t_s[1]:.2f} s)" if c is not None else ""
    rows += [("mission time", f"{s.mission_s:.1f} s{span}"), *goto_rows(s), *_formation_judged_rows(s, c)]
    w = steady_window(s)
    against = f" vs {c.h_des_m:g} m" if c is not None else ""
    rows.append((f"altitude error{against}, {w}",
                 f"mean {_m(s.altitude_error_mean_m)}, max {_m(s.altitude_error_max_m)}"))
    if s.has_body_truth or math.isfinite(s.tracking_error_mean_m):
        rows += [
            (f"tracking error, {w}", f"mean {s.tracking_error_mean_m:.3f} m, RMS {s.tracking_error_rms_m:.3f} m"),
            (f"tracking error, max after {s.settle_s:g} s",
             _m(s.tracking_error_max_after_m) if s.settled else f"- (the mission lasted {s.mission_s:.1f} s)"),
            ("tracking error, final", _m(s.tracking_error_final_m)),
        ]
    elif s.tracked:  # a real flight: the body's path is known only outside the log
        rows.append(("tracking error", "unknown: no truth of the body in the log "
                                       "(fleetctl report LOG --body-path TRUTH.jsonl judges it)"))
    rows += list(c.law_rows) if c is not None else []
    if math.isfinite(s.heading_error_mean_deg):
        rows.append((f"heading error, {w}",
                     f"mean {s.heading_error_mean_deg:.2f} deg, max {s.heading_error_max_deg:.2f} deg "
                     f"({s.heading_error_ticks} vehicle ticks)"))
    rows += _localization_rows(s, c)
    rows += list(c.response_rows) if c is not None else []
    missed = f"{s.missed_ticks} of {c.logged_ticks + s.missed_ticks}" if c is not None else f"{s.missed_ticks}"
    return [
        *rows,
        ("loop late p50 / p99 / max", _late_text(s)),
        ("loop compute p99", f"{s.compute_ms_p99:.3f} ms"),
        ("missed ticks", missed),
    ]


def _late_text(s: FlightSummary) -> str:
    """How late the control loop's ticks were; "none late" rather than a row of zeros that reads as
    unmeasured (the lockstep simulator's ticks are never late)."""
    if not s.late_ms_max > 0.0:
        return "none late"
    return f"{s.late_ms_p50:.3f} / {s.late_ms_p99:.3f} / {s.late_ms_max:.3f} ms"


def _formation_judged_rows(s: FlightSummary, c: ReportContext | None) -> list[tuple[str, str]]:
    """The formation against its equilibrium (eq. 4.10 for four vehicles), the closest pair."""
    exp = s.expected_distances_m
    if not len(exp):
        return []
    n = round((1 + math.sqrt(1 + 8 * len(exp))) / 2)  # n (n - 1) / 2 pairs
    rule = "eq. 4.10" if n == 4 else f"regular {n}-gon"
    pair = c.min_separation_pair if c is not None else None
    where = f" ({pair[0]}-{pair[1]})" if pair else ""
    w = steady_window(s)
    return [
        *formation_rows(s),
        *equilibrium_rows(s, "equilibrium side / diagonal" + ("" if s.formation_changed else f" ({rule})")),
        (f"pair distance error, {w}", pair_error_text(s)),
        (f"sides, {w}", side_range_text(s)),
        ("min separation, whole flight", f"{s.min_separation_m:.3f} m at t = {s.min_separation_t_s:.2f} s{where}"),
    ]


def _localization_rows(s: FlightSummary, c: ReportContext | None) -> list[tuple[str, str]]:
    """The target's estimate against the body's truth, and how it was made."""
    if not s.localization_source:
        if c is not None and c.target_estimated:
            unknown = "no truth of the body in the log: error unknown"
            return [("target estimate", "no estimate during the mission" if s.has_body_truth else unknown)]
        return []
    how = "logged" if s.localization_source == "log" else "computed from the log's ranges (none logged)"
    shortest = s.localization_settle_s + MIN_AFTER_SETTLING_S
    after = (f"after {s.localization_settle_s:g} s" if s.localization_settled
             else f"whole mission ({s.mission_s:.1f} s < {shortest:g} s)")
    return [
        ("target estimate", how),
        (f"localization error, {after}",
         f"mean {s.localization_error_mean_m:.3f} m, p95 {s.localization_error_p95_m:.3f} m, "
         f"max {s.localization_error_max_m:.3f} m"),
        ("localization within 0.5 m", f"{s.localization_within_05_pct:.1f} % of ticks"),
    ]


def events_table(log: FlightLog) -> Table:
    """Every event of the log: time, level, vehicle, text."""
    table = Table(title=f"events ({len(log.events)})")
    for col in ("t s", "level", "vehicle", "text"):
        table.add_column(col, justify="right" if col == "t s" else "left")
    for e in log.events:
        level = str(e.get("level"))
        table.add_row(
            f"{e.get('t', math.nan):.2f}",
            Text(level, style=LEVEL_STYLE.get(level, "")),
            e.get("vehicle") or "-",
            str(e.get("text")),
        )
    return table


def _m(x: float) -> str:
    return f"{x:.3f} m" if math.isfinite(x) else "-"
