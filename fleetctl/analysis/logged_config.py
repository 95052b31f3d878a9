"""The fleet file a flight flew with, read back from its log's header as the typed :class:`FleetConfig`.

The header holds ``FleetConfig.as_dict()`` (``flight/launch.py``), with NaN written as null. Reading
it through the config's own sections keeps each default in one place (``config/schema.py``): a key
missing from an older log takes today's default, null takes the field's default (the fields that
may be NaN default to NaN), and a key today's schema no longer has is left out. A value the schema
refuses is the log's fault: :class:`FlightLogError` names it.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from fleetctl.config import ConfigError, FleetConfig
from fleetctl.config.fields import build
from fleetctl.config.schema import SECTIONS
from fleetctl.flightlog import FlightLog, FlightLogError

__all__ = ["logged_config"]


def logged_config(log: FlightLog) -> FleetConfig:
    """The log's ``config`` as a :class:`FleetConfig` (its ``[[vehicles]]`` left out: the log's own
    ``vehicles`` name them)."""
    raw = log.header.get("config") or {}
    if not isinstance(raw, dict):
        raise FlightLogError(f"{log.path}: header config: expected an object, got {type(raw).__name__}")
    sections = {name: _section(cls, raw.get(name), log, name) for name, cls in SECTIONS.items()}
    return FleetConfig(source=f"{log.path} (header)", **sections)


def _section(cls: type, table: Any, log: FlightLog, name: str) -> Any:
    if table is None:
        table = {}
    if not isinstance(table, dict):
        raise FlightLogError(f"{log.path}: header config [{name}]: expected an object, got {table!r}")
    known = {f.name for f in fields(cls)}
    values = {k: v for k, v in table.items() if k in known and v is not None}
    try:
        return build(cls, values, f"{log.path}: header config", f"[{name}]")
    except ConfigError as exc:
        raise FlightLogError(str(exc)) from None
