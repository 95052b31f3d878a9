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

from fleetctl.analysis.metrics import MIN_AFTER_SETTLING_S, FlightSummary
from fleetctl.flightlog import FlightLog

__all__ = ["LEVEL_STYLE", "events_table", "goto_rows", "metric_table", "steady_window", "summary_rows", "summary_table"]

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


def summary_rows(s: FlightSummary) -> list[tuple[str, str]]:
    """(metric, value) rows for the end-of-flight table."""
    exp = s.expected_distances_m
    w = steady_window(s)
    rows = [
        ("mission time", f"{s.mission_s:.1f} s"),
        *goto_rows(s),
        ("equilibrium side / diagonal", f"{exp[0]:.3f} m / {exp[-1]:.3f} m" if len(exp) else "-"),
        (f"pair distance error ({w})", f"mean {s.distance_error_mean_m:.3f} m, worst {s.distance_error_max_m:.3f} m"),
        (f"sides ({w})", f"{s.side_range_m[0]:.3f} .. {s.side_range_m[1]:.3f} m"),
        ("min separation", f"{s.min_separation_m:.2f} m at t={s.min_separation_t_s:.1f} s"),
        (f"altitude error ({w}, max)", f"{s.altitude_error_max_m:.3f} m"),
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
