"""``fleetctl sweep``: the grid of ``--set`` settings x scenarios x starts x seeds, flown in the
lockstep simulator in worker processes (``fleetctl/sweep/``), a progress line, each flight's log in
one folder, and per setting a table of each metric's mean, spread and worst (``--csv``, ``--json``).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from fleetctl.commands.options import ConfigOpt, Scenario, Start, finite
from fleetctl.config import ConfigError, FleetConfig
from fleetctl.control.goal import Mode
from fleetctl.control.goto import goal_outside_fence
from fleetctl.control.step import Goal
from fleetctl.flight.exit_codes import ExitCode
from fleetctl.geo import LocalFrame
from fleetctl.sweep.aggregate import FlightRow
from fleetctl.sweep.grid import GridRequest, parse_seeds, sweep_cells
from fleetctl.sweep.runner import FlightJob, SweepRun, fly_grid, sweep_jobs
from fleetctl.sweep.tables import setting_tables, sweep_json, write_csv

__all__ = ["sweep"]

GOTO_DEFAULT_NE_M = (35.0, 35.0)  # --mode goto without --goal: about 50 m north-east of [sim] origin

SweepSetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", metavar="SECTION.KEY=V1,V2", show_default=False,
                 help="A fleet-file key and the values to sweep (repeatable: the grid is every combination); "
                      "values are TOML, commas inside [...] or quotes are the value's: --set track.beta=3,4."),
]
ModeOpt = Annotated[Mode, typer.Option("--mode", help="What every flight flies.")]
ScenariosOpt = Annotated[
    str | None, typer.Option("--scenario", metavar="S1,S2", show_default="track: line; hover, goto: hover",
                             help=f"The reference body's motions to fly ({', '.join(Scenario)}).")
]
StartsOpt = Annotated[str, typer.Option("--start", metavar="S1,S2",
                                        help=f"Where the vehicles start ({', '.join(Start)}).")]
SeedsOpt = Annotated[str, typer.Option("--seeds", metavar="1-20|1,3,5", help="The seeds: one flight each.")]
SweepDurationOpt = Annotated[
    float | None, typer.Option("--duration", min=0.1, callback=finite, show_default="60; goto: 600, a limit",
                               help="Each flight's mission time in seconds, after the climb."),
]
JobsOpt = Annotated[int | None, typer.Option("--jobs", "-j", min=1, show_default="every core",
                                             help="Flights flown at once, each in its own process.")]
OutOpt = Annotated[Path | None, typer.Option("--out", file_okay=False, show_default="sweeps/<UTC time>",
                                             help="The folder for every flight's log.")]
CsvOpt = Annotated[Path | None, typer.Option("--csv", dir_okay=False, help="One row per flight, to this file.")]
SweepJsonOpt = Annotated[bool, typer.Option("--json", help="The rows and the aggregate as one JSON object on "
                                                           "stdout; the tables on stderr.")]
GoalOpt = Annotated[str | None, typer.Option("--goal", metavar="LAT,LON", show_default="50 m north-east of [sim] "
                                             "origin", help="--mode goto: the point every flight flies to.")]


@dataclass(frozen=True, slots=True)
class SweepOutput:
    """Where the results go: the logs' folder, the CSV, JSON on stdout."""

    out: Path
    csv: Path | None
    as_json: bool


def sweep(
    *, config: ConfigOpt = None, settings: SweepSetOpt = None, mode: ModeOpt = Mode.TRACK,
    scenario: ScenariosOpt = None, start: StartsOpt = "square", seeds: SeedsOpt = "1",
    duration: SweepDurationOpt = None, jobs: JobsOpt = None, out: OutOpt = None, csv: CsvOpt = None,
    as_json: SweepJsonOpt = False, goal: GoalOpt = None,
) -> int:
    """Fly a grid of simulated flights (settings x scenarios x starts x seeds) and tabulate them."""
    default_scenario = "line" if mode is Mode.TRACK else "hover"
    request = GridRequest(config, tuple(settings or ()), _choices(Scenario, "--scenario", scenario or default_scenario),
                          _choices(Start, "--start", start), parse_seeds(seeds), mode)
    cells = sweep_cells(request)  # every setting validated before anything flies
    flight_goal = _goal(mode, goal, cells[0].setting.config)
    duration_s = duration if duration is not None else (600.0 if mode is Mode.GOTO else 60.0)
    folder = out or Path("sweeps") / datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    flights = sweep_jobs(cells, flight_goal, duration_s, folder)
    _check_logs_free(flights)
    return _fly_and_tabulate(flights, jobs or os.cpu_count() or 1, SweepOutput(folder, csv, as_json))


