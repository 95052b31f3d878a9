"""A flight's contract: what the mission is given (the plan, the fleet that flies it) and what it
gives back (a result, or :class:`MissionAborted` naming the vehicle and why)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from fleetctl.clock import Clock
from fleetctl.control.step import Goal
from fleetctl.flight.library_logs import LibraryLogs
from fleetctl.flight.watchdog import Watchdog
from fleetctl.sensors.base import SensorSource
from fleetctl.vehicle import Vehicle

__all__ = ["FleetHandle", "FlightPlan", "MissionAborted", "MissionResult"]


class MissionAborted(Exception):
    """The flight could not start or go on; the message says which vehicle and why."""


@dataclass(frozen=True, slots=True)
class FlightPlan:
    """What to fly: the goal, and for how long (mission seconds after the climb; a fleet holding
    then lands). ``header`` adds fields to the log's header."""

    goal: Goal
    duration_s: float
    header: dict[str, Any] = field(default_factory=dict)


@dataclass
class FleetHandle:
    """What flies it: the vehicles, their sensors and clock, and what the backend adds."""

    vehicles: Sequence[Vehicle]
    sensors: SensorSource
    clock: Clock
    backend: str  # "sim" or "mavsdk", for the log's header
    origin: dict[str, float] | None = None  # the log's origin; default: the fleet's mean position
    truth: Callable[[], dict[str, Any]] | None = None  # simulator: ground truth for each tick
    watchdog: Watchdog | None = None  # kicked every tick once offboard streams
    connected: bool = False  # the vehicles were connected already (connect_fleet)
    library_logs: LibraryLogs | None = None  # MAVSDK's log lines, for the flight log


@dataclass
class MissionResult:
    reason: str  # "duration", "arrived", "interrupted", "climb timeout", "failsafe: ...", ...
    ticks: int
    missed_ticks: int
    events: list[dict[str, Any]] = field(default_factory=list)
