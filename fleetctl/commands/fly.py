"""``fleetctl hover | goto | track``: the flying commands' options, what can be refused before
anything connects, and the flight (``flight/run.py``) they become.

The three take the same options (``options.py``), keyword-only so that typer reads them as they
are written; ``goto`` takes its point first, and ``track``'s body moves along a line by default.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Annotated, Any

import typer

from fleetctl.commands.options import (
    ConfigOpt,
    DurationOpt,
    EndAction,
    EndOpt,
    ForwardOpt,
    JsonOpt,
    LogOpt,
    NoStatusOpt,
    PullLogsOpt,
    RealtimeOpt,
    Scenario,
    SeedOpt,
    SetOpt,
    SimOpt,
    SkipPreflightOpt,
    Start,
    StartOpt,
    TakeOverOpt,
    YesOpt,
    degrees_within,
    scenario_opt,
)
from fleetctl.config import ConfigError, FleetConfig
from fleetctl.config.actions import FleetAction
from fleetctl.config.urls import mavsdk_url_problem
from fleetctl.control.goal import Mode
from fleetctl.control.goto import goal_outside_fence
from fleetctl.control.step import Goal
from fleetctl.flight.run import RealFlight, Screen, SimFlight, fly_real, fly_sim
from fleetctl.sweep.settings import config_with_settings, parse_assignment

__all__ = ["FlyOptions", "fly", "goto", "hover", "track"]

LatArg = Annotated[float, typer.Argument(help="Goal latitude, degrees.", callback=degrees_within("a latitude", 90.0))]
LonArg = Annotated[
    float, typer.Argument(help="Goal longitude, degrees.", callback=degrees_within("a longitude", 180.0))
]


@dataclass(frozen=True, slots=True)
class FlyOptions:
    """Every option of a flying command, as given (None: not given)."""

    config: Path | None = None
    sim: bool = False
    duration: float | None = None
    log: Path | None = None
    yes: bool = False
    scenario: Scenario = Scenario.hover  # type: ignore[attr-defined]
    start: Start = Start.square  # type: ignore[attr-defined]
    seed: int = 1
    realtime: bool = False
    end_action: EndAction | None = None
    skip_preflight: bool = False
    as_json: bool = False
    no_status: bool = False
    pull_logs: bool = False
    forward: str | None = None
    take_over: bool = False
    settings: tuple[str, ...] = ()  # --set section.key=value, as written


def hover(
    *, config: ConfigOpt = None, sim: SimOpt = False, duration: DurationOpt = None, log: LogOpt = None,
    yes: YesOpt = False, scenario: Annotated[Scenario, scenario_opt()] = Scenario.hover,  # type: ignore[attr-defined]
    start: StartOpt = Start.square, seed: SeedOpt = 1, realtime: RealtimeOpt = False,  # type: ignore[attr-defined]
    end_action: EndOpt = None, skip_preflight: SkipPreflightOpt = False, as_json: JsonOpt = False,
    no_status: NoStatusOpt = False, pull_logs: PullLogsOpt = False, forward: ForwardOpt = None,
    take_over: TakeOverOpt = False, settings: SetOpt = None,
) -> int:
    """Take off, form the swarm at h_des and hold it."""
    return fly(Goal(Mode.HOVER), _options(locals()))


def goto(
    *, lat: LatArg, lon: LonArg, config: ConfigOpt = None, sim: SimOpt = False, duration: DurationOpt = None,
    log: LogOpt = None, yes: YesOpt = False,
    scenario: Annotated[Scenario, scenario_opt()] = Scenario.hover,  # type: ignore[attr-defined]
    start: StartOpt = Start.square, seed: SeedOpt = 1, realtime: RealtimeOpt = False,  # type: ignore[attr-defined]
    end_action: EndOpt = None, skip_preflight: SkipPreflightOpt = False, as_json: JsonOpt = False,
    no_status: NoStatusOpt = False, pull_logs: PullLogsOpt = False, forward: ForwardOpt = None,
    take_over: TakeOverOpt = False, settings: SetOpt = None,
) -> int:
    """Fly the formation's centre to a GNSS point, then the end action."""
    return fly(Goal(Mode.GOTO, lat, lon), _options(locals()))