def _choices(enum: type, option: str, text: str) -> tuple:  # type: ignore[type-arg]
    names = [t.strip() for t in text.split(",")]
    known = [str(member) for member in enum]  # type: ignore[attr-defined]
    for name in names:
        if name not in known:
            raise ConfigError(f"{option} {text}: {name!r} is not one of {', '.join(known)}")
    return tuple(dict.fromkeys(enum(name) for name in names))


def _goal(mode: Mode, text: str | None, config: FleetConfig) -> Goal:
    if mode is not Mode.GOTO:
        if text is not None:
            raise ConfigError("--goal is for --mode goto")
        return Goal(mode)
    origin = (config.sim.origin_lat, config.sim.origin_lon)
    if text is None:
        lat, lon, _ = LocalFrame(*origin).to_geodetic(*GOTO_DEFAULT_NE_M, 0.0)
        point = (float(lat), float(lon))
    else:
        try:
            point = tuple(float(v) for v in text.split(","))  # type: ignore[assignment]
        except ValueError:
            point = ()  # type: ignore[assignment]
        if len(point) != 2 or not (abs(point[0]) <= 90 and abs(point[1]) <= 180):
            raise ConfigError(f"--goal {text}: expected LAT,LON in degrees, e.g. 45.0632,7.6625")
    if message := goal_outside_fence(origin, point, config.safety.geofence_radius_m):
        raise ConfigError(f"--goal: {message} ([safety] geofence_radius_m)")
    return Goal(mode, point[0], point[1])


def _check_logs_free(flights: list[FlightJob]) -> None:
    for job in flights:
        if job.log_path.exists():
            raise ConfigError(f"{job.log_path}: the flight log already exists; choose another --out")


def _fly_and_tabulate(flights: list[FlightJob], jobs: int, output: SweepOutput) -> int:
    """Fly, show progress, then the tables (and CSV, JSON) of what finished; 130 after Ctrl-C."""
    err = Console(stderr=True, highlight=False, soft_wrap=True)
    err.print(f"sweep: {len(flights)} flights, {min(jobs, len(flights))} at a time, logs in {output.out}/",
              markup=False)
    interrupted = False
    with _ProgressLine(err, len(flights)) as on_row:
        try:
            rows = fly_grid(flights, SweepRun(jobs, on_row))
        except KeyboardInterrupt as exc:
            rows, interrupted = getattr(exc, "rows", []), True
    if interrupted:
        err.print(f"sweep: interrupted; {len(rows)} of {len(flights)} flights finished", markup=False)
    _report(rows, output, err, interrupted)
    if interrupted:
        return int(ExitCode.INTERRUPTED)
    return int(ExitCode.NOT_AS_PLANNED) if any(r.failed for r in rows) else int(ExitCode.PLANNED)


class _ProgressLine:
    """Each finished flight counted: rich's progress bar on a terminal, else a line per flight
    (done/total, elapsed, ETA) on stderr."""

    def __init__(self, err: Console, total: int) -> None:
        self.err, self.total, self.done, self.failed = err, total, 0, 0
        self.started = time.monotonic()
        self.bar = Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TextColumn("flights"),
                            TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=err,
                            transient=True) if err.is_terminal else None
        self.task = self.bar.add_task("sweep", total=total) if self.bar else None

    def __enter__(self):  # type: ignore[no-untyped-def]
        if self.bar:
            self.bar.start()
        return self.row

    def __exit__(self, *exc: object) -> None:
        if self.bar:
            self.bar.stop()

    def row(self, row: FlightRow) -> None:
        self.done += 1
        self.failed += bool(row.failed)
        if row.failed:
            self.err.print(f"sweep: {Path(row.log).stem} failed: {row.failed}", markup=False)
        if self.bar is not None and self.task is not None:
            self.bar.advance(self.task)
            return
        elapsed = time.monotonic() - self.started
        eta = elapsed / self.done * (self.total - self.done)
        self.err.print(f"sweep: {self.done}/{self.total} flights, {elapsed:.0f} s elapsed, ETA {eta:.0f} s",
                       markup=False)


def _report(rows: list[FlightRow], output: SweepOutput, err: Console, interrupted: bool) -> None:
    out = err if output.as_json else Console(highlight=False)
    for table in setting_tables(rows):
        out.print(table)
    if output.csv is not None:
        write_csv(output.csv, rows)
        err.print(f"csv: {output.csv} ({len(rows)} rows)", markup=False)
    if output.as_json:
        print(json.dumps(sweep_json(rows, interrupted), allow_nan=False), flush=True)
