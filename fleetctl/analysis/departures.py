"""Which vehicles left the formation during a flight, when, and why: read back from a flight log.

A vehicle is in the formation at a tick when the tick's ``active`` says so (linked, a fresh
position, not released by a failsafe: ``flight/inputs.py``). It *left* at the first tick it is out
after a tick it was in (or at the first tick, if it never was in). Why is told by the event that
released it: the events of that vehicle (their ``vehicle`` field) from :data:`LOOKBACK_S` before
that tick to :data:`LOOKAHEAD_S` after it, the latest one at or before the tick first. The mission
loop logs a failsafe in the tick it decides it and the vehicle is out from the next
(``flight/orders.py`` ``carry_out``); a silent vehicle is out when its position is
``link_timeout_s`` old, and its link is declared lost when its heartbeats are silent too
(``flight/inputs.py`` ``heartbeat_timeout_s``): 0.5 s after it left, in the simulator. With no
event to say why, a vehicle whose position is null in its first tick out left for want of one.

:data:`REASONS` is the one table from an event to a reason: its ``kind`` field when the event has
one (``flight/failsafe.py``'s ``Failsafe.kind``), else the start of its text. A new way of
leaving is one row there; an event whose ``kind`` is not in the table still names the vehicle,
with the reason :attr:`DepartureReason.OTHER` and the event's own text.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from fleetctl.flightlog import FlightLog

__all__ = [
    "LOOKAHEAD_S",
    "LOOKBACK_S",
    "REASONS",
    "Departure",
    "DepartureReason",
    "departures",
    "reason_of",
    "vehicle_ids",
]

LOOKBACK_S = 1.0  # an event this long before the first tick out can be why (a tick or a few missed)
LOOKAHEAD_S = 2.0  # ... or this long after it: a lost link is declared when its heartbeats stop too


class DepartureReason(StrEnum):
    LINK_LOST = "link lost"
    LEFT_OFFBOARD = "left offboard (a pilot or PX4 took it)"
    LOW_BATTERY = "low battery"
    NO_POSITION = "no position"
    ON_GROUND = "on the ground during the flight"
    BELOW_FLOOR = "below the mission's floor"
    LASER_DISTRUSTED = "laser distrusted"
    OTHER = "other"  # an event of a kind the table does not know: its text says why
    NOT_LOGGED = "no event says why"


# (event kind, start of the event's text (lower case), reason): one row per way of leaving
REASONS: tuple[tuple[str, str, DepartureReason], ...] = (
    ("link_lost", "link lost", DepartureReason.LINK_LOST),
    ("mode_change", "left offboard", DepartureReason.LEFT_OFFBOARD),
    ("low_battery", "battery ", DepartureReason.LOW_BATTERY),
    ("no_position", "no position", DepartureReason.NO_POSITION),
    ("ground_contact", "on the ground during the flight", DepartureReason.ON_GROUND),
    ("below_floor", "", DepartureReason.BELOW_FLOOR),  # its text begins with the height
    ("laser_distrusted", "laser distrusted", DepartureReason.LASER_DISTRUSTED),
)


@dataclass(frozen=True)
class Departure:
    """One vehicle's exit from the formation."""

    vehicle: str  # its id
    t_s: float  # the first tick it was out, seconds since the flight's start
    mission_t_s: float  # ... since the mission began (negative: in the climb)
    phase: str  # the phase of that tick: "climb", "mission", "held", "land"
    reason: DepartureReason
    event_text: str = ""  # the event that says why ("" when none does)
    event_t_s: float = float("nan")  # when it was logged, seconds since the flight's start


def vehicle_ids(log: FlightLog) -> list[str]:
    """The vehicle ids in formation order: the header's, else the first tick's."""
    ids = log.header.get("vehicles")
    if isinstance(ids, list) and ids:
        return [str(i) for i in ids]
    return [str(v.get("id", k)) for k, v in enumerate(log.ticks[0]["vehicles"])] if log.ticks else []


def reason_of(event: dict[str, Any]) -> DepartureReason | None:
    """The reason an event gives for a vehicle's exit: by its ``kind`` when it has one, else by the
    start of its text; None when it is not about leaving the formation."""
    kind = event.get("kind")
    text = str(event.get("text") or "").lower()
    for row_kind, start, reason in REASONS:
        if kind == row_kind or (kind is None and start and text.startswith(start)):
            return reason
    return DepartureReason.OTHER if kind is not None else None


def departures(log: FlightLog, ids: list[str], mission_start_s: float) -> list[Departure]:
    """Every exit from the formation over the whole flight, in time order. ``ids``: the vehicle ids
    in formation order (the order of ``active``); ``mission_start_s``: the mission's first tick."""
    ticks = log.ticks
    if not ticks:
        return []
    active = np.array([t.get("active") or [True] * len(t["vehicles"]) for t in ticks], bool)
    t_s = np.array([t["t"] for t in ticks], float)
    left = np.zeros_like(active)
    left[0] = ~active[0]
    left[1:] = active[:-1] & ~active[1:]
    out = []
    for k, i in zip(*np.nonzero(left), strict=True):
        event, reason = _why(log.events, ids[i], float(t_s[k]))
        where = ticks[k]["vehicles"][i]
        if reason is DepartureReason.NOT_LOGGED and (where.get("lat") is None or where.get("lon") is None):
            reason = DepartureReason.NO_POSITION
        out.append(
            Departure(
                vehicle=ids[i],
                t_s=float(t_s[k]),
                mission_t_s=round(float(t_s[k] - mission_start_s), 3),
                phase=str(ticks[k].get("phase", "mission")),
                reason=reason,
                event_text=str(event.get("text", "")) if event else "",
                event_t_s=float(event["t"]) if event else float("nan"),
            )
        )
    return sorted(out, key=lambda d: (d.t_s, ids.index(d.vehicle)))


def _why(events: list[dict[str, Any]], vehicle: str, t_out_s: float) -> tuple[dict[str, Any] | None, DepartureReason]:
    """The event that released ``vehicle`` around ``t_out_s`` and its reason: of the errors the
    table knows (a failsafe that releases a vehicle is an error; a warning such as a distrusted
    laser does not release it), else of any event it knows, else of those of an unknown kind, the
    latest at or before it, else the first after it, within the window."""
    near = [
        (e, r)
        for e in events
        if e.get("vehicle") == vehicle
        and t_out_s - LOOKBACK_S <= float(e.get("t", np.nan)) <= t_out_s + LOOKAHEAD_S
        and (r := reason_of(e)) is not None
    ]
    known = [er for er in near if er[1] is not DepartureReason.OTHER]
    for candidates in ([er for er in known if er[0].get("level") == "error"], known, near):
        before = [er for er in candidates if float(er[0]["t"]) <= t_out_s]
        if before:
            return before[-1]
        if candidates:
            return candidates[0]
    return None, DepartureReason.NOT_LOGGED
