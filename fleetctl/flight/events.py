"""A flight's events: each one goes to the flight log at once, to the operator, and stays in a list
for the caller (tests, the summary). Inside :meth:`EventLog.batch` the operator gets them when the
batch ends, those that say the same for many vehicles as one (``display.folded_events``).

Event lines are DESIGN.md's ``{"type": "event", "t", "level", "vehicle", "text"}``; an autopilot's
own status text adds ``"px4_severity"`` (MAVLink's severity name).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from typing import Any

from fleetctl.clock import Clock
from fleetctl.flight.display import folded_events
from fleetctl.flightlog import FlightLogWriter
from fleetctl.vehicle import StatusText, VehicleError

__all__ = ["EventLog", "describe"]


class EventLog:
    def __init__(
        self, clock: Clock, log: FlightLogWriter, on_event: Callable[[dict[str, Any]], None] | None = None
    ) -> None:
        self.clock = clock
        self.log = log
        self.on_event = on_event
        self.t_start = clock.now()
        self.started_utc = datetime.now(UTC)  # the wall-clock time of t = 0 (the log header's "started")
        self.events: list[dict[str, Any]] = []
        self._batch: list[dict[str, Any]] | None = None  # held for the operator until the batch ends

    def __call__(self, level: str, text: str, vehicle: str | None = None, **fields: Any) -> None:
        t = self.clock.now() - self.t_start
        record = {"t": round(t, 3), "level": level, "vehicle": vehicle, "text": text, **fields}
        self.log.event(record)
        record = {"type": "event", **record}
        self.events.append(record)
        if self._batch is not None:
            self._batch.append(record)
        elif self.on_event is not None:
            self.on_event(record)

    @contextmanager
    def batch(self) -> Iterator[None]:
        """Events of one pass over the fleet (its status texts, the end report): logged as they
        come, shown to the operator together when the pass ends, alike ones folded. Nested: the
        outer batch shows them."""
        if self._batch is not None:
            yield
            return
        self._batch = []
        try:
            yield
        finally:
            held, self._batch = self._batch, None
            if self.on_event is not None:
                for record in folded_events(held):
                    self.on_event(record)

    def status_text(self, vehicle_id: str, text: StatusText) -> None:
        """One of the autopilot's own texts, at the event level its severity maps to."""
        self(text.severity.log_level, f"PX4: {text.text}", vehicle_id, px4_severity=text.severity.name)


def describe(exc: BaseException) -> str:
    """An exception as one line for a person: a vehicle error's reason, or the message."""
    if isinstance(exc, VehicleError):
        return exc.reason
    if isinstance(exc, TimeoutError):
        return "timed out"
    return str(exc) or type(exc).__name__
