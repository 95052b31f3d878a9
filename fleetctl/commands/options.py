"""The options more than one command takes: the flying commands' (``hover``, ``goto``, ``track``,
``fly.py``), some shared with ``preflight``, ``emulate`` and ``params``. Each is an ``Annotated``
type that a command names for a keyword-only parameter.
"""

from __future__ import annotations

import math
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer

from fleetctl.sim.scenarios import Scenario, Start

__all__ = [
    "ConfigOpt",
    "DurationOpt",
    "EndAction",
    "EndOpt",
    "ForwardOpt",
    "JsonOpt",
    "LogOpt",
    "NoStatusOpt",
    "PullLogsOpt",
    "RealtimeOpt",
    "Scenario",
    "SeedOpt",
    "SetOpt",
    "SimOpt",
    "SkipPreflightOpt",
    "Start",
    "StartOpt",
    "TakeOverOpt",
    "YesOpt",
    "degrees_within",
    "scenario_opt",
]

EndAction = StrEnum("EndAction", "land hold")


ConfigOpt = Annotated[
    Path | None,
    typer.Option("--config", "-c", help="Fleet file (TOML).", dir_okay=False, show_default="the built-in defaults"),
]
SimOpt = Annotated[bool, typer.Option("--sim", help="Fly the built-in simulator, no hardware.")]


def finite(value: float | None) -> float | None:
    """typer's range check lets ``inf`` and ``nan`` through; a flight needs a number."""
    if value is not None and not math.isfinite(value):
        raise typer.BadParameter(f"expected a finite number, got {value}")
    return value


DurationOpt = Annotated[
    float | None,
    typer.Option(
        "--duration", min=0.1, callback=finite, help="Mission time in seconds, after the climb.",
        show_default="60; goto: 600, a limit",
    ),
]
LogOpt = Annotated[
    Path | None,
    typer.Option("--log", help="Flight log path.", dir_okay=False, show_default="flights/<UTC time>-<mode>.jsonl"),
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="SECTION.KEY=VALUE",
        help="A fleet-file key for this flight, over the file's (repeatable), validated as the file is; VALUE is "
        "TOML: --set swarm.h_des=4 --set track.law=thesis --set preflight.nav_dll_act=[0,1].",
        show_default=False,
    ),
]
YesOpt = Annotated[bool, typer.Option("--yes", "-y", help="Arm real vehicles without asking.")]
StartOpt = Annotated[Start, typer.Option("--start", help="Simulator: where the vehicles start.")]
SeedOpt = Annotated[int, typer.Option("--seed", min=0, help="Simulator: random seed; one seed, one flight.")]
RealtimeOpt = Annotated[
    bool,
    typer.Option(
        "--realtime", help="Simulator: run at wall-clock speed (default: lockstep, as fast as the CPU allows)."
    ),
]
SkipPreflightOpt = Annotated[
    bool, typer.Option("--skip-preflight", help="Fly without the preflight checks (the simulator's: fence, start "
                       "area, goal); recorded in the log.")
]
EndOpt = Annotated[
    EndAction | None,
    typer.Option("--end-action", help="What the fleet does at the end.", show_default="the fleet file's, land"),
]
JsonOpt = Annotated[
    bool, typer.Option("--json", help="The summary as one JSON object on stdout; everything else on stderr.")
]
NoStatusOpt = Annotated[
    bool,
    typer.Option("--no-status", help="No live status table or progress bar on the terminal (events still shown)."),
]
PullLogsOpt = Annotated[
    bool,
    typer.Option(
        "--pull-logs",
        help="Real vehicles: after landing, download each vehicle's PX4 ULog of the flight to <log>-ulog/.",
    ),
]

ForwardOpt = Annotated[
    str | None,
    typer.Option(
        "--forward",
        metavar="URL",
        help="Real vehicles: forward every vehicle's MAVLink to a ground station, e.g. udpout://127.0.0.1:14550 "
        "for QGroundControl (it watches; fleetctl alone commands).",
        show_default="the fleet file's [mission] forward_url, none",
    ),
]
TakeOverOpt = Annotated[
    bool,
    typer.Option(
        "--take-over",
        help="Real vehicles: a vehicle preflight finds armed, in the air or in Offboard (another ground station may "
        "be flying it) is a warning, not a failure; arming still needs the typed confirmation, or --yes.",
    ),
]


def scenario_opt() -> Any:
    """``--scenario``: a new ``typer.Option`` for each command (their defaults differ)."""
    return typer.Option("--scenario", help="Simulator: the reference body's motion (thesis 5.2).")


def degrees_within(what: str, limit: float) -> Any:
    """A typer callback: ``what`` (a latitude, a longitude) within +-``limit`` degrees, finite."""

    def check(value: float) -> float:
        if not (math.isfinite(value) and -limit <= value <= limit):  # NaN fails every comparison
            raise typer.BadParameter(f"expected {what} in -{limit:g}..{limit:g} degrees, got {value}")
        return value

    return check


