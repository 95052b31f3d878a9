"""``fleetctl params apply -c FLEET.toml [--yes]``: set the fleet file's PX4 parameter profile and
fence on every vehicle (``preflight/params_apply.py``), after a typed confirmation or ``--yes``.

Exit codes: 0 every change acknowledged and read back (or none needed); 1 otherwise, or no
confirmation; 2 no fleet file, or one without ``[[vehicles]]``.
"""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console

from fleetctl.commands.options import ConfigOpt
from fleetctl.config import ConfigError, load_config
from fleetctl.drivers.mavsdk.link_claims import claim_links

if TYPE_CHECKING:
    from fleetctl.preflight.params_apply import Change

__all__ = ["apply", "params_apply_command"]


def apply(
    *,
    config: ConfigOpt = None,
    yes: Annotated[
        bool, typer.Option("--yes", "-y", help="Set the parameters without asking (else a typed 'apply').")
    ] = False,
) -> int:
    """Set the fleet file's PX4 parameter profile on every vehicle (old -> new shown; asks unless --yes)."""
    return params_apply_command(config, yes)


def params_apply_command(config_path: Path | None, yes: bool, *, console: Console | None = None) -> int:
    """``fleetctl params apply``: its own event loop; asks on the terminal unless ``yes``."""
    if config_path is None:
        raise ConfigError("params apply needs a fleet file (--config FILE)")
    config = load_config(config_path)
    if not config.vehicles:
        raise ConfigError(f"{config_path}: no [[vehicles]] to set parameters on")
    from fleetctl.preflight.params_apply import params_apply

    out = console or Console(highlight=False)

    def confirm(needed: list[Change]) -> bool:
        if yes:
            return True
        if not sys.stdin.isatty():
            out.print("fleetctl: refusing to change parameters without --yes (no terminal to confirm on)",
                      markup=False)
            return False
        vehicles = sorted({c.vehicle for c in needed})
        out.print(f"About to set {len(needed)} parameters on {len(vehicles)} vehicles ({', '.join(vehicles)}).",
                  markup=False)
        return input("Type 'apply' to set them: ").strip().lower() == "apply"

    with claim_links(config, "fleetctl params apply"):  # one fleetctl per fleet: LinkHeld before connecting
        return asyncio.run(params_apply(config, confirm, out))
