"""Running one flight for the command line: build the backend, run the mission, print the summary.

``fly_sim`` builds the simulated fleet; ``fly_real`` runs preflight on the fleet file's vehicles,
asks before arming (unless ``--yes``) and adds the dead-man watchdog. Both then go through
:func:`run_mission`: the flight log, the live status, Ctrl-C and SIGTERM, the exit code.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rich.console import Console

from fleetctl.analysis.metrics import FlightSummary, summarize
from fleetctl.config import ConfigError, FleetConfig, default_config, load_config
from fleetctl.config.urls import mavsdk_url_problem
from fleetctl.control.goto import distance_to_goal_m
from fleetctl.control.step import Goal, formation_pair_distances_m
from fleetctl.flight.control_params import swarm_gains
from fleetctl.flight.display import flight_display
from fleetctl.flight.exit_codes import flight_exit_code
from fleetctl.flight.library_logs import LibraryLogs, captured_library_logs
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission, MissionAborted
from fleetctl.flight.outcome import flight_outcome, outcome_json, vehicle_states
from fleetctl.flight.status import print_event, summary_table
from fleetctl.flightlog import FlightLogWriter, default_log_path, read_flight_log

__all__ = ["Screen", "fly_command", "fly_real", "fly_sim", "run_mission"]
_EXISTING_LOG = "{path}: the flight log already exists; choose another --log"


@dataclass(frozen=True, slots=True)
class Screen:
    """What the operator asked to see: ``as_json`` the outcome as JSON on stdout (the rest on
    stderr); ``status`` the live table or progress bar on a terminal; ``pull_logs`` the PX4 logs."""

    as_json: bool = False
    status: bool = True
    pull_logs: bool = False


def fly_command(
    goal: Goal,
    *,
    config: Path | None,
    sim: bool,
    duration: float | None,
    log: Path | None,
    yes: bool,
    scenario: str,
    start: str,
    seed: int,
    realtime: bool,
    end_action: str | None,
    skip_preflight: bool,
    as_json: bool = False,
    no_status: bool = False,
    pull_logs: bool = False,
    forward: str | None = None,
    take_over: bool = False,
) -> int:
    """``fleetctl hover | goto | track``: check the request against the fleet file, then fly it."""
    fleet = load_config(config) if config else default_config()
    if end_action is not None:
        fleet = replace(fleet, mission=replace(fleet.mission, end_action=end_action))
    if forward is not None:
        if problem := mavsdk_url_problem(forward):
            raise ConfigError(f"--forward: {problem}")
        fleet = replace(fleet, mission=replace(fleet.mission, forward_url=forward))
    _check_request(fleet, goal, scenario, sim)
    duration_s = duration if duration is not None else (600.0 if goal.mode == "goto" else 60.0)
    screen = Screen(as_json=as_json, status=not no_status, pull_logs=pull_logs)
    if not sim:
        if not fleet.vehicles:
            raise ConfigError(f"{fleet.source}: no [[vehicles]] to fly; give a fleet file with --config, or use --sim")
        return asyncio.run(fly_real(fleet, goal, duration_s, log, yes, skip_preflight, screen, take_over=take_over))
    if pull_logs:
        raise ConfigError("--pull-logs is for real vehicles: the simulator keeps no PX4 logs")
    if forward is not None:
        raise ConfigError("--forward is for real vehicles: the simulator speaks no MAVLink")
    if take_over:
        raise ConfigError("--take-over is for real vehicles: the simulator's are never flown by anyone else")
    return asyncio.run(fly_sim(fleet, goal, duration_s, log, scenario, start, seed, realtime, screen))


def _check_request(config: FleetConfig, goal: Goal, scenario: str, sim: bool) -> None:
    """What can be refused before anything connects: too few vehicles to track, no body to
    track, a simulator goal outside the geofence."""
    n = len(config.vehicle_ids)
    if goal.mode == "track":
        if n < config.track.min_vehicles:
            raise ConfigError(
                f"{config.source}: track needs at least {config.track.min_vehicles} vehicles, the fleet has {n}"
            )
        if sim and scenario == "hover":
            raise ConfigError("--scenario hover has no reference body to track; use line, broken, random or circle")
    if goal.mode == "goto" and sim:
        origin = config.sim
        s12 = distance_to_goal_m(origin.origin_lat, origin.origin_lon, goal.lat_deg, goal.lon_deg)
        fence = config.safety.geofence_radius_m
        if s12 > fence:
            raise ConfigError(
                f"goal {goal.lat_deg:.6f}, {goal.lon_deg:.6f} is {s12:.0f} m from the start, outside the "
                f"geofence radius of {fence:.0f} m ([safety] geofence_radius_m); the simulator's origin "
                f"is {origin.origin_lat:.6f}, {origin.origin_lon:.6f}"
            )


async def fly_sim(
    config: FleetConfig,
    goal: Goal,
    duration_s: float,
    log_path: Path | None,
    scenario: str,
    start: str,
    seed: int,
    realtime: bool,
    screen: Screen = Screen(),
) -> int:
    from fleetctl.drivers.sim import build_sim_fleet

    fleet = build_sim_fleet(config, scenario, start, seed, realtime=realtime)
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
    header = {"sim": {"scenario": scenario, "start": start, "seed": seed, "realtime": realtime}}
    plan = FlightPlan(goal, duration_s, header=header)
    code, outcome = await run_mission(config, handle, plan, log_path, screen, lockstep=not realtime)
    _emit(screen, outcome)
    return code


async def fly_real(
    config: FleetConfig,
    goal: Goal,
    duration_s: float,
    log_path: Path | None,
    yes: bool,
    skip_preflight: bool,
    screen: Screen = Screen(),
    *, take_over: bool = False,
) -> int:
    """Preflight (a failure refuses to arm, a warning asks unless --yes), confirm, fly, close; MAVSDK's
    warnings go to the flight log, rate-limited (library_logs.py); a refusal is an outcome too (--json)."""
    path = log_path or default_log_path(goal.mode)
    if path.exists():  # said before connecting and preflight, not after (the writer checks again)
        raise ConfigError(_EXISTING_LOG.format(path=path))
    with captured_library_logs() as library_logs:
        code, outcome = await _fly_real(
            config, goal, duration_s, path, yes, skip_preflight, library_logs, screen, take_over=take_over
        )
    if screen.pull_logs and outcome["flight_log"] is not None:
        from fleetctl.flight.ulog_pull import pull_after_flight

        outcome["ulogs"] = [str(p) for p in await pull_after_flight(config, path, outcome)]
    _emit(screen, outcome)
    return code


async def _fly_real(
    config: FleetConfig,
    goal: Goal,
    duration_s: float,
    log_path: Path,
    yes: bool,
    skip_preflight: bool,
    library_logs: LibraryLogs,
    screen: Screen,
    *, take_over: bool = False,
) -> tuple[int, dict[str, Any]]:
    """The exit code and the outcome, also of a flight refused before it began; its links claimed first."""
    from fleetctl.clock import WallClock
    from fleetctl.drivers.mavsdk.connect import connect_fleet
    from fleetctl.drivers.mavsdk.link_claims import claim_links
    from fleetctl.flight.watchdog import Watchdog
    from fleetctl.preflight.runner import FleetLinks, preflight_fleet, preflight_verdict, preflight_view
    from fleetctl.sensors.fleet_sensors import SerialSensors
    from fleetctl.vehicle import ConnectError

    err = Console(stderr=True, highlight=False, soft_wrap=True)
    clock, n = WallClock(), len(config.vehicles)
    with claim_links(config, f"fleetctl {goal.mode}"):  # LinkHeld before anything connects (cli.py: exit 1)
        err.print(f"connecting to {n} vehicle{'' if n == 1 else 's'} ...", markup=False)
        extra: dict[str, Any] = {"preflight": "skipped" if skip_preflight else "passed"}
        if skip_preflight:
            try:
                links = FleetLinks(await connect_fleet(config, clock.now), SerialSensors(config, now=clock.now))
            except ConnectError as exc:
                err.print(f"fleetctl: {exc}", markup=False)
                return 1, flight_outcome(goal.mode, "mavsdk", "connect failed", 1, message=str(exc))
            await links.sensors.start()
            err.print("preflight skipped (--skip-preflight); this is recorded in the flight log", markup=False)
        else:
            checks, kept = await preflight_fleet(
                config, goal.mode, clock.now, keep=True, on_settle=lambda text: err.print(text, markup=False),
                take_over=take_over, goal=goal,  # a goto's goal against each vehicle's PX4 fence
            )
            err.print(preflight_view(checks))
            if kept is None:
                err.print("fleetctl: preflight failed: not arming", markup=False)
                return 1, flight_outcome(goal.mode, "mavsdk", "preflight failed", 1)
            links, extra["preflight"] = kept, preflight_verdict(checks)
        async with links:
            if not yes and not await _confirm_arming(err, [v.id for v in links.vehicles], goal, extra["preflight"]):
                err.print("not armed.", markup=False)
                return 1, flight_outcome(goal.mode, "mavsdk", "not armed", 1)
            watchdog = Watchdog(links.vehicles, timeout_s=config.safety.watchdog_timeout_s)
            handle = FleetHandle(
                links.vehicles, links.sensors, clock, "mavsdk", watchdog=watchdog, connected=True,
                library_logs=library_logs,
            )
            plan = FlightPlan(goal, duration_s, header=extra)
            return await run_mission(config, handle, plan, log_path, screen, lockstep=False)


async def _confirm_arming(err: Console, ids: list[str], goal: Goal, preflight: str) -> bool:
    """Real vehicles are never armed without --yes or a typed confirmation."""
    if not sys.stdin.isatty():
        err.print("fleetctl: refusing to arm real vehicles without --yes (no terminal to confirm on)", markup=False)
        return False
    err.print(f"Preflight {preflight}. About to ARM {len(ids)} vehicles ({', '.join(ids)}) and fly '{goal.mode}'.",
              markup=False)
    err.print("Type 'arm' to arm them: ", end="", markup=False)  # on stderr: stdout may be --json's
    answer = await asyncio.get_running_loop().run_in_executor(None, input)
    return answer.strip().lower() == "arm"


async def run_mission(
    config: FleetConfig, fleet: FleetHandle, plan: FlightPlan, log_path: Path | None, screen: Screen,
    *, lockstep: bool,
) -> tuple[int, dict[str, Any]]:
    """Fly ``plan`` with ``fleet``: the flight log, the live display, Ctrl-C and SIGTERM, the
    summary table (on stderr with ``--json``); the exit code and the outcome (``outcome.py``)."""
    err = Console(stderr=True, highlight=False, soft_wrap=True)
    goal = plan.goal
    path = log_path or default_log_path(goal.mode)
    try:
        writer = FlightLogWriter(path)
    except FileExistsError:
        raise ConfigError(_EXISTING_LOG.format(path=path)) from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write the flight log: {exc.strerror}") from None
    expected = formation_pair_distances_m(len(fleet.vehicles), swarm_gains(config))
    display = flight_display(
        err, lockstep=lockstep, enabled=screen.status, mode=goal.mode, duration_s=plan.duration_s, expected_m=expected
    )
    mission = Mission(
        fleet, config, plan, writer, on_tick=display.update if display else None, on_event=lambda e: _show(err, e)
    )
    loop = asyncio.get_running_loop()
    with contextlib.suppress(NotImplementedError, RuntimeError):
        loop.add_signal_handler(signal.SIGINT, mission.interrupt)
        loop.add_signal_handler(signal.SIGTERM, mission.interrupt)  # as Ctrl-C: a service manager stops us
    reason, message = "", ""
    try:
        with writer, display if display else contextlib.nullcontext():
            reason = (await mission.run()).reason
    except MissionAborted as exc:
        err.print(f"fleetctl: flight aborted: {exc}", markup=False)
        reason, message = "aborted", str(exc)
    finally:
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.remove_signal_handler(signal.SIGINT)
            loop.remove_signal_handler(signal.SIGTERM)
    summary = _print_summary(Console(highlight=False, stderr=screen.as_json), err, path, goal)
    states = vehicle_states(fleet.vehicles, fleet.clock.now(), config.safety.link_timeout_s)
    code = int(flight_exit_code(reason, goal.mode == "goto", mission.vehicles_as_planned is not False))
    return code, flight_outcome(
        goal.mode, fleet.backend, reason, code, flight_log=path, vehicles=states, summary=summary, message=message
    )


def _emit(screen: Screen, outcome: dict[str, Any]) -> None:
    """``--json``: the outcome, alone on stdout."""
    if screen.as_json:
        print(outcome_json(outcome), flush=True)


def _show(err: Console, event: dict[str, Any]) -> None:
    """Every event of fleetctl's own; of the autopilots' texts, warnings and worse."""
    if event["level"] != "info" or "px4_severity" not in event:
        print_event(err, event)


def _print_summary(out: Console, err: Console, path: Path, goal: Goal) -> FlightSummary | None:
    log = read_flight_log(path)
    try:
        summary = summarize(log)
    except ValueError:
        err.print(f"flight log: {path} (no mission flown)", markup=False)
        return None
    out.print(summary_table(summary, f"fleetctl {goal.mode}: summary"))
    out.print(f"flight log: {path}", markup=False, soft_wrap=True)
    return summary
