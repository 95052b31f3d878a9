"""A flight's outcome as one JSON object (``--json`` on ``hover``, ``goto``, ``track``).

Printed alone on stdout (everything else goes to stderr), so ``fleetctl track --sim --json | jq``
works. Fields:

- ``command``, ``backend`` (``sim`` | ``mavsdk``), ``flight_log`` (its path; a refused
  flight's records the attempt; null when no log could be written), ``exit_code``;
- ``end_reason``: the mission's (``duration``, ``arrived``, ``interrupted``, ``landed``, ``climb
  timeout``, ``failsafe: ...``, ``landing timeout``), or ``aborted`` (``message`` says why),
  ``link held``, ``connect failed``, ``preflight failed``, ``not armed`` (``message`` too);
- ``vehicles``: each vehicle's last known state: ``id``, ``linked`` (its position or heartbeats
  still come: ``flight/inputs.py``), ``position`` (a valid position within the link timeout),
  ``armed``, ``in_air``, ``mode``, ``alt_rel_m``, ``battery_pct``, ``lat``, ``lon``;
  and ``every_vehicle_landed_and_disarmed`` (null when no vehicle's state is known: a flight
  refused before it connected);
- ``refused``: true for a flight refused before it began (``link held``, ``connect failed``,
  ``preflight failed``, ``not armed``; ``message`` says why, and ``flight_log`` records the
  attempt: ``flight/refusal.py``);
- ``summary``: the end-of-flight numbers (``fleetctl.analysis.metrics.FlightSummary``'s fields,
  units in their names), null when no mission was flown; for goto its ``goto`` holds
  ``time_to_arrive_s`` (null: not arrived), ``final_distance_m``, ``path_length_m`` and the rest;
- ``ulogs``: the PX4 logs pulled after the flight (``--pull-logs``), paths.

JSON has no NaN: a number that is not finite is null.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fleetctl.analysis.metrics import FlightSummary
from fleetctl.flight.ending import landed_and_disarmed
from fleetctl.flight.inputs import is_linked
from fleetctl.flightlog import json_ready
from fleetctl.vehicle import Vehicle

__all__ = ["flight_outcome", "outcome_json", "summary_fields", "vehicle_states"]


def summary_fields(summary: FlightSummary) -> dict[str, Any]:
    """Every field of the summary (the goto result nested under ``goto``), JSON-ready."""
    fields: dict[str, Any] = json_ready(dataclasses.asdict(summary))
    if summary.goto is not None:
        fields["goto"]["arrived"] = summary.goto.arrived
    return fields


def vehicle_states(vehicles: Sequence[Vehicle], now_s: float, link_timeout_s: float) -> list[dict[str, Any]]:
    """Each vehicle's last known state, from its latest telemetry."""
    states = []
    for v in vehicles:
        t = v.telemetry()
        states.append(json_ready({
            "id": v.id,
            "linked": is_linked(t, now_s, link_timeout_s),
            "position": t.is_valid and now_s - t.stamp_s <= link_timeout_s,
            "armed": bool(t.armed),
            "in_air": bool(t.in_air),
            "mode": str(t.mode),
            "alt_rel_m": round(t.alt_rel_m, 2),  # NaN stays NaN, and json_ready makes it null
            "battery_pct": t.battery_pct,
            "lat": t.lat_deg,
            "lon": t.lon_deg,
        }))
    return states


def flight_outcome(
    command: str,
    backend: str,
    end_reason: str,
    exit_code: int,
    *,
    flight_log: Path | None = None,
    vehicles: list[dict[str, Any]] | None = None,
    summary: FlightSummary | None = None,
    message: str = "",
    ulogs: Sequence[Path] = (),
) -> dict[str, Any]:
    states = vehicles or []
    outcome: dict[str, Any] = {
        "command": command,
        "backend": backend,
        "end_reason": end_reason,
        "exit_code": exit_code,
        "flight_log": str(flight_log) if flight_log is not None else None,
        "vehicles": states,
        "every_vehicle_landed_and_disarmed": (
            all(landed_and_disarmed(s["linked"], s["armed"], s["in_air"]) for s in states) if states else None
        ),
        "summary": summary_fields(summary) if summary is not None else None,
        "ulogs": [str(p) for p in ulogs],
    }
    if message:
        outcome["message"] = message
    return outcome


def outcome_json(outcome: dict[str, Any]) -> str:
    """One line of JSON (no NaN: ``allow_nan=False`` proves it)."""
    return json.dumps(outcome, allow_nan=False)
