"""``fleetctl config check F``: load a fleet file as every command does, with no vehicle, and show it.

The output is the resolved configuration (``config/resolved.py``), every key with the value a
flight would use, as TOML that loads back to the same configuration (a comment line first says what
was checked and what follows from it), or with ``--json`` one object
``{"file", "valid": true, "config", "derived"}``. A broken rule is the loader's one line and exit
code 2; with ``--json`` it is ``{"file", "valid": false, "error"}`` on stdout, still with exit code 2.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from fleetctl.config import ConfigError, load_config
from fleetctl.config.resolved import derived_values, resolved_toml

__all__ = ["config_check", "run_config_check"]


def config_check(
    *,
    path: Annotated[Path, typer.Argument(help="The fleet file (TOML).", dir_okay=False)],
    as_json: Annotated[bool, typer.Option("--json", help="JSON instead of TOML.")] = False,
) -> int:
    """Load a fleet file as every command does, without vehicles; print every key as a flight uses it."""
    return run_config_check(path, as_json)


def run_config_check(path: Path, as_json: bool, write: Callable[[str], Any] | None = None) -> int:
    """Validate ``path`` and write the resolved configuration (to stdout unless ``write``); returns the
    exit code, 0 or 2."""
    write = write or sys.stdout.write
    try:
        config = load_config(path)
    except ConfigError as exc:
        if not as_json:
            raise
        write(json.dumps({"file": str(path), "valid": False, "error": str(exc)}) + "\n")
        return 2
    derived = derived_values(config)
    if as_json:
        write(json.dumps({"file": str(path), "valid": True, "config": config.as_dict(), "derived": derived}) + "\n")
        return 0
    ids = derived["vehicles"]
    write(
        f"# {path}: valid. {len(ids)} vehicles from {derived['vehicles_from']} ({', '.join(ids)}); {config.swarm.law} "
        f"formation side {derived['formation_side_m']:.2f} m, radius {derived['formation_radius_m']:.2f} m inside the "
        f"{config.safety.geofence_radius_m:g} m geofence; h_des {config.swarm.h_des:g} m below "
        f"{config.safety.max_altitude_m:g} m. Every key as a flight would use it:\n\n"
        + resolved_toml(config)
    )
    return 0
