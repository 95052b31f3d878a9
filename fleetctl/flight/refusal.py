"""A flight refused before it began: its links held by another fleetctl, no vehicle connected,
preflight failed (a simulated flight's too), or arming not confirmed. Nothing was armed; the outcome (``--json``)
says it was refused and why, and a flight log records the attempt: its header (``refused``: the
reason), each preflight check that warned or failed, and the refusal, as events at t = 0, so that
``fleetctl report`` shows what stopped it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fleetctl.config import FleetConfig
from fleetctl.control.goal import Mode
from fleetctl.control.step import Goal
from fleetctl.flight.outcome import flight_outcome
from fleetctl.flightlog import FlightLogWriter
from fleetctl.preflight.checks import Check

__all__ = ["Refusal", "preflight_refusal", "refused_flight"]


@dataclass(frozen=True, slots=True)
class Refusal:
    """Why a flight did not begin: ``reason`` the outcome's ``end_reason`` (``link held``, ``connect
    failed``, ``preflight failed``, ``not armed``), ``message`` the operator's line, ``checks``
    preflight's."""

    reason: str
    message: str
    checks: Sequence[Check] = ()


def preflight_refusal(checks: Sequence[Check]) -> Refusal:
    """A failed preflight's refusal: its message every failed check, ``fleet start area: ...``."""
    failed = "; ".join(f"{c.vehicle or 'fleet'} {c.name}: {c.detail}" for c in checks if c.status == "fail")
    return Refusal("preflight failed", failed, checks)


def refused_flight(
    config: FleetConfig, goal: Goal, path: Path, refusal: Refusal, backend: str = "mavsdk"
) -> tuple[int, dict[str, Any]]:
    """Exit code 1 and the outcome of the refusal, its flight log written to ``path`` (the outcome's
    ``flight_log`` is null when the log could not be written: one already there, an unwritable folder)."""
    logged: Path | None = path
    try:
        with FlightLogWriter(path) as log:
            log.header(
                mode=goal.mode, backend=backend, config=config.as_dict(), origin={},
                vehicles=list(config.vehicle_ids),
                goal=None if goal.mode is not Mode.GOTO else {"lat": goal.lat_deg, "lon": goal.lon_deg},
                refused=refusal.reason,
            )
            for c in refusal.checks:
                if c.status != "pass":
                    level = "error" if c.status == "fail" else "warning"
                    log.event({"t": 0.0, "level": level, "vehicle": c.vehicle, "kind": "preflight",
                               "text": f"preflight {c.name}: {c.detail}"})
            log.event({"t": 0.0, "level": "error", "vehicle": None, "kind": "refused",
                       "text": f"refused before arming ({refusal.reason}): {refusal.message}"})
    except OSError:  # FileExistsError included: the refusal is still said, on stdout and stderr
        logged = None
    outcome = flight_outcome(goal.mode, backend, refusal.reason, 1, flight_log=logged, message=refusal.message)
    return 1, {**outcome, "refused": True}
