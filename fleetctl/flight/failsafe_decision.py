"""One failsafe decision: what is wrong, and what fleetctl does about it (``failsafe.py`` decides,
``orders.py`` carries it out)."""

from __future__ import annotations

from dataclasses import dataclass

from fleetctl.config.actions import FleetAction, VehicleAction

__all__ = ["Failsafe"]


@dataclass(frozen=True, slots=True)
class Failsafe:
    """One decision. ``vehicle`` is an index or None; ``release`` takes it out of the formation;
    ``vehicle_action``: what that vehicle does; ``fleet_action``: what the whole fleet does (``CONTINUE``:
    nothing changes for the others)."""

    kind: str
    text: str
    level: str = "error"
    vehicle: int | None = None
    release: bool = False
    vehicle_action: VehicleAction = VehicleAction.NONE
    fleet_action: FleetAction = FleetAction.CONTINUE
