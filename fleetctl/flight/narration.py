"""What changed this tick, said once: sensors falling back and coming back, tracking pausing,
the autopilots' own status texts and the watchdog's trips. State changes, not states: a fallback
that lasts a minute is one event when it starts and one when it ends."""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from fleetctl.flight.events import EventLog
from fleetctl.flight.height_check import LaserDistrust
from fleetctl.flight.library_logs import LibraryLogs
from fleetctl.flight.px4_fence import Px4FenceViolation, px4_fence_violation
from fleetctl.flight.uwb_check import UwbDistrust
from fleetctl.flight.watchdog import Watchdog
from fleetctl.vehicle import StatusText, Vehicle

__all__ = ["Narrator"]

RECENT_TEXTS = 20  # per vehicle: PX4 says a handful around a failsafe
PX4_REASON_S = 10.0  # a PX4 text this recent explains a vehicle's leaving Offboard (its fence's, say)


class Narrator:
    def __init__(self, events: EventLog, vehicles: Sequence[Vehicle]) -> None:
        n = len(vehicles)
        self.events = events
        self.vehicles = list(vehicles)
        self._pair_fallback = np.zeros((n, n), bool)
        self._laser_fallback = np.zeros(n, bool)
        self._tracking_ok = True
        self.recent_texts: list[deque[StatusText]] = [deque(maxlen=RECENT_TEXTS) for _ in vehicles]

    def pair_fallbacks(self, fallback: NDArray[np.bool_]) -> None:
        """One event a tick for the pairs that started (or stopped) using the GNSS distance.

        One line for all of them: a fleet without UWB has N (N - 1) / 2 such pairs, and an event
        per pair at N = 32 made the first mission tick overrun the watchdog (bench/RESULTS.md)."""
        if np.array_equal(fallback, self._pair_fallback):  # most ticks: nothing to say
            return
        lost = np.argwhere(np.triu(fallback & ~self._pair_fallback, 1))
        back = np.argwhere(np.triu(~fallback & self._pair_fallback, 1))
        if len(lost):
            self.events("warning", f"{self._pairs(lost)}: no fresh UWB range, using the GNSS distance")
        if len(back):
            self.events("info", f"{self._pairs(back)}: UWB range back")
        self._pair_fallback = fallback

    def laser_fallbacks(self, fallback: NDArray[np.bool_], airborne: bool) -> None:
        """Say when a vehicle's height starts or stops coming from PX4's relative altitude.

        Silent until ``airborne`` (the mission): on the ground and in the climb's first metre the
        laser reads "too close". A laser lost later in the climb is told when the mission begins."""
        if not airborne:
            return
        for i in np.flatnonzero(fallback != self._laser_fallback):
            vid = self.vehicles[i].id
            if fallback[i]:
                self.events("warning", "laser stale or invalid: height from PX4's relative altitude", vid)
            else:
                self.events("info", "laser readings back", vid)
        self._laser_fallback = fallback

    def lasers_distrusted(self, distrusted: Sequence[LaserDistrust]) -> None:
        """Say which lasers were distrusted this tick against PX4's altitude (``height_check.py``)."""
        for d in distrusted:
            text = f"{d.reason}: laser distrusted for the rest of the flight; the altitude law takes PX4's altitude"
            self.events("warning", text, self.vehicles[d.vehicle].id, kind="laser_distrusted")

    def uwb_distrusted(self, distrusted: Sequence[UwbDistrust]) -> None:
        """Say which UWB modules were distrusted this tick against GNSS (``uwb_check.py``)."""
        for d in distrusted:
            text = (f"{d.reason}: its UWB module distrusted for the rest of the flight; GNSS for its pairs, "
                    "no target range")
            self.events("warning", text, self.vehicles[d.vehicle].id, kind="uwb_distrusted")

    def tracking(self, ok: bool) -> None:
        if ok != self._tracking_ok:
            if ok:
                self.events("info", "target ranges back: tracking resumed")
            else:
                self.events("warning", "too few fresh target ranges: tracking velocity zero, integral frozen")
            self._tracking_ok = ok

    def status_texts(self) -> None:
        """Every autopilot's texts since the last call, each an event naming its vehicle; the
        recent ones kept (:attr:`recent_texts`) for the failsafes to read PX4's reasons in."""
        with self.events.batch():
            for v, recent in zip(self.vehicles, self.recent_texts, strict=True):
                for text in v.drain_status_texts():
                    self.events.status_text(v.id, text)
                    recent.append(text)

    def px4_fence_breaches(self, now_s: float) -> list[Px4FenceViolation | None]:
        """Per vehicle, the breach of PX4's own fence it reported in the last :data:`PX4_REASON_S`."""
        return [px4_fence_violation(t for t in texts if now_s - t.stamp_s <= PX4_REASON_S)
                for texts in self.recent_texts]

    def library_lines(self, logs: LibraryLogs | None) -> None:
        """The libraries' warnings (MAVSDK's), a line per kind and a count of its repeats."""
        if logs is None:
            return
        for line in logs.drain():
            more = f" ({line.repeats} more like it in {logs.window_s:g} s)" if line.repeats else ""
            self.events(line.level, f"{line.logger}: {line.text}{more}", library=line.logger)

    def late_tick(self, late_s: float, limit_s: float) -> None:
        """Without a watchdog (the simulator), a tick later than the watchdog's limit is said: on
        real vehicles the watchdog would have stopped every vehicle, here MAVSDK's resend flew on."""
        if late_s > limit_s:
            self.events("warning", f"control loop stalled: a tick {late_s:.2f} s late (the watchdog's limit "
                        f"{limit_s:g} s; the simulator has none)", kind="loop_stall")

    def watchdog_trips(self, watchdog: Watchdog | None) -> None:
        if watchdog is None:
            return
        with self.events.batch():
            for trip in watchdog.drain():
                self.events(trip.level, f"watchdog: {trip.text}", trip.vehicle_id)

    def _pairs(self, pairs: np.ndarray, shown: int = 6) -> str:
        names = [f"{self.vehicles[i].id}-{self.vehicles[j].id}" for i, j in pairs]
        more = f" and {len(names) - shown} more" if len(names) > shown else ""
        return ("pair " if len(names) == 1 else "pairs ") + ", ".join(names[:shown]) + more
