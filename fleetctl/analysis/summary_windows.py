"""Which ticks each number of :func:`fleetctl.analysis.metrics.summarize` is taken over.

"Steady state" is the end of the mission phase: its last ``window_s`` seconds (10), or its last
third when that is shorter (:func:`steady_span_s`), so that the steady state of a short mission is
not its transient: ``fleetctl hover --sim --duration 10``'s worst pair error is 0.56 m over its 10 s
(the square start forming), 0.02 m over its last 3.3 s (``tests/test_summary_steady.py``). A mission
under ``MIN_STEADY_MISSION_S`` (10 s) has no steady state: its steady numbers are NaN and
``steady_s`` is 0; the square start's formation takes 5 to 8 s of the mission to form (worst pair
error under 0.05 m from 5.1 s of ``fleetctl hover --sim``, from 7.8 s of ``fleetctl track --sim``),
and a shorter mission is all transient. A heading error needs ``MIN_HEADING_S`` of ticks above the
yaw law's v_th in the steady state (``heading_error_ticks`` counts them), else it is NaN: the random
scenario's 53 deg came from 9 ticks, with the body turning. A window after a settling time needs
``MIN_AFTER_SETTLING_S`` of mission after it: a 20.0 s mission has one tick after 20 s, and one
tick's error is no mean, p95 or max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fleetctl.analysis.formation_error import REFORM_S

__all__ = [
    "MIN_AFTER_SETTLING_S",
    "MIN_HEADING_S",
    "MIN_STEADY_MISSION_S",
    "SummaryWindows",
    "lasts_past",
    "steady_span_s",
]

MIN_AFTER_SETTLING_S = 1.0
MIN_STEADY_MISSION_S = 10.0  # a shorter mission has no steady state
MIN_HEADING_S = 1.0  # of ticks above v_th in the steady window, for a heading error


def steady_span_s(mission_s: float, window_s: float) -> float:
    """How long the steady state is: the last ``window_s`` of the mission, or its last third when
    that is shorter (down to a tenth of a second, as the tables print it: 8.3 s of a 25 s
    mission); 0 (none) for a mission under :data:`MIN_STEADY_MISSION_S`."""
    if mission_s < MIN_STEADY_MISSION_S - 1e-9:
        return 0.0
    return min(window_s, math.floor(mission_s / 3.0 * 10.0 + 1e-9) / 10.0)


@dataclass(frozen=True)
class SummaryWindows:
    """Which ticks each number of :func:`summarize` is taken over."""

    window_s: float = 10.0  # steady state: the last this many seconds (or third, steady_span_s)
    settle_s: float = 15.0  # the tracking error's maximum: after this much of the mission
    localization_settle_s: float = 20.0  # the localization error: after this much (else the whole mission)
    reform_s: float = REFORM_S  # the formation is not judged this long after each change of it ...
    before_change_s: float | None = None  # ... nor this long before (None: the log's [safety] link_timeout_s)


def lasts_past(mission_s: float, settle_s: float) -> bool:
    """The mission has a window after ``settle_s`` to measure: ``MIN_AFTER_SETTLING_S`` of it or more."""
    return mission_s >= settle_s + MIN_AFTER_SETTLING_S
