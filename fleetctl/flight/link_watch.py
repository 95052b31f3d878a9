"""Each vehicle's link in flight, as its driver measures it (``fleetctl/link_quality.py``): into the
flight log, and a link degrading below what the laws need told before it becomes "link lost".

Every :data:`REPORT_S` one ``link`` event gives each measured vehicle's loss, position rate, worst
gap and command round trip over the last :data:`WINDOW_S` (``links``: vehicle id -> those numbers).
Every :data:`CHECK_S` each link is judged much as preflight judges it (``preflight/link_checks.py``):
more than ``[preflight] link_loss_max`` lost, a position under ``MIN_RATE_SHARE`` of the loop's
rate, or silent now for half of ``[safety] link_timeout_s`` (now, not a gap earlier in the
window: every vehicle showed one of 0.55 s from before the arm through a 5 % link, bench radio at
faf5f64). A link that falls below is a ``link_degraded`` warning, once, and its return a
``link_recovered`` info. Link lost itself stays the failsafes' (position older than
``link_timeout_s``). A backend that measures nothing (the simulator) is skipped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from fleetctl.config import FleetConfig
from fleetctl.flight.events import EventLog
from fleetctl.link_quality import LinkQuality
from fleetctl.preflight.link_checks import MIN_RATE_SHARE
from fleetctl.vehicle import Vehicle

__all__ = ["CHECK_S", "KINDS", "REPORT_S", "WINDOW_S", "LinkWatch", "degraded"]

KINDS = ("link", "link_degraded", "link_recovered")  # the events' kinds

CHECK_S = 0.25  # a silence of half link_timeout_s (0.5 s) is seen before the whole
REPORT_S = 10.0
WINDOW_S = 10.0  # the drivers' meter window (the MAVSDK vehicle's LINK_WINDOW_S): 250 positions at 25 Hz


def degraded(q: LinkQuality, config: FleetConfig) -> str:
    """Why ``q`` is below what the laws need, or ''."""
    pf, rate, timeout = config.preflight, config.mission.rate_hz, config.safety.link_timeout_s
    if q.loss > pf.link_loss_max:
        return f"more than [preflight] link_loss_max = {100 * pf.link_loss_max:g} % lost"
    if q.rate_hz < rate * MIN_RATE_SHARE:
        return f"position under {MIN_RATE_SHARE:.0%} of the loop's {rate:g} Hz"
    if q.silent_s >= timeout / 2:
        return f"silent for half of [safety] link_timeout_s = {timeout:g} s"
    return ""


class LinkWatch:
    def __init__(self, vehicles: Sequence[Vehicle], events: EventLog, config: FleetConfig) -> None:
        self.vehicles, self.events, self.config = list(vehicles), events, config
        self._next_check_s = self._next_report_s = -math.inf
        self._degraded: set[str] = set()

    def watch(self, now: float) -> None:
        """Judge each link every :data:`CHECK_S` and report them every :data:`REPORT_S` (module docstring)."""
        if now < self._next_check_s:
            return
        self._next_check_s = now + CHECK_S
        measured: dict[str, LinkQuality] = {}
        for v in self.vehicles:
            q = v.status().link_quality
            if q is None:
                continue
            measured[v.id] = q
            why = degraded(q, self.config)
            if why and v.id not in self._degraded:
                self.events("warning", f"link degrading: {q.text()}: {why}", v.id, kind="link_degraded")
                self._degraded.add(v.id)
            elif not why and v.id in self._degraded:
                self.events("info", f"link recovered: {q.text()}", v.id, kind="link_recovered")
                self._degraded.discard(v.id)
        if measured and now >= self._next_report_s:
            self._next_report_s = now + REPORT_S
            self._report(measured)

    def _report(self, measured: dict[str, LinkQuality]) -> None:
        text = "; ".join(f"{vid} {100 * q.loss:.1f} % lost, {q.rate_hz:.0f} Hz, worst gap {q.worst_gap_s:.2f} s"
                         + ("" if math.isnan(q.round_trip_s) else f", commands {1000 * q.round_trip_s:.0f} ms")
                         for vid, q in measured.items())
        links = {vid: {"loss": round(q.loss, 4), "rate_hz": round(q.rate_hz, 2), "worst_gap_s": round(q.worst_gap_s, 3),
                       "round_trip_ms": None if math.isnan(q.round_trip_s) else round(1000 * q.round_trip_s, 1)}
                 for vid, q in measured.items()}
        self.events("info", f"links over {WINDOW_S:g} s: {text}", kind="link", links=links)
