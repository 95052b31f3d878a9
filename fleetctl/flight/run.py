"""Running one flight for the command line: build the backend, run the mission, print the summary.

``fly_sim`` builds the simulated fleet of a :class:`SimFlight` and runs the preflight checks that
mean something in the simulator (``preflight/sim_flight.py``); ``fly_real``
runs preflight on the fleet file's vehicles, asks before arming (unless a :class:`RealFlight`'s
``yes``) and adds the dead-man watchdog. Either refuses a failed preflight before arming
(``refusal.py``), unless ``skip_preflight``. ``commands/fly.py`` turns the options into either. Both then go through
:func:`run_mission`: the flight log, the live status, Ctrl-C and SIGTERM, the exit code.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.console import Console

from fleetctl.analysis.metrics import FlightSummary, summarize
from fleetctl.config import ConfigError, FleetConfig
from fleetctl.control.goal import Mode
from fleetctl.control.step import Goal, formation_pair_distances_m
from fleetctl.flight.control_params import swarm_gains
from fleetctl.flight.display import flight_display
from fleetctl.flight.exit_codes import flight_exit_code
from fleetctl.flight.library_logs import LibraryLogs, captured_library_logs
from fleetctl.flight.mission import FleetHandle, FlightPlan, Mission, MissionAborted
from fleetctl.flight.outcome import flight_outcome, outcome_json, vehicle_states
from fleetctl.flight.refusal import Refusal, preflight_refusal, refused_flight
from fleetctl.flight.status import print_event, summary_table
from fleetctl.flightlog import FlightLogWriter, default_log_path, read_flight_log
from fleetctl.sim.scenarios import Scenario, Start

__all__ = ["RealFlight", "Screen", "SimFlight", "fly_real", "fly_sim", "run_mission"]
_EXISTING_LOG = "{path}: the flight log already exists; choose another --log"


@dataclass(frozen=True, slots=True)
class Screen:
    """What the operator asked to see: ``as_json`` the outcome as JSON on stdout (the rest on
    stderr); ``status`` the live table or progress bar on a terminal; ``pull_logs`` the PX4 logs."""

    as_json: bool = False
    status: bool = True
    pull_logs: bool = False


@dataclass(frozen=True, slots=True)
class SimFlight:
    """What to fly in the simulator: the goal for ``duration_s`` of mission, the log's path (None:
    ``flights/<UTC time>-<mode>.jsonl``), the body's motion, the vehicles' start, the seed,
    ``realtime`` (wall-clock speed) or lockstep, and ``skip_preflight``."""

    goal: Goal
    duration_s: float
    log_path: Path | None = None
    scenario: Scenario = Scenario.hover  # type: ignore[attr-defined]
    start: Start = Start.square  # type: ignore[attr-defined]
    seed: int = 1
    realtime: bool = False
    skip_preflight: bool = False


@dataclass(frozen=True, slots=True)
class RealFlight:
    """What to fly with the fleet file's vehicles: the goal for ``duration_s``, the log's path,
    ``yes`` to arm without asking, ``skip_preflight``, ``take_over`` (a vehicle found flying is a
    preflight warning)."""

    goal: Goal
    duration_s: float
    log_path: Path | None = None
    yes: bool = False
    skip_preflight: bool = False
    take_over: bool = False


async def fly_sim(config: FleetConfig, flight: SimFlight, screen: Screen = Screen()) -> int:
    """Build the simulated fleet, check it (a failure refuses, as a real flight's), fly it."""
    from fleetctl.drivers.sim import build_sim_fleet
    from fleetctl.preflight.report import preflight_exit_code, preflight_verdict, preflight_view
    from fleetctl.preflight.sim_flight import sim_flight_checks

    path = flight.log_path or default_log_path(flight.goal.mode)
    if path.exists():
        raise ConfigError(_EXISTING_LOG.format(path=path))
    fleet = build_sim_fleet(config, flight.scenario, flight.start, flight.seed, realtime=flight.realtime)
    verdict = "skipped"
    if not flight.skip_preflight:
        checks = sim_flight_checks(config, fleet, flight.goal)
        verdict = preflight_verdict(checks)
        err = Console(stderr=True, highlight=False, soft_wrap=True)
        if verdict != "passed":  # warnings or failures: said; all passed: nothing (the quick start's output)
            err.print(preflight_view(checks, "fleetctl preflight --sim"))
        if preflight_exit_code(checks):
            err.print("fleetctl: preflight failed: not arming", markup=False)
            code, outcome = refused_flight(config, flight.goal, path, preflight_refusal(checks), "sim")
            _emit(screen, outcome)
            return code
    origin = {"lat": config.sim.origin_lat, "lon": config.sim.origin_lon}
    handle = FleetHandle(fleet.vehicles, fleet.sensors, fleet.clock, "sim", origin=origin, truth=fleet.truth)
    world = {"scenario": str(flight.scenario), "start": str(flight.start), "seed": flight.seed,
             "realtime": flight.realtime}
    plan = FlightPlan(flight.goal, flight.duration_s, header={"sim": world, "preflight": verdict})
    code, outcome = await run_mission(config, handle, plan, path, screen, lockstep=not flight.realtime)
    _emit(screen, outcome)
    return code


async def fly_real(config: FleetConfig, flight: RealFlight, screen: Screen = Screen()) -> int:
    """Preflight (a failure refuses to arm, a warning asks unless --yes), confirm, fly, close; MAVSDK's
    warnings go to the flight log, rate-limited (library_logs.py); a refusal is an outcome too (--json),
    and leaves a flight log of the attempt (``refusal.py``)."""
    path = flight.log_path or default_log_path(flight.goal.mode)
    if path.exists():  # said before connecting and preflight, not after (the writer checks again)
        raise ConfigError(_EXISTING_LOG.format(path=path))
    with captured_library_logs() as library_logs:
        code, outcome = await _fly_real(config, flight, path, library_logs, screen)
    if screen.pull_logs and outcome["flight_log"] is not None and not outcome.get("refused"):
        from fleetctl.px4logs.pull import pull_after_flight

        outcome["ulogs"] = [str(p) for p in await pull_after_flight(config, path, outcome)]
    _emit(screen, outcome)
    return code


async def _fly_real(
    config: FleetConfig, flight: RealFlight, log_path: Path, library_logs: LibraryLogs, screen: Screen
) -> tuple[int, dict[str, Any]]:
    """The exit code and the outcome, also of a flight refused before it began; its links claimed first."""
    from fleetctl.drivers.mavsdk.link_claims import ClaimError, claim_links

    err = Console(stderr=True, highlight=False, soft_wrap=True)
    with contextlib.ExitStack() as claimed:
        try:  # LinkHeld before anything connects: refused, exit 1
            claimed.enter_context(claim_links(config, f"fleetctl {flight.goal.mode}"))
        except ClaimError as exc:
            err.print(f"fleetctl: error: {exc}", markup=False)
            return refused_flight(config, flight.goal, log_path, Refusal("link held", str(exc)))
        return await _fly_claimed(config, flight, log_path, library_logs, screen, err)


async def _fly_claimed(
    config: FleetConfig, flight: RealFlight, log_path: Path, library_logs: LibraryLogs, screen: Screen, err: Console
) -> tuple[int, dict[str, Any]]:
    """Connect (and preflight), confirm, fly: the exit code and the outcome, a refusal's too."""
    from fleetctl.clock import WallClock
    from fleetctl.drivers.mavsdk.connect import connect_fleet
    from fleetctl.flight.watchdog import Watchdog
    from fleetctl.preflight.report import preflight_verdict, preflight_view
    from fleetctl.preflight.runner import FleetLinks, preflight_fleet
    from fleetctl.sensors.fleet_sensors import SerialSensors
    from fleetctl.vehicle import ConnectError

    goal = flight.goal
    clock, n = WallClock(), len(config.vehicles)
    err.print(f"connecting to {n} vehicle{'' if n == 1 else 's'} ...", markup=False)
    extra: dict[str, Any] = {"preflight": "skipped" if flight.skip_preflight else "passed"}
    if flight.skip_preflight:
        try:
            links = FleetLinks(await connect_fleet(config, clock.now), SerialSensors(config, now=clock.now))
        except ConnectError as exc:
            err.print(f"fleetctl: {exc}", markup=False)
            return refused_flight(config, goal, log_path, Refusal("connect failed", str(exc)))
        await links.sensors.start()
        err.print("preflight skipped (--skip-preflight); this is recorded in the flight log", markup=False)
    else:
        checks, kept = await preflight_fleet(
            config, goal.mode, clock.now, keep=True, on_settle=lambda text: err.print(text, markup=False),
            take_over=flight.take_over, goal=goal,  # a goto's goal against each vehicle's PX4 fence
        )
        err.print(preflight_view(checks))
        if kept is None:
            err.print("fleetctl: preflight failed: not arming", markup=False)
            return refused_flight(config, goal, log_path, preflight_refusal(checks))
        links, extra["preflight"] = kept, preflight_verdict(checks)
    async with links:
        ids = [v.id for v in links.vehicles]
        if not flight.yes and not await _confirm_arming(err, ids, goal, extra["preflight"]):
            err.print("not armed.", markup=False)
            why = "arming not confirmed (--yes, or 'arm' typed on a terminal)"
            return refused_flight(config, goal, log_path, Refusal("not armed", why))
        watchdog = Watchdog(links.vehicles, timeout_s=config.safety.watchdog_timeout_s)
        handle = FleetHandle(
            links.vehicles, links.sensors, clock, "mavsdk", watchdog=watchdog, connected=True,
            library_logs=library_logs,
        )
        plan = FlightPlan(goal, flight.duration_s, header=extra)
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
    code = int(flight_exit_code(reason, goal.mode is Mode.GOTO, mission.vehicles_as_planned is not False))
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
