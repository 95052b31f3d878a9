"""``fleetctl config check F``: load a fleet file as every command does, with no vehicle, and show it.

The output is the resolved configuration, every key with the value a flight would use, as TOML
that loads back to the same configuration (a comment line first says what was checked and what
follows from it), or with ``--json`` one object ``{"file", "valid": true, "config", "derived"}``.
A broken rule is the loader's one line and exit code 2; with ``--json`` it is
``{"file", "valid": false, "error"}`` on stdout, still with exit code 2.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path
from typing import Any

from fleetctl.config.fields import ConfigError
from fleetctl.config.loading import load_config
from fleetctl.config.rules import formation_shape
from fleetctl.config.schema import SECTIONS, FleetConfig

__all__ = ["derived_values", "resolved_toml", "run_config_check"]


def derived_values(config: FleetConfig) -> dict[str, Any]:
    """What the rules computed from the file: the fleet's size, the formation at rest (the potential's
    N-gon at equilibrium; the lattice's spacing and its template's radius), the control period."""
    _, side, radius, _ = formation_shape(config)
    sw = config.swarm
    return {
        "vehicles": list(config.vehicle_ids),
        "vehicles_from": "[[vehicles]]" if config.vehicles else "[sim] vehicles",
        "law": sw.law,
        "formation_side_m": round(side, 3),
        "formation_radius_m": round(radius, 3),
        "control_period_s": 1.0 / config.mission.rate_hz,
    }


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # JSON's string escapes are TOML basic-string escapes
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def _table(header: str, section: Any) -> list[str]:
    lines = [header]
    for f in fields(section):
        value = getattr(section, f.name)
        if isinstance(value, float) and math.isnan(value):
            lines.append(f"# {f.name}: not set (the default of its profile)")
        else:
            lines.append(f"{f.name} = {_toml_value(value)}")
    return lines + [""]


def resolved_toml(config: FleetConfig) -> str:
    """Every section and key of ``config`` as TOML, in the README's order, [[vehicles]] after [mission]."""
    lines: list[str] = []
    for name in SECTIONS:
        lines += _table(f"[{name}]", getattr(config, name))
        if name == "mission":
            for vehicle in config.vehicles:
                lines += _table("[[vehicles]]", vehicle)
    return "\n".join(lines).rstrip() + "\n"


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
