"""``fleetctl identify FLIGHT.jsonl [--out FILE]``: each vehicle of a recorded flight identified as
the simulator's PX4 vehicle (``analysis/vehicle_fit.py``): its fitted parameters, how well they fit,
and a ``[sim]`` section that makes the simulator fly like it (printed, and with ``--out`` written).

The table fits 80 columns (short headers with their units, the ``[sim]`` keys named below it); the
``[sim]`` section after it is never wrapped, so a pasted copy is the TOML.

A file that is not a flight log raises :class:`fleetctl.flightlog.FlightLogError`, and a log with no
vehicle commanded long enough a :class:`fleetctl.config.ConfigError` (both exit 2).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from fleetctl.config import ConfigError
from fleetctl.flightlog import read_flight_log

if TYPE_CHECKING:
    from fleetctl.analysis.vehicle_fit import VehicleFit

__all__ = ["fit_table", "identify"]


def identify(
    *,
    flight: Annotated[Path, typer.Argument(help="A flight log (JSON Lines) of any backend.", dir_okay=False)],
    out: Annotated[
        Path | None, typer.Option("--out", dir_okay=False, help="Also write the [sim] section to this file.")
    ] = None,
) -> int:
    """Fit the simulator's PX4 vehicle to each vehicle of a flight: the fit, and sim settings that fly like it."""
    from fleetctl.analysis.vehicle_fit import MIN_TICKS, fit_flight, sim_section

    log = read_flight_log(flight)
    fits = fit_flight(log)
    if not fits:
        raise ConfigError(f"{flight}: no vehicle was sent commands for {MIN_TICKS} consecutive ticks: nothing to fit")
    console = Console(highlight=False)
    console.print(fit_table(fits, flight.name))
    section = sim_section(fits, str(flight))
    console.print(section, markup=False, soft_wrap=True, end="")
    if out is not None:
        out.write_text(section, encoding="utf-8")
        Console(stderr=True).print(f"wrote {out}", markup=False)
    return 0


def fit_table(fits: list[VehicleFit], name: str) -> Table:
    """The fits as a table: a row per vehicle, the legend of its short headers as its caption."""
    from fleetctl.analysis.vehicle_fit import FIT_COLUMNS, FIT_LEGEND, fit_rows

    table = Table(title=f"{name}: the PX4 vehicle fitted to each vehicle", caption=FIT_LEGEND, caption_justify="left")
    for k, column in enumerate(FIT_COLUMNS):
        table.add_column(column, justify="left" if k == 0 else "right")
    for row in fit_rows(fits):
        table.add_row(*row)
    return table
