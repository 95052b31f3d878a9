"""What the operator sees while a flight runs, chosen once (:func:`flight_display`), on stderr:

- the live status table (``status.py``) for real vehicles and ``--realtime`` simulator flights;
- a one-line progress bar for lockstep simulator flights, which run faster than a table can be
  read (mission seconds flown of ``--duration``, the phase, for goto the distance to the goal);
- nothing when stderr is not a terminal (a pipe or a file gets no redraws), or with
  ``--no-status``. Events and the summary are printed either way.

A batch of events that says the same for many vehicles (every PX4 saying "Disarmed: no takeoff")
is shown as one line, "200 vehicles: PX4: Disarmed: no takeoff" (:func:`folded_events`); the
flight log keeps every event.

Both are redrawn at most a few times a second of wall time, so drawing does not slow a lockstep
flight down.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn

from fleetctl.flight.status import LiveStatus

__all__ = ["FOLD_FROM", "FlightDisplay", "FlightProgress", "flight_display", "folded_events"]

FOLD_FROM = 5  # this many vehicles saying the same in one batch: one line (four, the thesis's fleet, are shown)


class FlightDisplay(Protocol):
    def __enter__(self) -> Any: ...
    def __exit__(self, *exc: object) -> None: ...
    def update(self, record: dict[str, Any], force: bool = False) -> None: ...


class FlightProgress:
    """``climb | mission 12.3 / 60 s | landing``, as a bar of the mission's seconds."""

    def __init__(self, console: Console, mode: str, duration_s: float, refresh_hz: float = 8.0) -> None:
        self.mode = mode
        self.duration_s = duration_s
        self.min_interval_s = 1.0 / refresh_hz
        self._last_draw = -math.inf
        self._last_record: dict[str, Any] | None = None
        self._mission_t0 = math.nan
        self._progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[clock]}"),
            console=console,
            auto_refresh=False,
            transient=True,
        )
        self._task: TaskID = self._progress.add_task(f"{mode}: connect", total=duration_s, clock="")

    def __enter__(self) -> FlightProgress:
        self._progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._last_record is not None:  # the last frame is the flight's end, however fast it came
            self.update(self._last_record, force=True)
        self._progress.stop()

    def update(self, record: dict[str, Any], force: bool = False) -> None:
        self._last_record = record
        phase, t = str(record["phase"]), float(record["t"])
        if phase == "mission" and math.isnan(self._mission_t0):
            self._mission_t0 = t
        now = time.monotonic()
        if not force and now - self._last_draw < self.min_interval_s:
            return
        self._last_draw = now
        flown = 0.0 if math.isnan(self._mission_t0) else min(t - self._mission_t0, self.duration_s)
        clock = f"mission {flown:5.1f} / {self.duration_s:g} s   (flight t = {t:.1f} s)"
        if record.get("goal_distance") is not None:
            clock += f"   {record['goal_distance']:.1f} m to the goal"
        self._progress.update(self._task, completed=flown, description=f"{self.mode}: {phase}", clock=clock)
        self._progress.refresh()


def flight_display(
    console: Console, *, lockstep: bool, enabled: bool, mode: str, duration_s: float, expected_m: np.ndarray
) -> FlightDisplay | None:
    """The display for this flight, or None (not a terminal, or turned off)."""
    if not enabled or not console.is_terminal:
        return None
    if lockstep:
        return FlightProgress(console, mode, duration_s)
    return LiveStatus(console, expected_m)


def folded_events(records: Sequence[dict[str, Any]], fold_from: int = FOLD_FROM) -> list[dict[str, Any]]:
    """``records`` as the operator sees them: those with the same level and text from
    ``fold_from`` or more vehicles become one record (no ``vehicle``; ``vehicles``: their ids; the
    text "N vehicles: text"), where the first of them was; every other record as it is."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        if r.get("vehicle") is not None:
            groups.setdefault((r["level"], r["text"]), []).append(r)
    shown: list[dict[str, Any]] = []
    for r in records:
        same = groups.get((r["level"], r["text"]), []) if r.get("vehicle") is not None else []
        if len(same) < fold_from:
            shown.append(r)
        elif r is same[0]:
            ids = [x["vehicle"] for x in same]
            shown.append({**r, "vehicle": None, "vehicles": ids, "text": f"{len(ids)} vehicles: {r['text']}"})
    return shown
