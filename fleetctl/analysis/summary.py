"""The tables a person reads after a flight (rich): the end-of-flight summary and the events.

``fleetctl track`` / ``hover`` print :func:`summary_table` when the flight ends; ``fleetctl report``
prints its longer metrics table with :func:`metric_table` and the log's events with
:func:`events_table`. :data:`LEVEL_STYLE` is the colour of an event's level, here and on the live
console (:mod:`fleetctl.flight.status`).
"""

from __future__ import annotations

import math

from rich.table import Table
from rich.text import Text

from fleetctl.analysis.departures import Departure, DepartureReason
from fleetctl.analysis.metrics import MIN_AFTER_SETTLING_S, FlightSummary
from fleetctl.flightlog import FlightLog

__all__ = [
    "LEVEL_STYLE",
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


def summary_table(summary: FlightSummary, title: str) -> Table:
    """The end-of-flight table."""
    return metric_table(summary_rows(summary), title)


def steady_window(s: FlightSummary, full: str = "steady") -> str:
    """``full`` when the mission covered the steady-state window, else what was measured instead."""
    if s.steady_s >= s.window_s - 1e-9:
        return full
    return f"whole mission, {s.steady_s:.1f} s < {s.window_s:g} s"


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


def summary_rows(s: FlightSummary) -> list[tuple[str, str]]:
    """(metric, value) rows for the end-of-flight table."""
    w = steady_window(s)
    rows = [
        ("mission time", f"{s.mission_s:.1f} s"),
        *goto_rows(s),
        *formation_rows(s),
        *equilibrium_rows(s),
        (f"pair distance error ({w})", pair_error_text(s)),
        (f"sides ({w})", side_range_text(s)),
        ("min separation", f"{s.min_separation_m:.2f} m at t={s.min_separation_t_s:.1f} s"),
        (f"altitude error ({w}, max)", _m(s.altitude_error_max_m)),
    ]
    if math.isfinite(s.tracking_error_mean_m):
        shortest = s.settle_s + MIN_AFTER_SETTLING_S
        settled = _m(s.tracking_error_max_after_m) if s.settled else f"- (mission shorter than {shortest:g} s)"
        rows += [
            (f"tracking error ({w}, mean)", f"{s.tracking_error_mean_m:.3f} m"),
            ("tracking error (max after settling)", settled),
            ("tracking error (final)", f"{s.tracking_error_final_m:.3f} m"),
        ]
    if math.isfinite(s.heading_error_mean_deg):
        rows.append((f"heading error ({w}, mean)", f"{s.heading_error_mean_deg:.1f} deg"))
    if s.localization_source:
        rows.append(
            (
                "target localization error" + ("" if s.localization_settled else " (whole mission)"),
                f"mean {s.localization_error_mean_m:.3f} m, p95 {s.localization_error_p95_m:.3f} m, "
                f"max {s.localization_error_max_m:.3f} m; {s.localization_within_05_pct:.1f} % within 0.5 m",
            )
        )
    rows.append(("loop late p50 / p99 / max", f"{s.late_ms_p50:.2f} / {s.late_ms_p99:.2f} / {s.late_ms_max:.2f} ms"))
    rows.append(("compute p99", f"{s.compute_ms_p99:.2f} ms"))
    return rows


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
