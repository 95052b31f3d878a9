"""``fleetctl report FLIGHT.jsonl``: the numbers, the figures and the CSV of a recorded flight.

The numbers are :func:`fleetctl.analysis.flight_report.analyze`'s. The target localization error
needs the truth (simulator logs); when the log has no ``target_estimate``, the estimate is computed
now from the log's GNSS, lasers and UWB ranges with :mod:`fleetctl.estimation.localization`, as the
mission loop would have, and the table says so.

A log cut short (its last line incomplete) is read to its last complete line and the report says
so, and where it ends (which phase, when); lines in the middle that are not records are skipped and
counted. A window longer than the mission is said to be the whole mission. A file that is not a
flight log raises :class:`fleetctl.flightlog.FlightLogError`. PX4's own logs of the flight, pulled
beside it (``analysis/ulogs.py``), are listed by path.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table
from rich.text import Text

from fleetctl.analysis.body_path import read_body_path
from fleetctl.analysis.flight_report import (
    LOCALIZATION_SETTLE_S,
    SETTLE_S,
    WINDOW_S,
    FlightReport,
    analyze,
    describe_flight,
)
from fleetctl.analysis.metrics import MIN_AFTER_SETTLING_S
from fleetctl.analysis.response import velocity_response
from fleetctl.analysis.summary import (
    equilibrium_rows,
    events_table,
    formation_rows,
    goto_rows,
    metric_table,
    pair_error_text,
    steady_window,
)
from fleetctl.analysis.ulogs import linked_ulogs, ulog_dir
from fleetctl.control.feedforward import FEEDFORWARD, THESIS
from fleetctl.flightlog import FlightLog, FlightLogError, read_flight_log

__all__ = ["default_out_dir", "metric_rows", "run_report"]


# --- the table --------------------------------------------------------------------------------


def _m(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f} m" if math.isfinite(x) else "-"


def _body_from(target_from: str) -> str:
    return "simulator truth" if target_from == "simulator" else f"the path in {target_from} (at started + t)"


def metric_rows(report: FlightReport) -> list[tuple[str, str]]:
    s, log = report.summary, report.log
    exp = s.expected_distances_m
    n = report.mission.pos_ned_m.shape[1]
    t0 = float(report.mission.t_s[0])
    w = steady_window(s, f"last {s.window_s:g} s")
    rows = [
        ("positions from", "simulator truth" if report.mission.from_truth else "GNSS fixes"),
        *([("body from", _body_from(report.mission.target_from))] if report.mission.target_from else []),
        ("mission time", f"{s.mission_s:.1f} s (t = {t0:.2f} .. {report.mission.t_s[-1]:.2f} s)"),
        *goto_rows(s),
    ]
    if len(exp):
        rule = "eq. 4.10" if n == 4 else f"regular {n}-gon"
        pair = report.min_separation_pair
        where = f" ({pair[0]}-{pair[1]})" if pair else ""
        rows += [
            *formation_rows(s),
            *equilibrium_rows(s, "equilibrium side / diagonal" + ("" if s.formation_changed else f" ({rule})")),
            (f"pair distance error, {w}", pair_error_text(s)),
            ("min separation, whole flight",
             f"{s.min_separation_m:.3f} m at t = {s.min_separation_t_s:.2f} s{where}"),
        ]
    h_des = float(log.header["config"]["swarm"]["h_des"])
    rows.append((f"altitude error vs {h_des:g} m, {w}",
                 f"mean {_m(s.altitude_error_mean_m)}, max {_m(s.altitude_error_max_m)}"))
    if math.isfinite(s.tracking_error_mean_m):
        rows += [
            (f"tracking error, {w}", f"mean {s.tracking_error_mean_m:.3f} m, RMS {s.tracking_error_rms_m:.3f} m"),
            (f"tracking error, max after {SETTLE_S:g} s",
             _m(s.tracking_error_max_after_m) if s.settled else f"- (the mission lasted {s.mission_s:.1f} s)"),
            ("tracking error, final", _m(s.tracking_error_final_m)),
        ]
    rows += tracking_law_rows(log)
    if math.isfinite(s.heading_error_mean_deg):
        rows.append((f"heading error, {w}",
                     f"mean {s.heading_error_mean_deg:.2f} deg, max {s.heading_error_max_deg:.2f} deg"))
    if s.localization_source:
        how = "logged" if s.localization_source == "log" else "computed from the log's ranges (none logged)"
        after = (f"after {LOCALIZATION_SETTLE_S:g} s" if s.localization_settled
                 else f"whole mission ({s.mission_s:.1f} s < {LOCALIZATION_SETTLE_S + MIN_AFTER_SETTLING_S:g} s)")
        rows += [
            ("target estimate", how),
            (f"localization error, {after}",
             f"mean {s.localization_error_mean_m:.3f} m, p95 {s.localization_error_p95_m:.3f} m, "
             f"max {s.localization_error_max_m:.3f} m"),
            ("localization within 0.5 m", f"{s.localization_within_05_pct:.1f} % of ticks"),
        ]
    elif report.target is not None:
        why = "no estimate during the mission" if s.has_body_truth else "no truth of the body in the log: error unknown"
        rows.append(("target estimate", why))
    rows += velocity_response_rows(log)
    rows += [
        ("loop late p50 / p99 / max", f"{s.late_ms_p50:.3f} / {s.late_ms_p99:.3f} / {s.late_ms_max:.3f} ms"),
        ("loop compute p99", f"{s.compute_ms_p99:.3f} ms"),
        ("missed ticks", f"{s.missed_ticks} of {len(log.ticks) + s.missed_ticks}"),
    ]
    return rows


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
    return steady_window(s, f"last {WINDOW_S:g} s of the mission")


def _tables(report: FlightReport) -> list[Table | Text]:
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


# --- the command ----------------------------------------------------------------------------


def default_out_dir(path: Path) -> Path:
    return path.with_name(f"{path.stem}-report")


def run_report(
    path: Path,
    out_dir: Path | None,
    csv: bool,
    console: Console | None = None,
    *,
    fmt: str = "png",
    dpi: int = 200,
    whole_flight: bool = False,
    body_path: Path | None = None,
) -> int:
    """Print the metrics table and every event; write the figures as ``fmt`` (png, pdf, svg) at
    ``dpi`` (and with ``csv`` the ticks as CSV) to ``out_dir`` (default: ``<log stem>-report/``
    beside the log). Time axes span the mission, or with ``whole_flight`` every phase. ``body_path``:
    the body's true path from outside the log (``fleetctl sitl --uwb``'s ``tag.jsonl``), for the
    tracking and localization errors (in place of the simulator's truth if the log has it). Returns the exit
    code: 0, also for a log cut short (the report says what it could read)."""
    # not a terminal: no width to fit, so no line broken mid-sentence
    out = console or (Console(highlight=False, width=max(120, Console().width)) if Console().is_terminal
                      else Console(highlight=False, width=10_000))
    path = Path(path)
    log = read_flight_log(path)
    body = read_body_path(Path(body_path)) if body_path is not None else None
    directory = Path(out_dir) if out_dir is not None else default_out_dir(path)
    try:
        report: FlightReport | None = analyze(log, body=body)
    except ValueError:
        report = None
    except (KeyError, TypeError, IndexError) as exc:
        raise FlightLogError(f"{path}: not a well-formed fleetctl flight log (tick field {exc})") from None
    written: list[Path] = []
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FlightLogError(f"{directory}: cannot write the report there: {exc.strerror}") from None
    if report is None:
        out.print(Text(f"{path}: {describe_flight(log)}"))
        out.print(Text(f"no mission phase in this log; {_phases(log) or 'no ticks'}; events only", style="yellow"))
        for note in _log_notes(log):
            out.print(note)
        out.print(events_table(log))
    else:
        for part in _tables(report):
            out.print(part)
        from fleetctl.analysis.figures import write_figures  # matplotlib: only when a report is made

        figures = write_figures(report, directory, fmt=fmt, dpi=dpi, whole_flight=whole_flight)
        written += figures
    if csv:
        from fleetctl.analysis.flightcsv import write_csv

        csv_path = directory / f"{path.stem}.csv"
        rows = write_csv(log, csv_path)
        out.print(f"csv: {csv_path} ({rows} rows: one per tick and vehicle)", markup=False)
    for p in written:
        out.print(f"figure: {p}", markup=False)
    _print_ulogs(out, path, log)
    return 0


def _print_ulogs(out: Console, path: Path, log: FlightLog) -> None:
    """The PX4 logs of this flight, pulled beside it (``fleetctl logs pull --flight``, ``--pull-logs``)."""
    ulogs = linked_ulogs(path)
    for p in ulogs:
        out.print(f"PX4 log (ULog): {p}", markup=False)
    if not ulogs and log.header.get("backend") == "mavsdk":
        out.print(f"PX4 logs: none pulled into {ulog_dir(path)}/ (fleetctl logs pull FLEET.toml --flight {path})",
                  markup=False)
