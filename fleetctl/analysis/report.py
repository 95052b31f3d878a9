"""``fleetctl report FLIGHT.jsonl``: the numbers, the figures and the CSV of a recorded flight.

The numbers are :func:`fleetctl.analysis.flight_report.analyze`'s. The target localization error
needs the truth (simulator logs); when the log has no ``target_estimate``, the estimate is computed
now from the log's GNSS, lasers and UWB ranges with :mod:`fleetctl.estimation.localization`, as the
mission loop would have, and the table says so.

A log cut short (its last line incomplete) is read to its last complete line and the report says
so; a file that is not a flight log raises :class:`fleetctl.flightlog.FlightLogError`.
"""

from __future__ import annotations

import math
from pathlib import Path

from rich.console import Console
from rich.table import Table
from rich.text import Text

from fleetctl.analysis.flight_report import LOCALIZATION_SETTLE_S, SETTLE_S, WINDOW_S, FlightReport, analyze
from fleetctl.analysis.summary import events_table, metric_table
from fleetctl.flightlog import FlightLogError, read_flight_log

__all__ = ["default_out_dir", "metric_rows", "run_report"]


# --- the table --------------------------------------------------------------------------------


def _m(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f} m" if math.isfinite(x) else "-"


def metric_rows(report: FlightReport) -> list[tuple[str, str]]:
    s, log = report.summary, report.log
    exp = s.expected_distances_m
    n = report.mission.pos_ned_m.shape[1]
    t0 = float(report.mission.t_s[0])
    w = f"last {WINDOW_S:g} s"
    rows = [
        ("positions from", "simulator truth" if report.mission.from_truth else "GNSS fixes"),
        ("mission time", f"{s.mission_s:.1f} s (t = {t0:.2f} .. {report.mission.t_s[-1]:.2f} s)"),
    ]
    if len(exp):
        rule = "eq. 4.10" if n == 4 else f"regular {n}-gon"
        pair = report.min_separation_pair
        where = f" ({pair[0]}-{pair[1]})" if pair else ""
        rows += [
            (f"equilibrium side / diagonal ({rule})", f"{exp[0]:.3f} m / {exp[-1]:.3f} m"),
            (f"pair distance error, {w}",
             f"mean {s.distance_error_mean_m:.3f} m, worst {s.distance_error_max_m:.3f} m"),
            ("min separation, whole flight",
             f"{s.min_separation_m:.3f} m at t = {s.min_separation_t_s:.2f} s{where}"),
        ]
    h_des = float(log.header["config"]["swarm"]["h_des"])
    rows.append((f"altitude error vs {h_des:g} m, {w}",
                 f"mean {s.altitude_error_mean_m:.3f} m, max {s.altitude_error_max_m:.3f} m"))
    if math.isfinite(s.tracking_error_mean_m):
        rows += [
            (f"tracking error, {w}", f"mean {s.tracking_error_mean_m:.3f} m, RMS {s.tracking_error_rms_m:.3f} m"),
            (f"tracking error, max after {SETTLE_S:g} s", _m(s.tracking_error_max_after_m)),
            ("tracking error, final", _m(s.tracking_error_final_m)),
        ]
    if math.isfinite(s.heading_error_mean_deg):
        rows.append((f"heading error, {w}",
                     f"mean {s.heading_error_mean_deg:.2f} deg, max {s.heading_error_max_deg:.2f} deg"))
    if s.localization_source:
        how = "logged" if s.localization_source == "log" else "computed from the log's ranges (none logged)"
        rows += [
            ("target estimate", how),
            (f"localization error, after {LOCALIZATION_SETTLE_S:g} s",
             f"mean {s.localization_error_mean_m:.3f} m, p95 {s.localization_error_p95_m:.3f} m, "
             f"max {s.localization_error_max_m:.3f} m"),
            ("localization within 0.5 m", f"{s.localization_within_05_pct:.1f} % of ticks"),
        ]
    elif report.target is not None:
        rows.append(("target estimate", "no truth in the log: error unknown"))
    rows += [
        ("loop late p50 / p99 / max", f"{s.late_ms_p50:.3f} / {s.late_ms_p99:.3f} / {s.late_ms_max:.3f} ms"),
        ("loop compute p99", f"{s.compute_ms_p99:.3f} ms"),
        ("missed ticks", f"{s.missed_ticks} of {len(log.ticks) + s.missed_ticks}"),
    ]
    return rows


def _tables(report: FlightReport) -> list[Table | Text]:
    log = report.log
    h = log.header
    sim = h.get("sim") or {}
    what = f"{h.get('mode')} on {h.get('backend')}"
    if sim:
        what += f", scenario {sim.get('scenario')}, start {sim.get('start')}, seed {sim.get('seed')}"
    out: list[Table | Text] = [Text(f"{log.path}: {what}; started {h.get('started')}; {len(log.ticks)} ticks")]
    if log.truncated:
        out.append(Text(f"log truncated: its last line is incomplete (the flight was cut short); "
                        f"read up to its last complete line, t = {log.ticks[-1]['t'] if log.ticks else 0:.2f} s",
                        style="yellow"))
    out.append(metric_table(metric_rows(report), "flight metrics"))
    if report.pairs:
        pairs = Table(title=f"formation, last {WINDOW_S:g} s of the mission")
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


def run_report(path: Path, out_dir: Path | None, csv: bool, console: Console | None = None) -> int:
    """Print the metrics table and every event; write the PNG figures (and with ``csv`` the ticks
    as CSV) to ``out_dir`` (default: ``<log stem>-report/`` beside the log). Returns the exit code."""
    out = console or Console(highlight=False, width=max(120, Console().width))
    path = Path(path)
    log = read_flight_log(path)
    directory = Path(out_dir) if out_dir is not None else default_out_dir(path)
    try:
        report: FlightReport | None = analyze(log)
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
        out.print(Text(f"{path}: no mission phase in this log (the flight never reached h_des); events only",
                       style="yellow"))
        if log.truncated:
            out.print(Text("log truncated: read up to its last complete line", style="yellow"))
        out.print(events_table(log))
    else:
        for part in _tables(report):
            out.print(part)
        from fleetctl.analysis.figures import write_figures  # matplotlib: only when a report is made

        written += write_figures(report, directory)
    if csv:
        from fleetctl.analysis.flightcsv import write_csv

        csv_path = directory / f"{path.stem}.csv"
        rows = write_csv(log, csv_path)
        written.append(csv_path)
        out.print(f"csv: {csv_path} ({rows} rows: one per tick and vehicle)", markup=False)
    for p in written:
        if p.suffix == ".png":
            out.print(f"figure: {p}", markup=False)
    return 0
