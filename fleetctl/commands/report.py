"""``fleetctl report FLIGHT.jsonl``: the numbers (``analysis/report_tables.py``), the figures and the
CSV of a recorded flight.

A file that is not a flight log raises :class:`fleetctl.flightlog.FlightLogError` (exit 2). PX4's
own logs of the flight, pulled beside it (``px4logs/files.py``), are listed by path.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console

from fleetctl.flightlog import FlightLog, FlightLogError, read_flight_log

if TYPE_CHECKING:
    from fleetctl.analysis.flight_report import FlightReport

__all__ = ["FigureFormat", "ReportRequest", "default_out_dir", "report", "run_report"]

FigureFormat = StrEnum("FigureFormat", "png pdf svg")


@dataclass(frozen=True, slots=True)
class ReportRequest:
    """A report of the flight log ``flight``: the figures as ``fmt`` at ``dpi`` (and with ``csv`` the
    ticks as CSV) in ``out_dir`` (None: ``<log stem>-report/`` beside the log); time axes over the
    mission, or with ``whole_flight`` every phase. ``body_path``: the body's true path from outside
    the log (``fleetctl sitl --uwb``'s ``tag.jsonl``, ``fleetctl emulate``'s ``--tag-truth``), for the
    tracking and localization errors (in place of the simulator's truth if the log has it)."""

    flight: Path
    out_dir: Path | None = None
    csv: bool = False
    fmt: FigureFormat = FigureFormat.png  # type: ignore[attr-defined]
    dpi: int = 200
    whole_flight: bool = False
    body_path: Path | None = None


def report(
    *,
    flight: Annotated[Path, typer.Argument(help="A flight log (JSON Lines).", dir_okay=False)],
    out: Annotated[
        Path | None, typer.Option("--out", file_okay=False, help="Figures/CSV directory.", show_default="<log>-report/")
    ] = None,
    csv: Annotated[bool, typer.Option("--csv", help="Also write one CSV row per tick and vehicle.")] = False,
    fmt: Annotated[FigureFormat, typer.Option("--format", help="The figures' file format.")] = FigureFormat.png,  # type: ignore[attr-defined]
    dpi: Annotated[int, typer.Option("--dpi", min=50, max=1200, help="Raster resolution, dots per inch.")] = 200,
    whole: Annotated[bool, typer.Option("--whole-flight", help="Time axes over every phase, not the mission.")] = False,
    body_path: Annotated[
        Path | None,
        typer.Option("--body-path", dir_okay=False,
                     help="The body's true path (fleetctl sitl --uwb's tag.jsonl, fleetctl emulate's --tag-truth): "
                          "tracking errors against it."),
    ] = None,
) -> int:
    """Metrics, paper-ready figures and CSV of a recorded flight."""
    return run_report(ReportRequest(flight, out, csv, fmt=fmt, dpi=dpi, whole_flight=whole, body_path=body_path))


def default_out_dir(path: Path) -> Path:
    return path.with_name(f"{path.stem}-report")


def run_report(request: ReportRequest, console: Console | None = None) -> int:
    """Print the metrics table and every event; write the figures and the CSV. Returns the exit
    code: 0, also for a log cut short (the report says what it could read)."""
    from fleetctl.analysis.body_path import read_body_path
    from fleetctl.analysis.flight_report import analyze
    from fleetctl.analysis.report_tables import report_parts, unflown_parts

    # not a terminal: no width to fit, so no line broken mid-sentence
    out = console or (Console(highlight=False, width=max(120, Console().width)) if Console().is_terminal
                      else Console(highlight=False, width=10_000))
    path = Path(request.flight)
    log = read_flight_log(path)
    body = read_body_path(Path(request.body_path)) if request.body_path is not None else None
    directory = Path(request.out_dir) if request.out_dir is not None else default_out_dir(path)
    try:
        flown: FlightReport | None = analyze(log, body=body)
    except ValueError:
        flown = None
    except (KeyError, TypeError, IndexError) as exc:
        raise FlightLogError(f"{path}: not a well-formed fleetctl flight log (tick field {exc})") from None
    written: list[Path] = []
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FlightLogError(f"{directory}: cannot write the report there: {exc.strerror}") from None
    for part in unflown_parts(log) if flown is None else report_parts(flown):
        out.print(part)
    if flown is not None:
        from fleetctl.analysis.figures import write_figures  # matplotlib: only when a report is made

        written += write_figures(flown, directory, fmt=str(request.fmt), dpi=request.dpi,
                                 whole_flight=request.whole_flight)
    if request.csv:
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
    from fleetctl.px4logs.files import linked_ulogs, ulog_dir

    ulogs = linked_ulogs(path)
    for p in ulogs:
        out.print(f"PX4 log (ULog): {p}", markup=False)
    if not ulogs and log.header.get("backend") == "mavsdk":
        out.print(f"PX4 logs: none pulled into {ulog_dir(path)}/ (fleetctl logs pull FLEET.toml --flight {path})",
                  markup=False)
