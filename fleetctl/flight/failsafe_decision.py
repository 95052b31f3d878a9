"""One failsafe decision: what is wrong, and what fleetctl does about it (``failsafe.py`` decides,
``orders.py`` carries it out)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Failsafe"]


@dataclass(frozen=True, slots=True)
class Failsafe:
    """One decision. ``vehicle`` is an index or None; ``release`` takes it out of the formation;
    ``vehicle_action`` is "land", "hold" or "" for that vehicle; ``fleet_action`` is "hold", "land" or ""."""

    kind: str
    text: str
    level: str = "error"
    vehicle: int | None = None
    release: bool = False
    vehicle_action: str = ""
    fleet_action: str = ""