def track(
    *, config: ConfigOpt = None, sim: SimOpt = False, duration: DurationOpt = None, log: LogOpt = None,
    yes: YesOpt = False, scenario: Annotated[Scenario, scenario_opt()] = Scenario.line,  # type: ignore[attr-defined]
    start: StartOpt = Start.square, seed: SeedOpt = 1, realtime: RealtimeOpt = False,  # type: ignore[attr-defined]
    end_action: EndOpt = None, skip_preflight: SkipPreflightOpt = False, as_json: JsonOpt = False,
    no_status: NoStatusOpt = False, pull_logs: PullLogsOpt = False, forward: ForwardOpt = None,
    take_over: TakeOverOpt = False, settings: SetOpt = None,
) -> int:
    """Follow the UWB-tagged reference body, from ranges alone."""
    return fly(Goal(Mode.TRACK), _options(locals()))


def _options(given: dict[str, Any]) -> FlyOptions:
    """A flying command's parameters (its ``locals()``) as the options they are."""
    names = {f.name for f in fields(FlyOptions)}
    chosen = {k: v for k, v in given.items() if k in names}
    return FlyOptions(**{**chosen, "settings": tuple(given.get("settings") or ())})


def fly(goal: Goal, options: FlyOptions) -> int:
    """Check the request against the fleet file, then fly it: the exit code (``flight/exit_codes.py``)."""
    fleet = _fleet(options)
    _check_request(fleet, goal, options)
    duration_s = options.duration if options.duration is not None else (600.0 if goal.mode is Mode.GOTO else 60.0)
    screen = Screen(as_json=options.as_json, status=not options.no_status, pull_logs=options.pull_logs)
    if not options.sim:
        if not fleet.vehicles:
            raise ConfigError(f"{fleet.source}: no [[vehicles]] to fly; give a fleet file with --config, or use --sim")
        real = RealFlight(goal, duration_s, options.log, yes=options.yes, skip_preflight=options.skip_preflight,
                          take_over=options.take_over)
        return asyncio.run(fly_real(fleet, real, screen))
    if options.pull_logs:
        raise ConfigError("--pull-logs is for real vehicles: the simulator keeps no PX4 logs")
    if options.forward is not None:
        raise ConfigError("--forward is for real vehicles: the simulator speaks no MAVLink")
    if options.take_over:
        raise ConfigError("--take-over is for real vehicles: the simulator's are never flown by anyone else")
    simulated = SimFlight(goal, duration_s, options.log, scenario=options.scenario, start=options.start,
                          seed=options.seed, realtime=options.realtime, skip_preflight=options.skip_preflight)
    return asyncio.run(fly_sim(fleet, simulated, screen))


def _fleet(options: FlyOptions) -> FleetConfig:
    """The fleet file (or the built-in defaults) with ``--set``, ``--end-action`` and ``--forward`` in it."""
    fleet = config_with_settings(options.config, [parse_assignment(text) for text in options.settings])
    if options.end_action is not None:
        fleet = replace(fleet, mission=replace(fleet.mission, end_action=FleetAction(options.end_action.value)))
    if options.forward is not None:
        if problem := mavsdk_url_problem(options.forward):
            raise ConfigError(f"--forward: {problem}")
        fleet = replace(fleet, mission=replace(fleet.mission, forward_url=options.forward))
    return fleet


def _check_request(config: FleetConfig, goal: Goal, options: FlyOptions) -> None:
    """What can be refused before anything connects: too few vehicles to track, no body to
    track, a simulator goal outside the geofence."""
    n = len(config.vehicle_ids)
    if goal.mode is Mode.TRACK:
        if n < config.track.min_vehicles:
            raise ConfigError(
                f"{config.source}: track needs at least {config.track.min_vehicles} vehicles, the fleet has {n}"
            )
        if options.sim and options.scenario == Scenario.hover:  # type: ignore[attr-defined]
            raise ConfigError("--scenario hover has no reference body to track; use line, broken, random or circle")
    if goal.mode is Mode.GOTO and options.sim:
        origin = config.sim
        message = goal_outside_fence((origin.origin_lat, origin.origin_lon), (goal.lat_deg, goal.lon_deg),
                                     config.safety.geofence_radius_m)
        if message is not None:
            raise ConfigError(f"{message} ([safety] geofence_radius_m): the simulator's fleet starts about "
                              f"its origin, {origin.origin_lat:.6f}, {origin.origin_lon:.6f}")
