"""The ``fleetctl preflight`` command's body: check a real fleet or the simulator's, print, exit code.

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

from rich.console import Console

from fleetctl.config import ConfigError, FleetConfig, PreflightConfig, default_config, load_config
from fleetctl.drivers.mavsdk.link_claims import claim_links
from fleetctl.preflight.report import checks_json, preflight_exit_code, render_checks
from fleetctl.preflight.runner import MODES, preflight_fleet
from fleetctl.preflight.simulated import preflight_sim
from fleetctl.preflight.vehicle_checks import Check

__all__ = ["preflight_command", "run_preflight_command", "run_sim_preflight_command"]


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
) -> int:
    """``fleetctl preflight``: the fleet file's vehicles, or (``sim``) the simulator's fleet of it.

    ``scenario`` (the simulator's body) defaults to ``line`` for track, as ``track --sim`` flies.
    """
    if mode not in MODES:
        raise ConfigError(f"--mode: expected one of {', '.join(MODES)}, got {mode!r}")
    if sim:
        config = load_config(config_path) if config_path else default_config()
        body = scenario or ("line" if mode == "track" else "hover")
        return run_sim_preflight_command(
            config, mode, as_json, scenario=body, start=start, seed=seed, take_over=take_over
        )
    if config_path is None:
        raise ConfigError("preflight needs a fleet file (--config FILE), or --sim for the simulator")
    config = load_config(config_path)
    if not config.vehicles:
        raise ConfigError(f"{config_path}: no [[vehicles]] to check")
    return run_preflight_command(config, mode, as_json, take_over=take_over)


def run_preflight_command(
    config: FleetConfig,
    mode: str = "hover",
    as_json: bool = False,
    *,
    console: Console | None = None,
    preflight: PreflightConfig | None = None,
    take_over: bool = False,
) -> int:
    """``fleetctl preflight -c F [--mode M] [--json]``: claim, connect, check, print the table or the JSON, close."""
    note = Console(stderr=True, highlight=False)
    with claim_links(config, "fleetctl preflight"):
        checks, _ = asyncio.run(
            preflight_fleet(
                config, mode, time.monotonic, preflight=preflight, on_settle=lambda s: note.print(s, markup=False),
                take_over=take_over,
            )
        )
    return _report(checks, as_json, console)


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
) -> int:
    """``fleetctl preflight --sim``: the simulator's fleet, built as ``--sim`` flies it, checked the same way
    (no link to claim)."""
    checks = asyncio.run(
        preflight_sim(config, mode, scenario=scenario, start=start, seed=seed, preflight=preflight, take_over=take_over)
    )
    return _report(checks, as_json, console)


def _report(checks: Sequence[Check], as_json: bool, console: Console | None) -> int:
    out = console or Console(highlight=False)
    if as_json:
        out.print_json(json.dumps(checks_json(checks)))
    else:
        out.print(render_checks(checks))
    return preflight_exit_code(checks)
