"""``fleetctl preflight``: check a real fleet or the simulator's, print, exit code.

``fleetctl preflight -c FLEET.toml`` connects to the fleet file's vehicles and sensors
(:func:`~fleetctl.preflight.runner.preflight_fleet`); ``fleetctl preflight --sim [-c FLEET.toml]``
checks the built-in simulator's fleet (:func:`~fleetctl.preflight.simulated.preflight_sim`). Both
print the table (or ``--json``) and return 0 when nothing failed, 1 otherwise; each runs its own
event loop. A bad fleet file or argument is a :class:`~fleetctl.config.ConfigError` (exit 2). A real
fleet's links are claimed first (``drivers/mavsdk/link_claims.py``): a link another fleetctl holds
is a :class:`~fleetctl.drivers.mavsdk.link_claims.LinkHeld` before anything connects (exit 1).
``take_over`` (``--take-over``): a vehicle found armed, in the air or in Offboard is a warning.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console

from fleetctl.commands.options import ConfigOpt, Scenario, SeedOpt, Start, StartOpt, TakeOverOpt
from fleetctl.config import ConfigError, FleetConfig, PreflightConfig, default_config, load_config

if TYPE_CHECKING:
    from fleetctl.preflight.vehicle_checks import Check

__all__ = ["preflight", "preflight_command", "run_preflight_command", "run_sim_preflight_command"]


def preflight(
    *,
    config: ConfigOpt = None,
    sim: Annotated[bool, typer.Option("--sim", help="Check the built-in simulator's fleet, no hardware.")] = False,
    mode: Annotated[str, typer.Option("--mode", help="The mission to check for: hover, goto or track.")] = "hover",
    as_json: Annotated[bool, typer.Option("--json", help="JSON instead of a table.")] = False,
    scenario: Annotated[
        Scenario | None,
        typer.Option("--scenario", help="Simulator: the body's motion.", show_default="line for track, else hover"),
    ] = None,
    start: StartOpt = Start.square,  # type: ignore[attr-defined]
    seed: SeedOpt = 1,
    take_over: TakeOverOpt = False,
    failures: Annotated[
        bool, typer.Option("--failures", help="Only the checks that warn or fail (the title still counts all).")
    ] = False,
) -> int:
    """Is every vehicle and sensor ready? A table (or JSON); exit 0 when nothing failed, 1 otherwise."""
    body = scenario.value if scenario else None
    return preflight_command(
        config, mode, as_json, sim=sim, scenario=body, start=start.value, seed=seed, take_over=take_over,
        failures=failures,
    )


def preflight_command(
    config_path: Path | None,
    mode: str,
    as_json: bool,
    *,
    sim: bool = False,
    scenario: str | None = None,
    start: str = "square",
    seed: int = 1,
    take_over: bool = False,
    failures: bool = False,
) -> int:
    """``fleetctl preflight``: the fleet file's vehicles, or (``sim``) the simulator's fleet of it;
    ``failures``: only the checks that warn or fail are shown.

    ``scenario`` (the simulator's body) defaults to ``line`` for track, as ``track --sim`` flies.
    """
    from fleetctl.preflight.runner import MODES

    if mode not in MODES:
        raise ConfigError(f"--mode: expected one of {', '.join(MODES)}, got {mode!r}")
    if sim:
        config = load_config(config_path) if config_path else default_config()
        body = scenario or ("line" if mode == "track" else "hover")
        return run_sim_preflight_command(
            config, mode, as_json, scenario=body, start=start, seed=seed, take_over=take_over, failures=failures
        )
    if config_path is None:
        raise ConfigError("preflight needs a fleet file (--config FILE), or --sim for the simulator")
    config = load_config(config_path)
    if not config.vehicles:
        raise ConfigError(f"{config_path}: no [[vehicles]] to check")
    return run_preflight_command(config, mode, as_json, take_over=take_over, failures=failures)


def run_preflight_command(
    config: FleetConfig,
    mode: str = "hover",
    as_json: bool = False,
    *,
    console: Console | None = None,
    preflight: PreflightConfig | None = None,
    take_over: bool = False,
    failures: bool = False,
) -> int:
    """``fleetctl preflight -c F [--mode M] [--json]``: claim, connect, check, print the table or the JSON, close."""
    from fleetctl.drivers.mavsdk.link_claims import claim_links
    from fleetctl.preflight.runner import preflight_fleet

    note = Console(stderr=True, highlight=False)
    with claim_links(config, "fleetctl preflight"):
        checks, _ = asyncio.run(
            preflight_fleet(
                config, mode, time.monotonic, preflight=preflight, on_settle=lambda s: note.print(s, markup=False),
                take_over=take_over,
            )
        )
    return _report(checks, as_json, console, failures=failures)


def run_sim_preflight_command(
    config: FleetConfig,
    mode: str = "hover",
    as_json: bool = False,
    *,
    scenario: str = "hover",
    start: str = "square",
    seed: int = 1,
    console: Console | None = None,
    preflight: PreflightConfig | None = None,
    take_over: bool = False,
    failures: bool = False,
) -> int:
    """``fleetctl preflight --sim``: the simulator's fleet, built as ``--sim`` flies it, checked the same way
    (no link to claim)."""
    from fleetctl.preflight.simulated import preflight_sim

    checks = asyncio.run(
        preflight_sim(config, mode, scenario=scenario, start=start, seed=seed, preflight=preflight, take_over=take_over)
    )
    return _report(checks, as_json, console, failures=failures)


def _report(checks: Sequence[Check], as_json: bool, console: Console | None, *, failures: bool = False) -> int:
    """Print the checks (with ``failures`` only those that warn or fail: 200 vehicles are thousands of
    rows); the exit code, 1 when a check failed."""
    from fleetctl.preflight.report import checks_json, preflight_exit_code, render_checks

    out = console or Console(highlight=False)
    shown = [c for c in checks if c.status != "pass"] if failures else list(checks)
    if as_json:
        out.print_json(json.dumps({**checks_json(checks), "checks": checks_json(shown)["checks"]}))
    else:
        out.print(render_checks(checks, rows=shown))
        if failures:
            passed = len(checks) - len(shown)
            out.print(f"{passed} passing check{'s' * (passed != 1)} not shown (--failures)", markup=False)
    return preflight_exit_code(checks)
