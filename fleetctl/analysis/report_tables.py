"""What ``fleetctl report FLIGHT.jsonl`` prints (``commands/report.py`` writes the figures and CSV).

The numbers are :func:`fleetctl.analysis.flight_report.analyze`'s, rendered by the flight summary's
renderer (``summary.py``) with what only the log tells. The target localization error needs the
truth (simulator logs); when the log has no ``target_estimate``, the estimate is computed now from
the log's GNSS, lasers and UWB ranges with :mod:`fleetctl.estimation.localization`, as the mission
loop would have, and the table says so.

A log cut short (its last line incomplete) is read to its last complete line and the report says
so, and where it ends (which phase, when); lines in the middle that are not records are skipped and
counted. A window longer than the mission is said to be the whole mission.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
from rich.table import Table
from rich.text import Text

from fleetctl.analysis.flight_report import FlightReport, describe_flight
from fleetctl.analysis.response import velocity_response
from fleetctl.analysis.summary import ReportContext, events_table, metric_table, steady_window, summary_rows
from fleetctl.control.feedforward import FEEDFORWARD, THESIS
from fleetctl.flightlog import FlightLog

__all__ = [
    "metric_rows", "report_context", "report_parts", "tracking_law_rows", "unflown_parts", "velocity_response_rows",
]


def _body_from(target_from: str) -> str:
    return "simulator truth" if target_from == "simulator" else f"the path in {target_from} (at started + t)"


def report_context(report: FlightReport) -> ReportContext:
    """What the report's table adds to the flight's summary, from the log and the analysis."""
    log, mission = report.log, report.mission
    return ReportContext(
        positions_from="simulator truth" if mission.from_truth else "GNSS fixes",
        body_from=_body_from(mission.target_from) if mission.target_from else "",
        mission_t_s=(float(mission.t_s[0]), float(mission.t_s[-1])),
        min_separation_pair=report.min_separation_pair,
        h_des_m=float(log.header["config"]["swarm"]["h_des"]),
        target_estimated=report.target is not None,
        logged_ticks=len(log.ticks),
        law_rows=tuple(tracking_law_rows(log)),
        response_rows=tuple(velocity_response_rows(log)),
    )


def metric_rows(report: FlightReport) -> list[tuple[str, str]]:
    """The report's metrics table: the flight's summary rows, with what only the log tells."""
    return summary_rows(report.summary, report_context(report))


def velocity_response_rows(log: FlightLog) -> list[tuple[str, str]]:
    """How the vehicles followed their velocity setpoints (``analysis/response.py``)."""
    r = velocity_response(log)
    if r is None or not np.isfinite(r.tau_s).any():
        return []
    tau = r.tau_s[np.isfinite(r.tau_s)]
    spread = f" ({tau.min():.2f} .. {tau.max():.2f} over the vehicles)" if len(tau) > 1 else ""
    return [("velocity response, first-order fit", f"tau {np.median(tau):.2f} s{spread}; |command - velocity| "
             f"RMS {np.nanmedian(r.gap_rms_m_s):.2f} m/s")]


def tracking_law_rows(log: FlightLog) -> list[tuple[str, str]]:
    """A feed-forward flight: the share of mission ticks each law acted, and why the thesis law did
    (the ticks' ``track_law`` and ``track_distrust``)."""
    if ((log.header.get("config") or {}).get("track") or {}).get("law") != FEEDFORWARD:
        return []
    ticks = [t for t in log.ticks if t.get("phase") == "mission" and t.get("track_law")]
    if not ticks:
        return []
    why = Counter(str(t.get("track_distrust") or "not logged") for t in ticks if t["track_law"] == THESIS)
    fed = len(ticks) - sum(why.values())
    reasons = ", ".join(f"{reason} {100 * count / len(ticks):.1f} %" for reason, count in why.most_common())
    return [("tracking law", f"feed-forward {100 * fed / len(ticks):.1f} % of mission ticks"
             + (f"; thesis: {reasons}" if reasons else ""))]


def _phases(log: FlightLog) -> str:
    """How long each phase lasted, in order, and where the log ends."""
    spans: list[list[Any]] = []
    for tick in log.ticks:
        phase = tick.get("phase", "mission")
        if spans and spans[-1][0] == phase:
            spans[-1][2] = tick["t"]
        else:
            spans.append([phase, tick["t"], tick["t"]])
    parts = ", ".join(f"{p} {b - a:.1f} s" for p, a, b in spans)
    return f"phases: {parts}; the log ends at t = {spans[-1][2]:.2f} s, in the {spans[-1][0]} phase" if spans else ""


def _log_notes(log: FlightLog) -> list[Table | Text]:
    """What the reader could not read: an incomplete last line, corrupt lines in the middle."""
    notes: list[Table | Text] = []
    if log.truncated:
        last = log.ticks[-1] if log.ticks else None
        where = f"t = {last['t']:.2f} s, in the {last.get('phase', 'mission')} phase" if last else "its header"
        notes.append(Text(f"log truncated: its last line is incomplete (the flight was cut short, or is still "
                          f"being written); read up to its last complete line, {where}", style="yellow"))
    if log.skipped:
        shown = ", ".join(f"{n} ({why})" for n, why in log.skipped[:5]) + (", ..." if len(log.skipped) > 5 else "")
        lines = "line" if len(log.skipped) == 1 else "lines"
        notes.append(Text(f"{len(log.skipped)} corrupt {lines} skipped: {shown}", style="yellow"))
    return notes


def _pairs_window(report: FlightReport) -> str:
    """The per-pair table's ticks: the steady window, or for a formation that changed, the
    vehicles and the mission times of the stretch it judged last."""
    s = report.summary
    if s.formation_changed and s.formation_stretches:
        last = s.formation_stretches[-1]
        return f"{', '.join(last.vehicles)}, {last.start_s:.1f} .. {last.end_s:.1f} s of the mission"
    return steady_window(s, " of the mission")


def report_parts(report: FlightReport) -> list[Table | Text]:
    """What ``fleetctl report`` prints of a flight with a mission: the flight, its phases, what could not
    be read, the metrics, the formation pair by pair, the events."""
    log = report.log
    out: list[Table | Text] = [Text(f"{log.path}: {describe_flight(log)}"), Text(_phases(log)), *_log_notes(log)]
    out.append(metric_table(metric_rows(report), "flight metrics"))
    if report.pairs:
        pairs = Table(title=f"formation, {_pairs_window(report)}")
        for col in ("pair", "role", "expected m", "mean m", "worst |error| m"):
            pairs.add_column(col, justify="right" if col.endswith("m") else "left")
        for p in report.pairs:
            pairs.add_row(f"{p.a}-{p.b}", p.role, f"{p.expected_m:.3f}", f"{p.mean_m:.3f}", f"{p.worst_error_m:.3f}")
        out.append(pairs)
    out.append(events_table(log))
    return out


def unflown_parts(log: FlightLog) -> list[Table | Text]:
    """What ``fleetctl report`` prints of a flight log without a mission phase: its events."""
    return [
        Text(f"{log.path}: {describe_flight(log)}"),
        Text(f"no mission phase in this log; {_phases(log) or 'no ticks'}; events only", style="yellow"),
        *_log_notes(log),
        events_table(log),
    ]
