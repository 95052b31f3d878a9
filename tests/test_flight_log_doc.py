"""docs/flight-log.md names every field a flight log has: the simulator's track and goto logs, walked
field by field, against the names the page writes in backticks."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from fleetctl.config import default_config

DOC = Path(__file__).resolve().parent.parent / "docs" / "flight-log.md"
DESIGN_FIELDS = {  # ../shared/DESIGN.md "Flight log": the names the contract fixes
    "header": {"type", "version", "started", "mode", "backend", "config", "origin"},
    "tick": {"type", "t", "vehicles", "vehicles[].id", "vehicles[].lat", "vehicles[].lon", "vehicles[].alt",
             "vehicles[].laser", "vehicles[].heading", "vehicles[].vn", "vehicles[].ve", "vehicles[].vd",
             "vehicles[].cmd", "uwb.pairs", "uwb.target", "track", "target_estimate", "truth", "loop.late_ms",
             "loop.compute_ms"},
    "event": {"type", "t", "level", "vehicle", "text"},
}


def field_paths(value: Any, prefix: str = "") -> set[str]:
    """Dotted paths of every field under ``value``; a list of objects is ``name[]``."""
    paths: set[str] = set()
    if isinstance(value, dict):
        for key, item in value.items():
            path = f"{prefix}{key}"
            paths.add(path)
            if isinstance(item, list) and item and all(isinstance(x, dict) for x in item):
                for x in item:
                    paths |= field_paths(x, f"{path}[].")
            elif isinstance(item, dict):
                paths |= field_paths(item, f"{path}.")
    return paths


def log_fields(log) -> dict[str, set[str]]:
    header = dict(log.header)
    config = header.pop("config")
    sections = {"config"} | {f"config.{k}" for k in config}  # the sections; their keys: README "Fleet file"
    fields: dict[str, set[str]] = {"header": field_paths(header) | sections, "tick": set(), "event": set()}
    for tick in log.ticks:
        fields["tick"] |= field_paths(tick)
    for event in log.events:
        fields["event"] |= field_paths(event)
    return fields


def documented() -> set[str]:
    return set(re.findall(r"`([A-Za-z_][\w.\[\]]*)`", DOC.read_text(encoding="utf-8")))


def test_every_field_of_a_track_and_a_goto_log_is_on_the_flight_log_page(fly):
    sim = default_config().sim
    logs = [fly("track", "--duration", "5"),
            fly("goto", f"{sim.origin_lat + 20 / 111_111:.7f}", f"{sim.origin_lon:.7f}")]
    names = documented()
    for log in logs:
        for kind, fields in log_fields(log).items():
            missing = sorted(fields - names)
            assert not missing, f"{log.header['mode']} {kind} fields not in {DOC.name}: {missing}"
    seen = {kind: set().union(*(log_fields(log)[kind] for log in logs)) for kind in DESIGN_FIELDS}
    for kind, fields in DESIGN_FIELDS.items():
        assert fields <= seen[kind], f"DESIGN.md's {kind} fields not written: {sorted(fields - seen[kind])}"
    assert {"goal.lat", "goal_distance", "track_law", "target_estimate.imm_vn", "truth.target.n"} <= (
        seen["header"] | seen["tick"])
