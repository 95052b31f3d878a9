"""The options of every flying command (``hover``, ``goto``, ``track``) and the factory that makes
each command from them; ``cli.py`` registers the commands. Here rather than in ``cli.py``, which
is held to the module size limit. The enums and option types are shared with ``preflight`` and
``emulate``.
"""

from __future__ import annotations

import inspect
import math
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer

from fleetctl.control.step import Goal
from fleetctl.flight.run import fly_command

__all__ = [
    "ConfigOpt",
    "EndAction",
    "Scenario",
    "SeedOpt",
    "Start",
    "StartOpt",
    "TakeOverOpt",
    "flight_command",
    "scenario_opt",
]

Scenario = StrEnum("Scenario", "hover line broken random circle")
Start = StrEnum("Start", "square line far")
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
    bool, typer.Option("--skip-preflight", help="Real vehicles: fly without the preflight checks (logged).")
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
    return typer.Option("--scenario", help="Simulator: the reference body's motion (thesis 5.2).")


def _flight_options(
    config: ConfigOpt = None,
    sim: SimOpt = False,
    duration: DurationOpt = None,
    log: LogOpt = None,
    yes: YesOpt = False,
    scenario: Annotated[Scenario, scenario_opt()] = Scenario.hover,
    start: StartOpt = Start.square,
    seed: SeedOpt = 1,
    realtime: RealtimeOpt = False,
    end_action: EndOpt = None,
    skip_preflight: SkipPreflightOpt = False,
    as_json: JsonOpt = False,
    no_status: NoStatusOpt = False,
    pull_logs: PullLogsOpt = False,
    forward: ForwardOpt = None,
    take_over: TakeOverOpt = False,
) -> None:
    """The options of every flying command: only its signature is used (see flight_command)."""


def _degrees_within(what: str, limit: float) -> Any:
    def check(value: float) -> float:
        if not (math.isfinite(value) and -limit <= value <= limit):  # NaN fails every comparison
            raise typer.BadParameter(f"expected {what} in -{limit:g}..{limit:g} degrees, got {value}")
        return value

    return check


_GOAL_POINT = [
    inspect.Parameter(
        name,
        inspect.Parameter.POSITIONAL_OR_KEYWORD,
        annotation=Annotated[float, typer.Argument(help=text, callback=_degrees_within(what, limit))],
    )
    for name, what, text, limit in (
        ("lat", "a latitude", "Goal latitude, degrees.", 90.0),
        ("lon", "a longitude", "Goal longitude, degrees.", 180.0),
    )
]


def flight_command(mode: str, default_scenario: Scenario, doc: str) -> Any:
    """``hover``, ``goto`` and ``track``: the same options (typer reads them from the signature
    given here), a different goal; ``goto`` takes its point first."""
    takes_point = mode == "goto"

    def command(**options: Any) -> int:
        goal = Goal(mode, options.pop("lat"), options.pop("lon")) if takes_point else Goal(mode)
        options["scenario"] = options["scenario"].value
        options["start"] = options["start"].value
        options["end_action"] = options["end_action"].value if options["end_action"] else None
        return fly_command(goal, **options)

    options = inspect.signature(_flight_options, eval_str=True).parameters.values()
    params = [p.replace(default=default_scenario) if p.name == "scenario" else p for p in options]
    command.__signature__ = inspect.Signature([*(_GOAL_POINT if takes_point else ()), *params])  # type: ignore[attr-defined]
    command.__doc__ = doc
    return command
