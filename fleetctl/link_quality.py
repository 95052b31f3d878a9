"""How well a vehicle's link carries what the flight needs, from when its position messages came.

The MAVLink sequence numbers that would count every lost message are out of reach: ``mavsdk`` 4.1's
Python binding hands a message to ``mavlink_direct`` subscribers as its fields alone
(``MavlinkMessage``: name, ids, ``fields_json``, no header), and its telemetry callbacks carry
values only. What the driver does see is when each GLOBAL_POSITION_INT arrived (the position
stream the laws fly by, asked for at a known rate), and how long its commands and parameter reads
took to be answered. From those:

- ``rate_hz``: position messages a second over the window;
- ``loss``: the position messages that did not come, of those PX4 sent, the smaller of two
  counts that each overcount in a case of their own, both on PX4's interval taken as the median
  gap between arrivals (not the asked one: PX4 SITL asked for 20 Hz sends 17.7-18 Hz on a loaded
  machine, in gaps of 50 and 60 ms, and the asked interval read a 5 % link as 11-13 % lost). By
  the span: span / interval + 1 were sent; jitter moves single arrivals, not the span, but a
  sender late on its schedule (the emulator on a busy machine) sends fewer and loses none. By the
  gaps: a gap of k intervals (k >= 2, rounded) lost k - 1; a late sender's gaps are an interval and
  a little, but jitter makes single gaps long. Over 3 s of such a PX4 (simulated, 200 seeds) a
  5 % link with +- 20 ms read over 10 % in 4 % of them (over 5 s: none), 20 % in bursts of 4 over
  10 % in 75 % (83 %). A link that loses most of them stretches the median too: that one shows
  in ``rate_hz``, far below ``asked_hz``, which the judges hold against the loop's rate;
- ``worst_gap_s``: the longest silence of the stream within the window; ``silent_s``: the one now;
- ``round_trip_s``: the median time to the answer of the vehicle's recent commands and parameter
  reads (MAVSDK's own retries of a lost one included: what a command costs on this link).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["LinkQuality", "link_quality"]

MIN_MESSAGES = 5  # fewer in the window: no judgement of rate or loss


@dataclass(frozen=True, slots=True)
class LinkQuality:
    """One vehicle's link over the last ``window_s`` (see the module docstring)."""

    window_s: float
    messages: int
    rate_hz: float
    asked_hz: float
    loss: float
    worst_gap_s: float
    round_trip_s: float = math.nan
    silent_s: float = 0.0  # since the newest position

    def text(self) -> str:
        rtt = "" if math.isnan(self.round_trip_s) else f", commands answered in {1000 * self.round_trip_s:.0f} ms"
        return (f"position {self.rate_hz:.1f} Hz of {self.asked_hz:g} asked, {100 * self.loss:.1f} % lost, "
                f"worst gap {self.worst_gap_s:.2f} s over {self.window_s:.0f} s{rtt}")


def link_quality(
    arrivals_s: Sequence[float], asked_hz: float, now_s: float, window_s: float, round_trips_s: Sequence[float] = ()
) -> LinkQuality | None:
    """The link over ``[now_s - window_s, now_s]`` from the position arrivals (seconds, the
    driver's clock); None when fewer than :data:`MIN_MESSAGES` arrived in it."""
    start = now_s - window_s
    every = np.asarray(arrivals_s, float)  # 1500 of them, four times a second a vehicle: no Python loop
    t = np.sort(every[(every >= start) & (every <= now_s)])
    if len(t) < MIN_MESSAGES:
        return None
    gaps = np.diff(np.concatenate((t, [now_s])))  # the silence since the last one counts too
    span = t[-1] - t[0]
    nominal = float(np.median(np.diff(t)))
    expected = span / nominal + 1 if nominal > 0 else len(t)
    steps = np.rint(np.diff(t) / nominal) if nominal > 0 else np.ones(len(t) - 1)
    lost_in_gaps = float(np.sum(np.where(steps >= 2, steps - 1, 0)))
    rate = (len(t) - 1) / span if span > 0 else math.inf
    loss = max(min(1 - len(t) / expected, lost_in_gaps / (len(t) + lost_in_gaps)), 0.0)
    rtt = float(np.median(round_trips_s)) if len(round_trips_s) else math.nan
    return LinkQuality(float(min(window_s, now_s - t[0])), len(t), float(rate), asked_hz, float(loss),
                       float(gaps.max()), rtt, float(now_s - t[-1]))
