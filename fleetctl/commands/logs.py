"""``fleetctl logs pull F``: PX4's own flight logs of a time window (``px4logs/pull.py``), and what it prints.

Exit codes: 0 every vehicle gave at least one log of the window; 1 a vehicle did not answer, or
had none; 2 bad arguments (a bad time, a fleet file without vehicles, an unreadable flight log).
"""

from __future__ import annotations

import asyncio
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from fleetctl.config import ConfigError, load_config
from fleetctl.drivers.mavsdk.link_claims import claim_links

__all__ = ["pull", "pull_command"]


def pull(
    *,
    config: Annotated[Path, typer.Argument(help="The fleet file (TOML) of the vehicles.", dir_okay=False)],
    since: Annotated[
        str | None,
        typer.Option(
            "--since", metavar="START", help="Logs that began at or after this UTC time (ISO 8601).",
            show_default="--flight's start",
        ),
    ] = None,
    until: Annotated[
        str | None, typer.Option("--until", metavar="END", help="... and at or before this one.", show_default="now")
    ] = None,
    flight: Annotated[
        Path | None,
        typer.Option(
            "--flight", dir_okay=False,
            help="A flight log: the logs of that flight (its span, +-30 s), kept beside it for `fleetctl report`.",
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", file_okay=False, help="Where to write them.", show_default="<flight>-ulog/, else flights/ulog/"
        ),
    ] = None,
) -> int:
    """Download each vehicle's PX4 flight logs (ULog) of a time window, named by vehicle id."""
    return pull_command(config, since, until, flight, out)


def pull_command(
    config_path: Path, since: str | None, until: str | None, flight: Path | None, out: Path | None,
    console: Console | None = None,
) -> int:
    from fleetctl.px4logs.pull import PullWindow, default_out_dir, flight_window, parse_utc, pull_fleet_logs

    err = console or Console(highlight=False, soft_wrap=True)
    if since is None and flight is None:
        raise ConfigError("logs pull needs --since START (a UTC time) or --flight FLIGHT.jsonl")
    config = load_config(config_path)
    span = flight_window(flight) if flight is not None else None
    window = PullWindow(
        parse_utc(since, "--since") if since is not None else span.since if span else datetime.now(UTC),
        parse_utc(until, "--until") if until is not None else span.until if span else None,
    )
    directory = out if out is not None else default_out_dir(flight)
    n = len(config.vehicles)
    err.print(f"pulling the PX4 logs that began {window.describe()} from {n} vehicle{'s' * (n != 1)} "
              f"into {directory}/ (connecting: up to {config.mission.connect_timeout_s:g} s, "
              "[mission] connect_timeout_s) ...", markup=False)
    with claim_links(config, "fleetctl logs pull"):  # one fleetctl per fleet: LinkHeld before connecting
        results = asyncio.run(pull_fleet_logs(config, window, directory, lambda line: err.print(line, markup=False)))
    code = 0
    for r in results:
        if r.undated:
            ids = ", ".join(str(i) for i in r.undated)
            err.print(f"{r.vehicle_id}: log {ids} has no UTC time (no GNSS time on the autopilot): not pulled; "
                      "take it with QGroundControl's log download", markup=False)
        if r.error:
            err.print(f"fleetctl: {r.error}", markup=False)
            code = 1
        elif not r.files:
            err.print(f"{r.vehicle_id}: none of its {r.listed} logs began {window.describe()}", markup=False)
            code = 1
    total = sum(len(r.files) for r in results)
    err.print(f"{total} log{'s' * (total != 1)} in {directory}/", markup=False)
    return code
