"""A loaded fleet file as ``fleetctl config check`` shows it (``commands/config_check.py``): the
resolved configuration, every key with the value a flight would use, as TOML that loads back to
the same configuration, and the values the rules derived from it.
"""

from __future__ import annotations

import json
import math
from dataclasses import fields
from typing import Any

from fleetctl.config.rules import formation_shape
from fleetctl.config.schema import SECTIONS, FleetConfig

__all__ = ["derived_values", "resolved_toml"]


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
